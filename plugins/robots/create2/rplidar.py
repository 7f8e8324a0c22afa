"""An RPLiDAR A2 serial source (standard scan mode only).

Supported: the documented legacy protocol of the RPLiDAR A-series: Stop (0xA5 0x25), Scan
(0xA5 0x20), the 7-byte response descriptor (0xA5 0x5A, 30-bit length 5, send mode 1 =
multiple responses, data type 0x81) and the 5-byte measurement nodes:

    byte 0: quality << 2 | !S << 1 | S        (S = first node of a new revolution)
    byte 1: angle_q6[6:0] << 1 | C            (C = check bit, always 1)
    byte 2: angle_q6[14:7]                     (angle in degrees = angle_q6 / 64, clockwise)
    byte 3-4: distance_q2, little-endian       (distance in mm = distance_q2 / 4; 0 = no return)

Nodes failing the S/!S or C check are skipped one byte at a time until the stream realigns.
The motor of an A2 on Slamtec's USB adapter is switched by DTR (low = spinning). Not supported:
express/boost/sensitivity scan modes, the motor PWM command of A2 accessory boards, A1/A3/S1
specifics. Angles are converted to the robot's CCW frame: ``theta = offset - angle_cw``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np

from covplan.errors import RobotFault
from covplan.types import Scan

SYNC = 0xA5
CMD_STOP = bytes([0xA5, 0x25])
CMD_SCAN = bytes([0xA5, 0x20])
SCAN_DESCRIPTOR = bytes([0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81])


def encode_node(angle_deg: float, distance_mm: float, quality: int = 47, start: bool = False) -> bytes:
    """The 5-byte measurement node (for tests and emulators)."""
    s = 1 if start else 0
    q6 = int(round(angle_deg * 64)) & 0x7FFF
    d4 = int(round(distance_mm * 4)) & 0xFFFF
    return bytes([((quality & 0x3F) << 2) | ((1 - s) << 1) | s, ((q6 & 0x7F) << 1) | 1, q6 >> 7, d4 & 0xFF, d4 >> 8])


class NodeDecoder:
    """Decodes measurement nodes from a byte stream into revolutions."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad = 0
        self._rev: list[tuple[float, float, int]] = []

    def feed(self, data: bytes) -> list[np.ndarray]:
        """Add bytes; return completed revolutions as (n, 3) arrays (angle_cw_deg, mm, quality)."""
        self.buf.extend(data)
        out: list[np.ndarray] = []
        b = self.buf
        i = 0
        while len(b) - i >= 5:
            b0, b1 = b[i], b[i + 1]
            s, ns, c = b0 & 1, (b0 >> 1) & 1, b1 & 1
            if s == ns or c != 1:
                self.bad += 1
                i += 1
                continue
            angle = ((b1 >> 1) | (b[i + 2] << 7)) / 64.0
            dist = (b[i + 3] | (b[i + 4] << 8)) / 4.0
            if s and self._rev:
                out.append(np.asarray(self._rev, dtype=float))
                self._rev = []
            self._rev.append((angle, dist, b0 >> 2))
            i += 5
        del b[:i]
        return out


def revolution_to_scan(rev: np.ndarray, t: float, offset_deg: float, max_range: float,
                       min_quality: int = 1) -> Scan:
    """A :class:`Scan` (robot frame, CCW, sorted by angle, NaN = no return) from one revolution."""
    ang = np.radians(offset_deg - rev[:, 0])
    ang = (ang + math.pi) % (2 * math.pi) - math.pi
    r = rev[:, 1] / 1000.0
    r = np.where((rev[:, 1] > 0) & (rev[:, 2] >= min_quality) & (r <= max_range), r, np.nan)
    order = np.argsort(ang, kind="stable")
    return Scan(t, ang[order], r[order], max_range)


class RPLidarA2:
    """Reads scans from an RPLiDAR A2 in a thread; :meth:`latest` gives the newest one."""

    def __init__(self, port: str, baudrate: int = 115200, *, offset_deg: float = 0.0,
                 max_range: float = 6.0, clock: Callable[[], float] = time.monotonic,
                 timeout: float = 1.0) -> None:
        self.port, self.baudrate = port, baudrate
        self.offset_deg, self.max_range, self.clock, self.timeout = offset_deg, max_range, clock, timeout
        self.decoder = NodeDecoder()
        self._ser = None
        self._latest: Scan | None = None
        self._lock = threading.Lock()
        self._running = False
        self._thread: threading.Thread | None = None
        self.error: str | None = None

    def start(self) -> None:
        import serial

        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0.05)
            self._ser.dtr = False  # motor on (A2 USB adapter)
            self._ser.write(CMD_STOP)
            time.sleep(0.01)
            self._ser.reset_input_buffer()
            self._ser.write(CMD_SCAN)
            desc = bytearray()
            deadline = time.monotonic() + self.timeout
            while len(desc) < 7 and time.monotonic() < deadline:
                desc.extend(self._ser.read(7 - len(desc)))
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise RobotFault(f"cannot open the RPLiDAR on {self.port}: {exc}") from None
        if bytes(desc) != SCAN_DESCRIPTOR:
            self.close()
            raise RobotFault(
                f"the RPLiDAR on {self.port} did not answer the scan request as expected "
                f"(got {bytes(desc).hex(' ') or 'nothing'}, expected {SCAN_DESCRIPTOR.hex(' ')})"
            )
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="rplidar-reader", daemon=True)
        self._thread.start()

    def _reader(self) -> None:
        while self._running:
            try:
                data = self._ser.read(max(5, self._ser.in_waiting))
            except Exception as exc:  # noqa: BLE001
                self.error = f"RPLiDAR serial error on {self.port}: {exc}"
                return
            for rev in self.decoder.feed(data):
                scan = revolution_to_scan(rev, self.clock(), self.offset_deg, self.max_range)
                with self._lock:
                    self._latest = scan

    def latest(self) -> Scan | None:
        """The newest complete revolution since the previous call, or None."""
        if self.error:
            raise RobotFault(self.error)
        with self._lock:
            scan, self._latest = self._latest, None
        return scan

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.write(CMD_STOP)
                ser.dtr = True  # motor off
                ser.close()
            except Exception:  # noqa: BLE001
                pass
