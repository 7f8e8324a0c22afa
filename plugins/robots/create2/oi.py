"""iRobot Create 2 Open Interface: opcodes, sensor packets, command encoders, stream parser.

Source: *iRobot Create 2 Open Interface (OI) Specification based on the iRobot Roomba 600* (2016).
All 16-bit values are big-endian. The same tables drive the driver and the pty emulator, so the
two cannot disagree.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

# ----- opcodes ------------------------------------------------------------------------------

RESET = 7
START = 128
BAUD = 129
CONTROL = 130
SAFE = 131
FULL = 132
POWER = 133
DRIVE = 137
MOTORS = 138
LEDS = 139
SONG = 140
PLAY = 141
SENSORS = 142
DRIVE_DIRECT = 145
DRIVE_PWM = 146
STREAM = 148
QUERY_LIST = 149
PAUSE_RESUME_STREAM = 150
STOP = 173

#: data bytes following each fixed-length opcode (Song 140, Stream 148, Query 149 are variable)
DATA_BYTES: dict[int, int] = {
    7: 0, 128: 0, 129: 1, 130: 0, 131: 0, 132: 0, 133: 0, 134: 0, 135: 0, 136: 0, 137: 4, 138: 1,
    139: 3, 141: 1, 142: 1, 143: 0, 144: 3, 145: 4, 146: 4, 150: 1, 162: 2, 163: 4, 164: 4, 165: 1,
    167: 15, 168: 3, 173: 0,
}

# OI modes reported by packet 35
MODE_OFF, MODE_PASSIVE, MODE_SAFE, MODE_FULL = 0, 1, 2, 3
MODE_NAMES = {0: "Off", 1: "Passive", 2: "Safe", 3: "Full"}

STREAM_HEADER = 19
MAX_WHEEL_MM_S = 500


@dataclass(frozen=True)
class Packet:
    """A sensor packet: id, name, struct format (big-endian) and scale to SI."""

    id: int
    name: str
    fmt: str
    scale: float = 1.0

    @property
    def size(self) -> int:
        return struct.calcsize(self.fmt)


PACKETS: dict[int, Packet] = {
    p.id: p
    for p in (
        Packet(7, "bumps_wheeldrops", ">B"),
        Packet(8, "wall", ">B"),
        Packet(9, "cliff_left", ">B"),
        Packet(10, "cliff_front_left", ">B"),
        Packet(11, "cliff_front_right", ">B"),
        Packet(12, "cliff_right", ">B"),
        Packet(13, "virtual_wall", ">B"),
        Packet(14, "wheel_overcurrents", ">B"),
        Packet(15, "dirt_detect", ">B"),
        Packet(17, "ir_omni", ">B"),
        Packet(18, "buttons", ">B"),
        Packet(19, "distance", ">h", 1e-3),
        Packet(20, "angle", ">h", math.pi / 180.0),
        Packet(21, "charging_state", ">B"),
        Packet(22, "voltage", ">H", 1e-3),
        Packet(23, "current", ">h", 1e-3),
        Packet(24, "temperature", ">b"),
        Packet(25, "battery_charge", ">H", 1e-3),
        Packet(26, "battery_capacity", ">H", 1e-3),
        Packet(34, "charging_sources", ">B"),
        Packet(35, "oi_mode", ">B"),
        Packet(39, "requested_velocity", ">h", 1e-3),
        Packet(40, "requested_radius", ">h", 1e-3),
        Packet(41, "requested_right_velocity", ">h", 1e-3),
        Packet(42, "requested_left_velocity", ">h", 1e-3),
        Packet(43, "left_encoder_counts", ">h"),
        Packet(44, "right_encoder_counts", ">h"),
        Packet(45, "light_bumper", ">B"),
    )
}

# bits of packet 7
BUMP_RIGHT, BUMP_LEFT, WHEELDROP_RIGHT, WHEELDROP_LEFT = 0x01, 0x02, 0x04, 0x08

# geometry (spec p.31; wheel base from libcreate/pycreate2)
WHEEL_DIAMETER_M = 0.072
COUNTS_PER_REV = 508.8
M_PER_COUNT = math.pi * WHEEL_DIAMETER_M / COUNTS_PER_REV  # 0.444565 mm
WHEEL_BASE_M = 0.235

#: the packets the driver streams: encoders, bumps, OI mode, battery
STREAM_IDS: tuple[int, ...] = (43, 44, 7, 35, 22, 23, 25, 26)


# ----- helpers ------------------------------------------------------------------------------


def wrap16(x: int) -> int:
    """The signed 16-bit difference ``x`` mod 2^16, in [-32768, 32767]."""
    return ((int(x) + 0x8000) & 0xFFFF) - 0x8000


def to_s16(x: int) -> int:
    """An integer count as the s16 the robot reports (wrapping)."""
    return wrap16(x)


def clamp_wheel(mm_s: float) -> int:
    """A wheel speed in mm/s, rounded and clamped to the OI's +-500."""
    return int(max(-MAX_WHEEL_MM_S, min(MAX_WHEEL_MM_S, round(mm_s))))


def checksum(data: bytes | bytearray) -> int:
    """The byte that makes the sum of ``data`` + checksum zero mod 256."""
    return (-sum(data)) & 0xFF


# ----- command encoders ---------------------------------------------------------------------


def cmd_start() -> bytes:
    return bytes([START])


def cmd_mode(mode: str) -> bytes:
    """Safe (131) or Full (132)."""
    if mode not in ("safe", "full"):
        raise ValueError(f"OI mode must be 'safe' or 'full', not {mode!r}")
    return bytes([SAFE if mode == "safe" else FULL])


def cmd_drive_direct(right_mm_s: float, left_mm_s: float) -> bytes:
    """Drive Direct 145: right wheel first, each clamped to +-500 mm/s."""
    return struct.pack(">Bhh", DRIVE_DIRECT, clamp_wheel(right_mm_s), clamp_wheel(left_mm_s))


def cmd_drive(velocity_mm_s: float, radius_mm: int) -> bytes:
    """Drive 137 (velocity, radius). Radius 32768 = straight, -1/+1 = turn in place CW/CCW."""
    v = clamp_wheel(velocity_mm_s)
    r = int(radius_mm)
    if r not in (32767, 32768):
        r = max(-2000, min(2000, r))
    return struct.pack(">BhH", DRIVE, v, r & 0xFFFF)


def cmd_stream(ids: tuple[int, ...] = STREAM_IDS) -> bytes:
    for i in ids:
        if i not in PACKETS:
            raise ValueError(f"packet {i} is not supported in streams")
    return bytes([STREAM, len(ids), *ids])


def cmd_pause_stream(resume: bool) -> bytes:
    return bytes([PAUSE_RESUME_STREAM, 1 if resume else 0])


def cmd_stop() -> bytes:
    return bytes([STOP])


def wheel_speeds(v: float, omega: float, wheel_base: float = WHEEL_BASE_M,
                 limit: float = MAX_WHEEL_MM_S / 1000.0) -> tuple[float, float]:
    """(right, left) wheel speeds in m/s for body velocity (v, omega), scaled down together so
    neither exceeds ``limit`` (the path curvature is kept)."""
    vr, vl = v + omega * wheel_base / 2.0, v - omega * wheel_base / 2.0
    m = max(abs(vr), abs(vl))
    if m > limit:
        vr, vl = vr * limit / m, vl * limit / m
    return vr, vl


# ----- stream frames ------------------------------------------------------------------------


def stream_body_length(ids: tuple[int, ...]) -> int:
    """The ``n`` byte of a stream frame for these packet ids."""
    return sum(1 + PACKETS[i].size for i in ids)


def encode_packet(pid: int, raw: int) -> bytes:
    return struct.pack(">B" + PACKETS[pid].fmt[1:], pid, raw)


def encode_frame(values: dict[int, int], ids: tuple[int, ...]) -> bytes:
    """A stream frame [19][n][id][data]...[checksum] of raw (unscaled) packet values."""
    body = b"".join(encode_packet(i, values[i]) for i in ids)
    head = bytes([STREAM_HEADER, len(body)]) + body
    return head + bytes([checksum(head)])


def decode_body(body: bytes | bytearray) -> dict[int, int] | None:
    """Raw packet values of a frame body (ids + data), or None if it does not parse."""
    out: dict[int, int] = {}
    i = 0
    while i < len(body):
        pid = body[i]
        pk = PACKETS.get(pid)
        if pk is None or i + 1 + pk.size > len(body):
            return None
        out[pid] = struct.unpack(pk.fmt, bytes(body[i + 1 : i + 1 + pk.size]))[0]
        i += 1 + pk.size
    return out


class StreamParser:
    """Turns the byte stream of Stream (148) into frames, verifying the checksum.

    Resynchronises on a corrupt or partial frame: a frame whose ``n`` is not the expected length,
    whose checksum fails or whose body does not parse is dropped from its header byte on, and the
    search for the next header 19 resumes one byte later. ``corrupt`` counts dropped frames,
    ``skipped`` the bytes thrown away while searching.
    """

    def __init__(self, ids: tuple[int, ...] = STREAM_IDS) -> None:
        self.ids = tuple(ids)
        self.n = stream_body_length(self.ids)
        self.buf = bytearray()
        self.corrupt = 0
        self.skipped = 0
        self.frames = 0

    def feed(self, data: bytes) -> list[dict[int, int]]:
        """Add bytes; return every complete valid frame (raw packet values by id)."""
        self.buf.extend(data)
        out: list[dict[int, int]] = []
        buf = self.buf
        total = self.n + 3
        while True:
            k = buf.find(STREAM_HEADER)
            if k < 0:
                self.skipped += len(buf)
                buf.clear()
                break
            if k:
                self.skipped += k
                del buf[:k]
            if len(buf) < 2:
                break
            if buf[1] != self.n:
                self.corrupt += 1
                del buf[:1]
                continue
            if len(buf) < total:
                break
            frame = buf[:total]
            values = decode_body(frame[2:-1]) if sum(frame) & 0xFF == 0 else None
            if values is None or set(values) != set(self.ids):
                self.corrupt += 1
                del buf[:1]
                continue
            del buf[:total]
            self.frames += 1
            out.append(values)
        return out


def scaled(values: dict[int, int]) -> dict[str, float]:
    """Packet values by name in SI units (metres, volts, amperes, ampere-hours, radians)."""
    return {PACKETS[i].name: v * PACKETS[i].scale for i, v in values.items()}


def encoder_delta(prev: tuple[int, int], now: tuple[int, int]) -> tuple[float, float]:
    """(left, right) wheel travel in metres between two encoder readings, wrap-around safe."""
    return wrap16(now[0] - prev[0]) * M_PER_COUNT, wrap16(now[1] - prev[1]) * M_PER_COUNT


def odometry_step(d_left: float, d_right: float, wheel_base: float = WHEEL_BASE_M) -> tuple[float, float, float]:
    """The (dx, dy, dtheta) of a wheel step in the frame of the pose before it (arc model)."""
    d = (d_left + d_right) / 2.0
    dth = (d_right - d_left) / wheel_base
    if abs(dth) < 1e-9:
        return d, 0.0, dth
    r = d / dth
    return r * math.sin(dth), r * (1.0 - math.cos(dth)), dth
