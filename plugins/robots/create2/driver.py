"""A driver for the iRobot Create 2 over its Open Interface, on pyserial.

Connect: Start (128), Safe (131) or Full (132), then Stream (148) of packets 43/44 (encoder
counts), 7 (bumps, wheel drops), 35 (OI mode), 22/23 (voltage, current) and 25/26 (charge,
capacity), about 25 bytes every 15 ms. A reader thread parses the frames (checksum verified,
resynchronised on corrupt or partial frames), integrates odometry from the encoders (16-bit
wrap-around handled) and watches for faults:

* a bump or wheel drop sends Drive Direct 0/0 at once from the reader thread. While a bumper
  stays pressed, :meth:`drive` passes only commands that do not push forward (back off, turn);
  a wheel drop is a fault;
* a serial error, or no valid frame for more than ``stream_timeout`` (0.5 s), stops the robot
  (drive 0 where the port still works) and makes the next call raise :class:`RobotFault`;
* the robot leaving the requested mode (Safe drops to Passive on a cliff, wheel drop or the
  charger) is a fault too.

Ctrl-C: :meth:`wait` stops the wheels before letting KeyboardInterrupt through, and the context
manager always stops and closes. Close: drive 0, pause the stream (150 0), Start (128, passive)
and Stop (173). Nothing is done in ``__del__``.

LiDAR: ``lidar: rplidar`` reads an RPLiDAR A2 on ``lidar_port`` (see :mod:`.rplidar`);
``lidar: none`` runs without scans (pair it with ``slam: {plugin: odometry}``).
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Literal

from pydantic import Field

from covplan.errors import RobotFault
from covplan.interfaces import Options, Robot
from covplan.types import Health, Odometry, Pose2D, Scan
from covplan_plugins.robots.create2 import oi


class Create2Params(Options):
    port: str = Field("/dev/ttyUSB0", description="serial port (or a pyserial URL)")
    baudrate: int = Field(115200, description="OI baud rate (Create 2 default 115200)")
    mode: Literal["safe", "full"] = Field("safe", description="OI mode: safe keeps the robot's cliff/wheel-drop reflexes")
    lidar: Literal["none", "rplidar"] = Field("none", description="laser source")
    lidar_port: str = Field("/dev/ttyUSB1", description="serial port of the RPLiDAR")
    lidar_baudrate: int = Field(115200, description="RPLiDAR A2 baud rate")
    lidar_offset_deg: float = Field(0.0, description="LiDAR 0 deg direction relative to the robot heading, CCW")
    lidar_max_range: float = Field(6.0, gt=0, description="ranges beyond this are dropped, metres")
    stream_timeout: float = Field(0.5, gt=0, description="fault after this long without a valid frame, s")
    connect_timeout: float = Field(2.0, gt=0, description="time allowed for the first frames, s")
    command_delay: float = Field(0.05, ge=0, description="pause after Start and the mode command, s")
    mode_report_workaround: bool = Field(False, description="subtract 1 from packet 35 (firmware quirk)")
    wheel_base: float = Field(oi.WHEEL_BASE_M, gt=0, description="metres")
    max_speed: float = Field(0.5, gt=0, le=0.5, description="wheel speed limit, m/s")


class Create2Robot(Robot):
    """An iRobot Create 2 on a serial port (Open Interface)."""

    name = "create2"
    description = "iRobot Create 2 over the Open Interface (pyserial), optional RPLiDAR A2"
    Params = Create2Params

    def __init__(self, params: Create2Params | None = None) -> None:
        super().__init__(params)
        self.world = None
        self.start_pose = Pose2D(0.0, 0.0, 0.0)
        self.seed = 0
        self._ser = None
        self._lidar = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._fault: str | None = None
        self._t0 = time.monotonic()
        self._reset_state()

    def _reset_state(self) -> None:
        self.parser = oi.StreamParser(oi.STREAM_IDS)
        self._enc: tuple[int, int] | None = None
        self._odo = Pose2D(self.start_pose.x, self.start_pose.y, self.start_pose.theta)
        self._odo_read = self._odo
        self._last_frame = 0.0
        self._frame_t = 0.0
        self._values: dict[int, int] = {}
        self._bump = (False, False)
        self._wheel_drop = False
        self.collisions = 0  # bump events
        self.last_command = (0, 0)  # (right, left) mm/s sent
        self._closed = False
        self._mode_seen = False
        self._stream_paused = False

    # ----- connection --------------------------------------------------------------------

    def configure(self, world, start: Pose2D, seed: int, **_: object) -> None:
        super().configure(world, start, seed)
        self._odo = self._odo_read = Pose2D(start.x, start.y, start.theta)

    def _open_serial(self, port: str, baudrate: int):
        import serial

        return serial.serial_for_url(port, baudrate=baudrate, timeout=0.01, write_timeout=0.5)

    def connect(self) -> None:
        import serial

        p = self.params
        start = self.start_pose
        self._reset_state()
        self._odo = self._odo_read = Pose2D(start.x, start.y, start.theta)
        try:
            self._ser = self._open_serial(p.port, p.baudrate)
            self._send(oi.cmd_start())
            time.sleep(p.command_delay)
            self._send(oi.cmd_mode(p.mode))
            time.sleep(p.command_delay)
            self._ser.reset_input_buffer()
            self._send(oi.cmd_stream(oi.STREAM_IDS))
        except (serial.SerialException, OSError) as exc:
            self._close_port()
            raise RobotFault(f"cannot open the Create 2 on {p.port}: {exc}") from None
        self._t0 = time.monotonic()
        self._last_frame = time.monotonic()
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="create2-reader", daemon=True)
        self._thread.start()
        want = oi.MODE_SAFE if p.mode == "safe" else oi.MODE_FULL
        deadline = time.monotonic() + p.connect_timeout
        while time.monotonic() < deadline and self._fault is None:
            with self._lock:
                mode = self._mode()
            if mode == want:
                self._mode_seen = True
                break
            time.sleep(0.01)
        else:
            if self._fault is None:
                with self._lock:
                    mode = self._mode()
                self._fault = _no_mode_message(p, mode)
        if self._fault is not None:
            msg = self._fault
            self.close()
            raise RobotFault(msg)
        if p.lidar == "rplidar":
            from covplan_plugins.robots.create2.rplidar import RPLidarA2

            self._lidar = RPLidarA2(p.lidar_port, p.lidar_baudrate, offset_deg=p.lidar_offset_deg,
                                    max_range=p.lidar_max_range, clock=self.now)
            try:
                self._lidar.start()
            except Exception:
                self.close()
                raise

    def close(self) -> None:
        """Stop the wheels, pause the stream, Start + Stop; release the port. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._running = False
        if self._lidar is not None:
            try:
                self._lidar.close()
            finally:
                self._lidar = None
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None
        for cmd in (oi.cmd_drive_direct(0, 0), oi.cmd_pause_stream(False), oi.cmd_start(), oi.cmd_stop()):
            self._try_send(cmd)
        self._close_port()

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):  # a dead port must not mask the real error
                ser.close()

    # ----- low-level I/O ----------------------------------------------------------------

    def _send(self, data: bytes) -> None:
        with self._write_lock:
            if self._ser is None:
                raise OSError("the serial port is closed")
            self._ser.write(data)
            self._ser.flush()

    def _try_send(self, data: bytes) -> bool:
        try:
            self._send(data)
            return True
        except Exception:  # noqa: BLE001 - best effort on a failing port
            return False

    def _set_fault(self, msg: str) -> None:
        if self._fault is None:
            self._fault = msg
        self._try_send(oi.cmd_drive_direct(0, 0))
        self.last_command = (0, 0)

    def _reader(self) -> None:
        import serial

        p = self.params
        while self._running:
            try:
                ser = self._ser
                if ser is None:
                    return
                data = ser.read(max(1, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                if self._running:
                    self._set_fault(f"serial error on {p.port}: {exc}; the robot was told to stop")
                return
            now = time.monotonic()
            if data:
                for values in self.parser.feed(data):
                    self._on_frame(values, now)
            if self._running and now - self._last_frame > p.stream_timeout and not self._paused():
                self._set_fault(
                    f"no sensor stream from the Create 2 on {p.port} for {now - self._last_frame:.2f} s "
                    f"(limit {p.stream_timeout:.2f} s): cable unplugged, robot off or asleep; "
                    f"the robot was told to stop"
                )
                return

    def _paused(self) -> bool:
        return self._stream_paused

    def _mode(self) -> int | None:
        m = self._values.get(35)
        if m is None:
            return None
        return m - 1 if self.params.mode_report_workaround else m

    def _on_frame(self, values: dict[int, int], now: float) -> None:
        bump, drop = _bumps_and_drop(values[7])
        if (any(bump) and not any(self._bump)) or (drop and not self._wheel_drop):
            self._try_send(oi.cmd_drive_direct(0, 0))  # stop first, account after
            self.last_command = (0, 0)
            if any(bump):
                self.collisions += 1
        with self._lock:
            self._values = values
            self._last_frame = now
            self._frame_t = now - self._t0
            enc = (values[43], values[44])
            if self._enc is not None:
                dl, dr = oi.encoder_delta(self._enc, enc)
                dx, dy, dth = oi.odometry_step(dl, dr, self.params.wheel_base)
                self._odo = self._odo.compose(Pose2D(dx, dy, dth))
            self._enc = enc
            self._bump = bump
            self._wheel_drop = drop
        if drop:
            self._set_fault("wheel drop: the Create 2 was lifted or a wheel fell; the robot was stopped")
        mode = self._mode()
        want = oi.MODE_SAFE if self.params.mode == "safe" else oi.MODE_FULL
        if self._mode_seen and mode != want:
            self._set_fault(
                f"the Create 2 left {oi.MODE_NAMES[want]} mode (now {oi.MODE_NAMES.get(mode, mode)}): "
                f"a cliff, wheel drop or the charger; the robot stopped"
            )

    def _check(self) -> None:
        if self._fault is not None:
            raise RobotFault(self._fault)

    # ----- Robot interface ---------------------------------------------------------------

    def drive(self, v: float, omega: float) -> None:
        self._check()
        p = self.params
        if any(self._bump) and v > 0:
            v = 0.0  # a pressed bumper: only back off or turn
        vr, vl = oi.wheel_speeds(v, omega, p.wheel_base, p.max_speed)
        cmd = oi.cmd_drive_direct(vr * 1000.0, vl * 1000.0)
        try:
            self._send(cmd)
        except Exception as exc:  # noqa: BLE001
            self._set_fault(f"serial error on {p.port} while driving: {exc}")
            self._check()
        self.last_command = (oi.clamp_wheel(vr * 1000.0), oi.clamp_wheel(vl * 1000.0))

    def stop(self) -> None:
        """Zero the wheels now; never raises (also used on the way out of a fault)."""
        self._try_send(oi.cmd_drive_direct(0, 0))
        self.last_command = (0, 0)

    def wait(self, dt: float) -> None:
        deadline = time.monotonic() + dt
        try:
            while True:
                self._check()
                left = deadline - time.monotonic()
                if left <= 0:
                    return
                time.sleep(min(left, 0.005))
        except KeyboardInterrupt:
            self.stop()
            raise

    def now(self) -> float:
        return time.monotonic() - self._t0

    def read_odometry(self) -> Odometry:
        self._check()
        with self._lock:
            delta = self._odo_read.between(self._odo)
            self._odo_read = self._odo
            t = self._frame_t
        return Odometry(t, delta)

    def read_scan(self) -> Scan | None:
        self._check()
        return self._lidar.latest() if self._lidar is not None else None

    def pause_stream(self) -> None:
        """Pause the sensor stream (150 0); the watchdog is suspended meanwhile."""
        self._stream_paused = True
        self._send(oi.cmd_pause_stream(False))

    def resume_stream(self) -> None:
        """Resume the stream (150 1) with the list last requested."""
        with self._lock:
            self._last_frame = time.monotonic()
        self._send(oi.cmd_pause_stream(True))
        self._stream_paused = False

    def odometry_pose(self) -> Pose2D:
        """The pose integrated from the encoders since connect (from the start pose)."""
        with self._lock:
            return self._odo

    def health(self) -> Health:
        with self._lock:
            v = dict(self._values)
            bump, drop = self._bump, self._wheel_drop
        return _health(v, bump, drop, self._fault)

    @property
    def corrupt_frames(self) -> int:
        return self.parser.corrupt


def _no_mode_message(p: Create2Params, mode: int | None) -> str:
    """The fault of a robot that did not report the requested mode within the connect timeout."""
    got = "no sensor stream" if mode is None else f"it reports mode {oi.MODE_NAMES.get(mode, mode)}"
    return (
        f"the Create 2 on {p.port} did not enter {p.mode.capitalize()} mode within "
        f"{p.connect_timeout:.1f} s ({got}); is it switched on and awake?"
    )


def _bumps_and_drop(bits: int) -> tuple[tuple[bool, bool], bool]:
    """(left, right) bumper pressed and any wheel dropped, from the bumps-and-wheel-drops packet."""
    bump = (bool(bits & oi.BUMP_LEFT), bool(bits & oi.BUMP_RIGHT))
    drop = bool(bits & (oi.WHEELDROP_LEFT | oi.WHEELDROP_RIGHT))
    return bump, drop


def _health(v: dict[int, int], bump: tuple[bool, bool], drop: bool, fault: str | None) -> Health:
    """Health from the last frame's packets (charge, capacity, voltage, current), bumpers and fault."""
    charge, cap = v.get(25), v.get(26)
    ratio = (charge / cap) if charge is not None and cap else None
    return Health(
        battery_ratio=ratio,
        voltage_v=v[22] * 1e-3 if 22 in v else None,
        current_a=v[23] * 1e-3 if 23 in v else None,
        bumper_left=bump[0],
        bumper_right=bump[1],
        wheel_drop=drop,
        faults=(fault,) if fault else (),
    )
