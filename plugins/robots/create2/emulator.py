"""A Create 2 emulator on a pseudo-terminal, so the driver is exercised byte for byte.

``Create2Emulator`` opens a pty with :func:`os.openpty`, gives the driver the slave's path
(:attr:`port`) and runs a thread on the master side that

* decodes OI commands with a byte-level state machine (each opcode consumes exactly its data
  bytes, as the real OI does: an incomplete command waits for the rest);
* keeps the OI mode (Off / Passive / Safe / Full): actuator commands are ignored outside Safe and
  Full, only Start is acted on in Off, a wheel drop in Safe drops to Passive and stops the wheels;
* integrates the commanded wheel speeds every 15 ms into encoder counts (s16, wrapping) and a
  true pose, and streams the requested packets (Stream 148, Pause/Resume 150) in the §5 frame;
* injects faults: corrupted frames (:meth:`corrupt_frames`), raw garbage (:meth:`inject_bytes`),
  bumps and wheel drops (:meth:`set_bumps`, :meth:`set_wheel_drop`), a silent connection
  (:meth:`drop_connection`, the robot stops talking) and a hang-up (:meth:`hang_up`, the pty
  master is closed so the driver's next read fails).

Every byte received is kept in :attr:`received`, every decoded command in :attr:`commands`.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import struct
import threading
import time
import tty

from covplan_plugins.robots.create2 import oi


class Create2Emulator:
    """An emulated Create 2 behind a pty. Use as a context manager or call start()/close()."""

    def __init__(
        self,
        *,
        tick: float = 0.015,
        left_counts: int = 0,
        right_counts: int = 0,
        mode_report_offset: int = 0,
        voltage_mv: int = 15500,
        charge_mah: int = 2400,
        capacity_mah: int = 3000,
    ) -> None:
        self.tick = tick
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self.mode = oi.MODE_OFF
        self.mode_report_offset = mode_report_offset
        self.left = float(left_counts)  # cumulative counts (unwrapped)
        self.right = float(right_counts)
        self.v_right = 0.0  # mm/s
        self.v_left = 0.0
        self.pose = [0.0, 0.0, 0.0]  # true x, y (m), theta (rad)
        self.voltage_mv, self.charge_mah, self.capacity_mah = voltage_mv, charge_mah, capacity_mah
        self.bumps = 0
        self.stream_ids: tuple[int, ...] = ()
        self.streaming = False
        self.paused = False
        self.silent = False
        self.frames_sent = 0
        self.received = bytearray()
        self.commands: list[tuple[int, bytes]] = []
        self.drive_log: list[tuple[int, int]] = []  # (right, left) mm/s as commanded
        self._pending = bytearray()
        self._corrupt = 0
        self._out: list[bytes] = []
        self._lock = threading.Lock()
        self._running = False
        self._hung_up = False
        self._thread: threading.Thread | None = None

    # ----- lifecycle ---------------------------------------------------------------------

    def start(self) -> Create2Emulator:
        self._running = True
        self._thread = threading.Thread(target=self._run, name="create2-emulator", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = self._slave = -1

    def __enter__(self) -> Create2Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- fault injection ---------------------------------------------------------------

    def corrupt_frames(self, n: int = 1) -> None:
        """Flip a data byte of the next ``n`` stream frames (their checksums fail)."""
        with self._lock:
            self._corrupt += n

    def inject_bytes(self, data: bytes) -> None:
        """Send raw bytes between frames (noise, a partial frame)."""
        with self._lock:
            self._out.append(bytes(data))

    def set_bumps(self, left: bool = False, right: bool = False) -> None:
        with self._lock:
            self.bumps = (self.bumps & ~0x03) | (oi.BUMP_LEFT if left else 0) | (oi.BUMP_RIGHT if right else 0)

    def set_wheel_drop(self, dropped: bool = True) -> None:
        with self._lock:
            bits = oi.WHEELDROP_LEFT | oi.WHEELDROP_RIGHT
            self.bumps = (self.bumps | bits) if dropped else (self.bumps & ~bits)

    def drop_connection(self) -> None:
        """The robot goes silent: no more frames (the cable's TX line is gone)."""
        self.silent = True

    def hang_up(self) -> None:
        """Close the pty master: the driver's next read or write fails."""
        self._hung_up = True

    # ----- the thread --------------------------------------------------------------------

    def _run(self) -> None:
        next_tick = time.monotonic() + self.tick
        while self._running:
            if self._hung_up:
                try:
                    os.close(self.master)
                    os.close(self._slave)
                except OSError:
                    pass
                self.master = self._slave = -1
                return
            timeout = max(0.0, next_tick - time.monotonic())
            try:
                ready, _, _ = select.select([self.master], [], [], timeout)
            except (OSError, ValueError):
                return
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:  # EIO: the client closed the port
                    data = b""
                    time.sleep(0.005)
                if data:
                    self.received.extend(data)
                    self._feed(data)
            now = time.monotonic()
            if now >= next_tick:
                self._tick()
                next_tick += self.tick
                if now - next_tick > 0.1:  # fell far behind (loaded machine): do not burst
                    next_tick = now + self.tick

    def _write(self, data: bytes) -> None:
        if self.silent or self.master < 0:
            return
        with contextlib.suppress(OSError):
            os.write(self.master, data)

    # ----- command decoding --------------------------------------------------------------

    def _needed(self, buf: bytearray) -> int | None:
        """Total bytes of the command at the start of ``buf``, or None while unknown."""
        op = buf[0]
        if op in (oi.STREAM, oi.QUERY_LIST):
            return 2 + buf[1] if len(buf) >= 2 else None
        if op == oi.SONG:
            return 3 + 2 * buf[2] if len(buf) >= 3 else None
        return 1 + oi.DATA_BYTES.get(op, 0)

    def _feed(self, data: bytes) -> None:
        self._pending.extend(data)
        while self._pending:
            n = self._needed(self._pending)
            if n is None or len(self._pending) < n:
                return
            cmd = bytes(self._pending[:n])
            del self._pending[:n]
            with self._lock:
                self._execute(cmd[0], cmd[1:])

    def _execute(self, op: int, data: bytes) -> None:
        self.commands.append((op, data))
        if op not in oi.DATA_BYTES and op not in (oi.STREAM, oi.QUERY_LIST, oi.SONG):
            return  # unknown opcode: ignored, like the robot
        if self.mode == oi.MODE_OFF and op not in (oi.START, oi.RESET):
            return
        active = self.mode in (oi.MODE_SAFE, oi.MODE_FULL)
        if op == oi.START:
            self.mode = oi.MODE_PASSIVE
            self._stop_wheels()
        elif op in (oi.SAFE, oi.CONTROL):
            self.mode = oi.MODE_SAFE
        elif op == oi.FULL:
            self.mode = oi.MODE_FULL
        elif op == oi.STOP:
            self.mode = oi.MODE_OFF
            self.streaming = False
            self._stop_wheels()
        elif op == oi.RESET:
            self.mode = oi.MODE_OFF
            self.streaming = False
            self._stop_wheels()
            self._write(b"bl-start\r\nr3_robot/tags/release-3.3.0:6000 CLEAN\r\n")
        elif op == oi.DRIVE_DIRECT and active:
            r, l_ = struct.unpack(">hh", data)
            self._set_wheels(r, l_)
        elif op == oi.DRIVE and active:
            v, rad = struct.unpack(">hH", data)
            self._set_wheels(*self._radius_wheels(v, rad))
        elif op == oi.STREAM:
            ids = tuple(data[1:])
            if all(i in oi.PACKETS for i in ids):
                self.stream_ids = ids
                self.streaming = bool(ids)
                self.paused = False
        elif op == oi.PAUSE_RESUME_STREAM:
            self.paused = data[0] == 0
        elif op == oi.SENSORS:
            pid = data[0]
            if pid in oi.PACKETS:
                self._write(oi.encode_packet(pid, self._values()[pid])[1:])
        elif op == oi.QUERY_LIST:
            vals = self._values()
            ids = [i for i in data[1:] if i in oi.PACKETS]
            self._write(b"".join(oi.encode_packet(i, vals[i])[1:] for i in ids))

    @staticmethod
    def _radius_wheels(v: int, rad: int) -> tuple[float, float]:
        if rad in (0x8000, 0x7FFF):
            return v, v
        r = rad - 0x10000 if rad >= 0x8000 else rad
        if r == -1:
            return -v, v
        if r == 1:
            return v, -v
        half = oi.WHEEL_BASE_M * 500.0
        return v * (r + half) / r, v * (r - half) / r

    def _set_wheels(self, right: float, left: float) -> None:
        self.v_right = float(max(-500, min(500, right)))
        self.v_left = float(max(-500, min(500, left)))
        self.drive_log.append((int(round(self.v_right)), int(round(self.v_left))))

    def _stop_wheels(self) -> None:
        self.v_right = self.v_left = 0.0

    # ----- sensors -----------------------------------------------------------------------

    def _values(self) -> dict[int, int]:
        moving = self.v_left != 0 or self.v_right != 0
        vals = {i: 0 for i in oi.PACKETS}
        vals.update({
            7: self.bumps,
            35: min(255, self.mode + self.mode_report_offset),
            22: self.voltage_mv,
            23: -1200 if moving else -300,
            25: self.charge_mah,
            26: self.capacity_mah,
            41: int(self.v_right),
            42: int(self.v_left),
            43: oi.to_s16(int(math.floor(self.left))),
            44: oi.to_s16(int(math.floor(self.right))),
        })
        return vals

    def _tick(self) -> None:
        with self._lock:
            if self.mode == oi.MODE_SAFE and self.bumps & (oi.WHEELDROP_LEFT | oi.WHEELDROP_RIGHT):
                self.mode = oi.MODE_PASSIVE  # the robot's own safety reaction
                self._stop_wheels()
            dl = self.v_left * 1e-3 * self.tick
            dr = self.v_right * 1e-3 * self.tick
            self.left += dl / oi.M_PER_COUNT
            self.right += dr / oi.M_PER_COUNT
            dx, dy, dth = oi.odometry_step(dl, dr)
            x, y, th = self.pose
            c, s = math.cos(th), math.sin(th)
            self.pose = [x + c * dx - s * dy, y + s * dx + c * dy, th + dth]
            out, self._out = self._out, []
            frame = None
            if self.streaming and not self.paused and self.mode != oi.MODE_OFF:
                frame = bytearray(oi.encode_frame(self._values(), self.stream_ids))
                if self._corrupt > 0:
                    self._corrupt -= 1
                    frame[3] ^= 0x5A
                self.frames_sent += 1
        for chunk in out:
            self._write(chunk)
        if frame is not None:
            self._write(bytes(frame))
