"""The Create 2 driver, byte for byte against the pty emulator, and the OI tables."""

from __future__ import annotations

import math
import time

import pytest

pytest.importorskip("serial", reason="the create2 plugin needs pyserial: pip install 'covplan-slam[create2]'")

from covplan.errors import RobotFault
from covplan.types import Pose2D
from covplan_plugins.robots.create2 import oi
from covplan_plugins.robots.create2.driver import Create2Params, Create2Robot
from covplan_plugins.robots.create2.emulator import Create2Emulator
from covplan_plugins.robots.create2.rplidar import (
    SCAN_DESCRIPTOR,
    NodeDecoder,
    encode_node,
    revolution_to_scan,
)

STREAM_CMD = bytes([148, 8, 43, 44, 7, 35, 22, 23, 25, 26])


def _until(cond, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def emu():
    with Create2Emulator() as e:
        yield e


def _robot(port: str, **kw) -> Create2Robot:
    r = Create2Robot(Create2Params(port=port, command_delay=0.005, **kw))
    r.configure(None, Pose2D(0.0, 0.0, 0.0), 0)
    return r


# ----- OI tables (no serial) -------------------------------------------------------------


def test_checksum_matches_the_spec_example():
    frame = bytes([19, 5, 29, 2, 25, 13, 0])
    assert oi.checksum(frame) == 163
    assert (sum(frame) + 163) & 0xFF == 0


def test_drive_direct_bytes_and_clamping():
    assert oi.cmd_drive_direct(200, -200) == bytes([145, 0x00, 0xC8, 0xFF, 0x38])
    assert oi.cmd_drive_direct(600, -700) == bytes([145, 0x01, 0xF4, 0xFE, 0x0C])  # +-500
    assert oi.cmd_drive(-200, 500) == bytes([137, 255, 56, 1, 244])  # the spec's example
    assert oi.cmd_drive(100, 32768)[3:] == bytes([0x80, 0x00])  # straight
    vr, vl = oi.wheel_speeds(1.0, 2.0)  # too fast: both scaled, curvature kept
    assert max(abs(vr), abs(vl)) == pytest.approx(0.5)
    assert (vr - vl) / 0.235 / ((vr + vl) / 2) == pytest.approx(2.0)


def test_wrap16_and_encoder_odometry():
    assert oi.wrap16(32767 - (-32768)) == -1
    assert oi.wrap16(-32768 - 32767) == 1
    dl, dr = oi.encoder_delta((32760, -32760), (-32766, -32770 + 65536 - 65536))
    assert dl == pytest.approx(10 * oi.M_PER_COUNT)
    assert dr == pytest.approx(-10 * oi.M_PER_COUNT)
    assert pytest.approx(0.444565e-3, rel=1e-5) == oi.M_PER_COUNT
    dx, dy, dth = oi.odometry_step(0.1, 0.1)
    assert (dx, dy, dth) == (pytest.approx(0.1), 0.0, 0.0)
    _, _, dth = oi.odometry_step(-0.1175 * math.pi / 2, 0.1175 * math.pi / 2)
    assert dth == pytest.approx(math.pi / 2)


def test_stream_parser_resyncs_on_corrupt_and_partial_frames():
    ids = oi.STREAM_IDS
    vals = {i: 0 for i in ids} | {43: 1000, 44: -5, 35: 2, 22: 15000}
    good = oi.encode_frame(vals, ids)
    bad = bytearray(good)
    bad[5] ^= 0xFF  # checksum now fails
    p = oi.StreamParser(ids)
    frames = p.feed(b"\x00\x13\x07" + bytes(bad) + good[:10])  # noise, a header lookalike, corrupt, partial
    assert frames == []
    frames = p.feed(good[10:] + good)
    assert len(frames) == 2 and frames[0][43] == 1000 and frames[0][44] == -5 and frames[1][22] == 15000
    assert p.corrupt >= 2 and p.frames == 2


# ----- driver <-> emulator ---------------------------------------------------------------


@pytest.mark.parametrize(("mode", "opcode", "oi_mode"), [("safe", 131, 2), ("full", 132, 3)])
def test_mode_handshake_bytes(emu, mode, opcode, oi_mode):
    r = _robot(emu.port, mode=mode)
    with r:
        assert emu.mode == oi_mode
        assert bytes(emu.received[:12]) == bytes([128, opcode]) + STREAM_CMD
        assert _until(lambda: r.health().voltage_v is not None)
        h = r.health()
        assert h.voltage_v == pytest.approx(15.5) and h.battery_ratio == pytest.approx(0.8)
    # drive 0, pause stream, passive, stop
    assert _until(lambda: emu.received.endswith(bytes([145, 0, 0, 0, 0, 150, 0, 128, 173])))
    assert emu.mode == oi.MODE_OFF


def test_mode_report_quirk_is_an_option():
    with (
        Create2Emulator(mode_report_offset=1) as e,
        pytest.raises(RobotFault, match="did not enter Safe mode"),
        _robot(e.port, connect_timeout=0.3),
    ):
        pass
    with Create2Emulator(mode_report_offset=1) as e, _robot(e.port, mode_report_workaround=True) as r:
        assert r.health().faults == ()


def test_drive_command_bytes_with_clamping(emu):
    with _robot(emu.port) as r:
        n = len(emu.received)
        r.drive(0.2, 0.0)
        r.drive(1.0, 0.0)  # 1 m/s: clamped to 500 mm/s
        r.drive(0.0, 1.0)  # turn in place CCW: right forward
        assert _until(lambda: len(emu.received) >= n + 15)
        assert bytes(emu.received[n : n + 15]) == bytes(
            [145, 0, 200, 0, 200, 145, 1, 244, 1, 244, 145, 0, 118, 0xFF, 0x8A]
        )
        assert emu.drive_log[-1] == (118, -118)


def test_odometry_across_16bit_encoder_wraparound():
    with Create2Emulator(left_counts=32600, right_counts=32600) as e, _robot(e.port) as r:
        assert _until(lambda: r.read_odometry() is not None and r.parser.frames > 2)
        r.read_odometry()
        x0 = e.pose[0]
        r.drive(0.3, 0.0)
        r.wait(0.8)  # 0.24 m = 540 counts: both encoders pass 32767 -> -32768
        r.drive(0.0, 0.0)
        r.wait(0.1)
        delta = r.read_odometry().delta
        assert oi.to_s16(int(e.left)) < 0  # it did wrap
        assert delta.x == pytest.approx(e.pose[0] - x0, abs=3 * oi.M_PER_COUNT)
        assert delta.x > 0.2 and abs(delta.y) < 1e-9 and abs(delta.theta) < 1e-9


def test_corrupt_frames_are_dropped_and_counted(emu):
    with _robot(emu.port) as r:
        assert _until(lambda: r.parser.frames > 3)
        r.drive(0.2, 0.0)
        emu.corrupt_frames(4)
        emu.inject_bytes(b"\x13\x16\x2b")  # a partial frame
        r.wait(0.3)
        r.drive(0.0, 0.0)
        r.wait(0.1)
        assert r.parser.corrupt >= 4
        assert r.health().faults == ()
        assert r.odometry_pose().x == pytest.approx(emu.pose[0], abs=3 * oi.M_PER_COUNT)


def test_bump_stops_the_wheels_at_once(emu):
    with _robot(emu.port) as r:
        r.drive(0.3, 0.0)
        assert _until(lambda: emu.v_left == 300)
        emu.set_bumps(left=True)
        assert _until(lambda: emu.v_left == 0 and emu.v_right == 0)
        assert emu.drive_log[-1] == (0, 0)
        h = r.health()
        assert h.bumper_left and not h.bumper_right and r.collisions == 1
        r.drive(0.2, 0.0)  # still pressed: forward is refused
        r.drive(-0.1, 0.0)  # backing off is allowed
        assert _until(lambda: emu.drive_log[-1] == (-100, -100))
        assert emu.drive_log[-2] == (0, 0)


def test_lost_connection_stops_and_raises_a_clear_fault(emu):
    with _robot(emu.port) as r:
        r.drive(0.2, 0.0)
        assert _until(lambda: emu.v_left == 200)
        emu.drop_connection()
        with pytest.raises(RobotFault, match=r"no sensor stream .* for 0\.\d+ s .*told to stop"):
            r.wait(3.0)
        # drive 0 went out on the still-working TX line
        assert _until(lambda: emu.v_left == 0 and emu.v_right == 0)
        assert emu.drive_log[-1] == (0, 0)
        assert r.health().faults
        with pytest.raises(RobotFault):
            r.drive(0.1, 0.0)


def test_serial_error_raises_robot_fault():
    with Create2Emulator() as e:
        r = _robot(e.port)
        with pytest.raises(RobotFault, match="serial error|no sensor stream"), r:
            r.drive(0.1, 0.0)
            e.hang_up()
            r.wait(2.0)


def test_wheel_drop_is_a_fault(emu):
    with _robot(emu.port) as r:
        r.drive(0.2, 0.0)
        emu.set_wheel_drop(True)
        with pytest.raises(RobotFault, match="wheel drop"):
            r.wait(1.0)
        assert emu.v_left == 0


def test_ctrl_c_in_wait_stops_the_robot(emu, monkeypatch):
    with _robot(emu.port) as r:
        r.drive(0.2, 0.0)
        assert _until(lambda: emu.v_left == 200)

        def boom(_):
            raise KeyboardInterrupt

        monkeypatch.setattr(time, "sleep", boom)
        with pytest.raises(KeyboardInterrupt):
            r.wait(1.0)
        monkeypatch.undo()
        assert _until(lambda: emu.v_left == 0)


def test_no_robot_on_the_port_is_a_clear_fault(tmp_path):
    with pytest.raises(RobotFault, match="cannot open the Create 2"), _robot(str(tmp_path / "nope")):
        pass


# ----- RPLiDAR decoding ------------------------------------------------------------------


def test_rplidar_nodes_decode_and_resync():
    assert bytes([0xA5, 0x5A, 0x05, 0x00, 0x00, 0x40, 0x81]) == SCAN_DESCRIPTOR
    rev1 = [encode_node(a, 1000 + a, start=(a == 0)) for a in (0, 90, 180, 270)]
    rev2 = [encode_node(0, 0, start=True)]
    d = NodeDecoder()
    data = b"".join(rev1[:2]) + b"\x00\x07" + b"".join(rev1[2:]) + rev2[0]
    revs = d.feed(data)
    assert len(revs) == 1 and d.bad >= 2
    assert revs[0][:, 0].tolist() == [0, 90, 180, 270]
    assert revs[0][:, 1].tolist() == [1000, 1090, 1180, 1270]
    scan = revolution_to_scan(revs[0], 1.0, 0.0, 6.0)
    # clockwise 90 deg is the robot's right (-pi/2), sorted by CCW angle
    assert scan.angles.tolist() == pytest.approx([-math.pi, -math.pi / 2, 0.0, math.pi / 2])
    assert scan.ranges.tolist() == pytest.approx([1.18, 1.09, 1.0, 1.27])
