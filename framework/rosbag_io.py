"""ROS 1 and ROS 2 bags without ROS: read a recorded robot's laser scans and odometry, write bags.

Reading and writing go through ``rosbags`` (pure Python; the ``ros`` extra): ROS 1 ``.bag`` files
and ROS 2 bag folders (``metadata.yaml`` plus sqlite3 ``.db3`` or ``.mcap`` storage).

* Scans: ``sensor_msgs/LaserScan``, timed by ``header.stamp``. Beams outside
  ``[range_min, range_max)``, and non-finite ones (REP 117: ``+inf`` = no return), are no returns
  (``nan``).
* Odometry: ``nav_msgs/Odometry`` (its pose), or the ``odom -> base_link`` transforms of ``/tf``;
  interpolated at each scan's stamp (exact where a sample has the scan's stamp).
* The laser's mounting: the chain of ``/tf_static`` (or ``/tf``) transforms from the base frame
  to the scan's ``frame_id``, projected to the plane.
* Topics are chosen automatically where the bag has one candidate; otherwise
  :class:`BagTopics` names them, and errors list what the bag holds.

A ``LaserScan`` stores angles and ranges as float32. Read back, a float32 range is taken as the
shortest decimal that rounds to it, and an angle as the multiple of pi/d (d up to 12) that rounds
to it where there is one: a driver's decimal millimetres and a nominal ``-pi/2`` come back exactly,
so a log converted to a bag reads back the numbers it had; any other value keeps its float32 value
(the choice is within half a float32 step of it either way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from covplan.errors import MissionError
from covplan.types import Pose2D, wrap_angle

if TYPE_CHECKING:
    from covplan.slam_eval import CarmenLog

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"


class BagTopics(BaseModel):
    """Which topics and frames of a bag to read; ``None`` = choose where the bag leaves one choice."""

    model_config = ConfigDict(extra="forbid")

    scan_topic: str | None = Field(None, description="sensor_msgs/LaserScan topic; default the only one")
    odom_topic: str | None = Field(
        None, description="nav_msgs/Odometry topic, or a tf2_msgs/TFMessage topic such as /tf; "
        "default the only Odometry topic, else /tf")
    odom_frame: str = Field("odom", description="parent frame of the odometry transforms read from /tf")
    base_frame: str = Field("base_link", description="the robot's frame (child of the odometry)")
    truth_topic: str | None = Field(
        None, description="a pose topic with the ground truth of the base (never an odometry candidate)")


def _require_rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise MissionError(
            "reading or writing ROS bags needs the 'rosbags' package: pip install 'covplan-slam[ros]'"
        ) from None


def is_bag(path: str | Path) -> bool:
    """True for a ROS 1 ``.bag`` file, a ROS 2 bag folder, or a ROS 2 bag's ``.db3``/``.mcap`` file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").exists()
    return p.suffix == ".bag" or (p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists())


def _bag_root(path: Path) -> Path:
    """The path ``AnyReader`` opens: the ``.bag`` file, or the ROS 2 bag's folder."""
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return path


# ----- float32 recovery --------------------------------------------------------------------


def decimal_from_float32(values: np.ndarray, max_decimals: int = 9) -> np.ndarray:
    """Each float32 value as the decimal with the fewest decimals (up to ``max_decimals``) that
    rounds to it in float32, as float64; values with none keep their float32 value. Non-finite
    values stay as they are."""
    v32 = np.asarray(values, dtype=np.float32)
    v = v32.astype(np.float64)
    out = v.copy()
    todo = np.isfinite(v)
    for k in range(max_decimals + 1):
        if not todo.any():
            break
        scale = 10.0**k
        with np.errstate(over="ignore", invalid="ignore"):
            c = np.round(v[todo] * scale) / scale
            ok = c.astype(np.float32) == v32[todo]
        idx = np.flatnonzero(todo)[ok]
        out[idx] = c[ok]
        todo[idx] = False
    return out


def angle_from_float32(value: float, max_denominator: int = 12) -> float:
    """A float32 angle as the multiple of pi/d (d <= ``max_denominator``) that rounds to it in
    float32, else as the shortest decimal that does (:func:`decimal_from_float32`)."""
    v32 = np.float32(value)
    for d in range(1, max_denominator + 1):
        k = round(float(v32) * d / math.pi)
        c = k * math.pi / d
        if np.float32(c) == v32:
            return c
    return float(decimal_from_float32(np.array([v32]))[0])


# ----- reading -----------------------------------------------------------------------------


@dataclass
class BagContents:
    """What :func:`bag_topics` found: topic -> (message type, message count)."""

    path: Path
    topics: dict[str, tuple[str, int]]

    def of_type(self, msgtype: str) -> list[str]:
        return sorted(t for t, (typ, _) in self.topics.items() if typ == msgtype)

    def describe(self) -> str:
        if not self.topics:
            return "the bag has no topics"
        return "topics found: " + ", ".join(f"{t} ({typ.replace('/msg/', '/')}, {n})"
                                            for t, (typ, n) in sorted(self.topics.items()))


def _reader(path: Path):
    _require_rosbags()
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise MissionError("no such bag", file=path)
    # ROS 2 bags recorded before Iron carry no message definitions: read them with Humble's
    return AnyReader([_bag_root(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))


def bag_topics(path: str | Path) -> BagContents:
    """The topics of a bag with their types and message counts."""
    path = Path(path)
    try:
        with _reader(path) as reader:
            return BagContents(path, {t: (info.msgtype or "", info.msgcount)
                                      for t, info in reader.topics.items()})
    except MissionError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds; all mean "not readable"
        raise MissionError(f"cannot read the bag: {exc}", file=path) from None


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def _yaw(q: Any) -> float:
    """The heading of a quaternion (rotation about z of its projection to the plane); a rotation
    about z alone as ``2 atan2(z, w)``, which gives back the yaw it was made from more often."""
    if q.x == 0.0 and q.y == 0.0:
        z, w = (q.z, q.w) if q.w >= 0.0 else (-q.z, -q.w)
        return 2.0 * math.atan2(z, w)
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _frame(name: str) -> str:
    return name.lstrip("/")


def _choose_scan_topic(contents: BagContents, topics: BagTopics) -> str:
    scans = contents.of_type(LASER_SCAN)
    if topics.scan_topic is not None:
        if topics.scan_topic not in contents.topics:
            raise MissionError(f"no topic {topics.scan_topic} in the bag; {contents.describe()}",
                               file=contents.path)
        if contents.topics[topics.scan_topic][0] != LASER_SCAN:
            raise MissionError(f"{topics.scan_topic} is not a sensor_msgs/LaserScan topic; "
                               f"{contents.describe()}", file=contents.path)
        return topics.scan_topic
    if not scans:
        raise MissionError(f"no sensor_msgs/LaserScan topic in the bag; {contents.describe()}",
                           file=contents.path)
    if len(scans) > 1:
        raise MissionError(f"several LaserScan topics ({', '.join(scans)}): choose one with "
                           "scan_topic (--scan-topic)", file=contents.path)
    return scans[0]


def _choose_odometry(contents: BagContents, topics: BagTopics) -> tuple[str, str]:
    """(topic, 'odometry' | 'tf')."""
    if topics.odom_topic is not None:
        t = topics.odom_topic
        if t not in contents.topics:
            raise MissionError(f"no topic {t} in the bag; {contents.describe()}", file=contents.path)
        typ = contents.topics[t][0]
        if typ == ODOMETRY:
            return t, "odometry"
        if typ == TF_MESSAGE:
            return t, "tf"
        raise MissionError(f"{t} is neither nav_msgs/Odometry nor tf2_msgs/TFMessage; "
                           f"{contents.describe()}", file=contents.path)
    odoms = [t for t in contents.of_type(ODOMETRY) if t != topics.truth_topic]
    if len(odoms) == 1:
        return odoms[0], "odometry"
    if len(odoms) > 1:
        raise MissionError(f"several Odometry topics ({', '.join(odoms)}): choose one with "
                           "odom_topic (--odom-topic), or /tf", file=contents.path)
    if contents.topics.get("/tf", ("", 0))[0] == TF_MESSAGE:
        return "/tf", "tf"
    raise MissionError("no odometry in the bag (neither a nav_msgs/Odometry topic nor /tf); "
                       f"{contents.describe()}", file=contents.path)


def _tf_edges(msg: Any) -> list[tuple[str, str, float, float, float, float]]:
    """(parent, child, stamp, x, y, yaw) of every transform in a TFMessage."""
    out = []
    for tr in msg.transforms:
        t, q = tr.transform.translation, tr.transform.rotation
        out.append((_frame(tr.header.frame_id), _frame(tr.child_frame_id), _stamp(tr.header),
                    float(t.x), float(t.y), _yaw(q)))
    return out


def _static_offset(edges: dict[tuple[str, str], Pose2D], base: str, laser: str) -> Pose2D | None:
    """The laser's pose in the base frame by a chain of transforms (either direction), or None."""
    if not laser or laser == base:
        return Pose2D(0.0, 0.0, 0.0)
    nbrs: dict[str, list[tuple[str, Pose2D]]] = {}
    for (a, b), p in edges.items():
        nbrs.setdefault(a, []).append((b, p))
        inv = p.between(Pose2D(0.0, 0.0, 0.0))  # b's frame -> a: the inverse transform
        nbrs.setdefault(b, []).append((a, inv))
    seen = {base: Pose2D(0.0, 0.0, 0.0)}
    queue = [base]
    while queue:
        f = queue.pop(0)
        for g, p in nbrs.get(f, []):
            if g not in seen:
                seen[g] = seen[f].compose(p)
                queue.append(g)
    return seen.get(laser)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses (x, y, theta) at ``query`` times, linear between the samples (heading along the
    shorter arc); a query equal to a sample's time gets that sample exactly."""
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    query = np.asarray(query, dtype=float)
    if len(times) == 1:
        return np.repeat(poses, len(query), axis=0)
    j = np.clip(np.searchsorted(times, query, side="right"), 1, len(times) - 1)
    i = j - 1
    span = times[j] - times[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(span > 0, (query - times[i]) / span, 0.0)
    out = np.where((w == 1.0)[:, None], poses[j], poses[i])
    moving = (w != 0.0) & (w != 1.0)
    if moving.any():
        a, b, ww = poses[i[moving]], poses[j[moving]], w[moving]
        out[moving, 0] = a[:, 0] + ww * (b[:, 0] - a[:, 0])
        out[moving, 1] = a[:, 1] + ww * (b[:, 1] - a[:, 1])
        out[moving, 2] = wrap_angle(a[:, 2] + ww * wrap_angle(b[:, 2] - a[:, 2]))
    return out


def read_bag(path: str | Path, topics: BagTopics | None = None) -> CarmenLog:
    """Read a bag into the same records as a CARMEN log: one laser record per scan, with the
    laser's pose from the odometry (interpolated at the scan's stamp) and the laser mounting.

    Scans before the first or after the last odometry sample are left out (``params`` says how
    many). Raises :class:`MissionError` naming the topics found where the choice is unclear.
    """
    from covplan.slam_eval import CarmenLog, OdomRecord

    path = Path(path)
    topics = topics or BagTopics()
    contents = bag_topics(path)
    scan_topic = _choose_scan_topic(contents, topics)
    odom_topic, mode = _choose_odometry(contents, topics)
    if topics.truth_topic is not None and topics.truth_topic == odom_topic:
        raise MissionError(f"{odom_topic} cannot be both the odometry and the ground truth", file=path)
    got = _BagRecords(scan_topic, odom_topic, mode, _frame(topics.base_frame), _frame(topics.odom_frame))
    got.read(path)
    got.check(path, contents)
    got.scans.sort(key=lambda s: s[0])
    got.odom.sort(key=lambda o: o[0])
    ot = np.array([o[0] for o in got.odom])
    op = np.array([o[1:] for o in got.odom])
    keep = [s for s in got.scans if ot[0] <= s[0] <= ot[-1]]
    if not keep:
        raise MissionError(f"no scan on {scan_topic} lies within the odometry's time span "
                           f"({ot[0]:.3f}-{ot[-1]:.3f} s)", file=path)
    poses = interpolate_poses(ot, op, np.array([s[0] for s in keep]))
    records = _laser_records(keep, poses, got.static, got.base, path)
    params = {"source": "rosbag", "scan_topic": scan_topic, "odometry": odom_topic,
              "odometry_kind": mode, "scans_outside_odometry": str(len(got.scans) - len(keep))}
    truth = read_bag_trajectory(path, topics.truth_topic) if topics.truth_topic else None
    if truth is not None:
        params["truth_topic"] = topics.truth_topic
    return CarmenLog(records, [OdomRecord(o[0], Pose2D(*o[1:]), 0.0, 0.0) for o in got.odom], params, truth)


class _BagRecords:
    """What :func:`read_bag` collects from a bag's messages: the scans (stamp, frame, beam angles,
    ranges with no-returns as NaN, max range), the odometry (stamp, x, y, yaw) from Odometry
    messages or ``odom -> base`` transforms, and the static transforms (the mountings)."""

    def __init__(self, scan_topic: str, odom_topic: str, mode: str, base: str, odom_frame: str) -> None:
        self.scan_topic, self.odom_topic, self.mode = scan_topic, odom_topic, mode
        self.base, self.odom_frame = base, odom_frame
        self.scans: list[tuple[float, str, np.ndarray, np.ndarray, float]] = []
        self.odom: list[tuple[float, float, float, float]] = []
        self.static: dict[tuple[str, str], Pose2D] = {}
        self._angles: dict[tuple, np.ndarray] = {}

    def read(self, path: Path) -> None:
        wanted = {self.scan_topic, self.odom_topic, "/tf_static", "/tf"}
        try:
            with _reader(path) as reader:
                conns = [c for c in reader.connections if c.topic in wanted]
                for conn, _, raw in reader.messages(connections=conns):
                    msg = reader.deserialize(raw, conn.msgtype)
                    if conn.topic == self.scan_topic:
                        self.scans.append(self._scan(msg))
                    elif conn.msgtype == TF_MESSAGE:
                        self._transforms(conn.topic, msg)
                    elif self.mode == "odometry" and conn.topic == self.odom_topic:
                        p = msg.pose.pose
                        self.odom.append((_stamp(msg.header), float(p.position.x), float(p.position.y),
                                          _yaw(p.orientation)))
        except MissionError:
            raise
        except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds; all mean "not readable"
            raise MissionError(f"cannot read the bag: {exc}", file=path) from None

    def _scan(self, msg: Any) -> tuple[float, str, np.ndarray, np.ndarray, float]:
        ranges = decimal_from_float32(np.asarray(msg.ranges, dtype=np.float32))
        n = len(ranges)
        key = (n, float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment))
        if key not in self._angles:
            self._angles[key] = _beam_angles(n, *key[1:])
        rmin = float(decimal_from_float32(np.array([msg.range_min]))[0])
        rmax = float(decimal_from_float32(np.array([msg.range_max]))[0])
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(ranges) | (ranges < rmin) | (ranges <= 0.0) | (ranges >= rmax)
        ranges[bad] = np.nan
        return _stamp(msg.header), _frame(msg.header.frame_id), self._angles[key], ranges, rmax

    def _transforms(self, topic: str, msg: Any) -> None:
        odom_edge = (self.odom_frame, self.base)
        for parent, child, t, x, y, yaw in _tf_edges(msg):
            if self.mode == "tf" and topic == self.odom_topic and (parent, child) == odom_edge:
                self.odom.append((t, x, y, yaw))
            elif topic == "/tf_static":
                self.static[(parent, child)] = Pose2D(x, y, yaw)
            elif (parent, child) != odom_edge:  # a mounting sent on /tf
                self.static.setdefault((parent, child), Pose2D(x, y, yaw))

    def check(self, path: Path, contents: BagContents) -> None:
        """A MissionError where the bag held no scans or no odometry, naming what it holds."""
        if not self.scans:
            raise MissionError(f"no messages on {self.scan_topic}; {contents.describe()}", file=path)
        if not self.odom:
            if self.mode == "tf":
                found = ", ".join(f"{a} -> {b}" for a, b in sorted(self.static)) or "none"
                raise MissionError(
                    f"no {self.odom_frame} -> {self.base} transform on {self.odom_topic}; frame pairs found: "
                    f"{found} (set odom_frame / base_frame: --odom-frame, --base-frame)", file=path)
            raise MissionError(f"no messages on {self.odom_topic}; {contents.describe()}", file=path)


def _laser_records(keep: list[tuple[float, str, np.ndarray, np.ndarray, float]], poses: np.ndarray,
                   static: dict[tuple[str, str], Pose2D], base: str, path: Path) -> list:
    """One LaserRecord per kept scan: the odometry pose at its stamp and the laser's pose, the
    odometry composed with the mounting of the scan's frame (a MissionError where none is known)."""
    from covplan.slam_eval import LaserRecord

    offsets: dict[str, Pose2D] = {}
    records = []
    for (t, frame, angles, ranges, rmax), pose in zip(keep, poses, strict=True):
        if frame not in offsets:
            off = _static_offset(static, base, frame)
            if off is None:
                raise MissionError(
                    f"no transform from {base} to the scan's frame {frame!r} in /tf_static or /tf; "
                    "frame pairs found: " + (", ".join(f"{a} -> {b}" for a, b in sorted(static)) or "none"),
                    file=path)
            offsets[frame] = off
        off = offsets[frame]
        odom_pose = Pose2D(float(pose[0]), float(pose[1]), float(pose[2]))
        laser_pose = odom_pose if off == Pose2D(0.0, 0.0, 0.0) else odom_pose.compose(off)
        records.append(LaserRecord(t, angles, ranges, rmax, laser_pose, odom_pose, t))
    return records


POSE_TYPES = (ODOMETRY, "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped")


def read_bag_trajectory(path: str | Path, topic: str) -> np.ndarray:
    """The planar poses of a pose topic (``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped`` or
    ``PoseWithCovarianceStamped``, e.g. a ground truth) as rows (t, x, y, yaw), sorted by stamp."""
    path = Path(path)
    contents = bag_topics(path)
    if topic not in contents.topics:
        raise MissionError(f"no topic {topic} in the bag; {contents.describe()}", file=path)
    typ = contents.topics[topic][0]
    if typ not in POSE_TYPES:
        raise MissionError(f"{topic} is {typ.replace('/msg/', '/')}, not a pose topic "
                           "(nav_msgs/Odometry, geometry_msgs/PoseStamped or PoseWithCovarianceStamped)",
                           file=path)
    rows = []
    try:
        with _reader(path) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, _, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                pose = msg.pose if typ == "geometry_msgs/msg/PoseStamped" else msg.pose.pose
                rows.append((_stamp(msg.header), float(pose.position.x), float(pose.position.y),
                             _yaw(pose.orientation)))
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds; all mean "not readable"
        raise MissionError(f"cannot read the bag: {exc}", file=path) from None
    arr = np.array(rows, dtype=float).reshape(-1, 4)
    return arr[np.argsort(arr[:, 0], kind="stable")]


def _beam_angles(n: int, angle_min: float, angle_max: float, increment: float) -> np.ndarray:
    """Beam angles from a LaserScan's float32 fields: evenly from ``angle_min`` to ``angle_max``
    where the increment agrees with that (within float32), else ``angle_min + i * increment``."""
    a0 = angle_from_float32(angle_min)
    if n < 2:
        return np.full(n, a0)
    a1 = angle_from_float32(angle_max)
    step = (a1 - a0) / (n - 1)
    if abs(step - increment) <= 1e-6 * max(1.0, abs(increment)):
        return a0 + np.arange(n) * step
    return a0 + np.arange(n) * float(increment)


# ----- writing -----------------------------------------------------------------------------


def _typestore(ros: int):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if ros == 1:
        store = get_typestore(Stores.ROS1_NOETIC)
        if TF_MESSAGE not in store.fielddefs:
            store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


def write_bag(
    log: CarmenLog,
    path: str | Path,
    *,
    ros: Literal[1, 2] = 1,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    tf: bool = True,
    odom_frame: str = "odom",
    base_frame: str = "base_link",
    laser_frame: str = "laser",
    truth: np.ndarray | None = None,
    truth_topic: str = "/ground_truth",
    truth_frame: str = "map",
) -> Path:
    """Write a log's scans as ``sensor_msgs/LaserScan``, its odometry as ``nav_msgs/Odometry``
    (and, with ``tf``, as ``odom -> base_link`` on ``/tf``), the laser mounting on ``/tf_static``.

    Every scan gets an odometry message at its own stamp (the record's odometry pose), so a
    reader needs no interpolation; no-return beams are written ``+inf``, ``range_max`` is the
    log's maximum range. ``ros=1`` writes a ``.bag`` file, ``ros=2`` a bag folder with
    ``storage``. The mounting is taken from the first record (the log must keep it fixed).
    ``truth`` (rows t, x, y, theta: a reference trajectory of the base) goes to ``truth_topic``
    as ``nav_msgs/Odometry`` in ``truth_frame``.
    """
    _require_rosbags()
    path = Path(path)
    if path.exists():
        raise MissionError("the bag exists already; not overwriting it", file=path)
    store = _typestore(ros)
    first = log.scans[0]
    mount = _fixed_mounting(log)
    msgs = _Messages(store, ros, base_frame)
    with _open_writer(path, ros, storage) as writer:
        c_scan = writer.add_connection(scan_topic, LASER_SCAN, typestore=store)
        c_odom = writer.add_connection(odom_topic, ODOMETRY, typestore=store)
        c_tf = writer.add_connection("/tf", TF_MESSAGE, typestore=store) if tf else None
        c_static = writer.add_connection("/tf_static", TF_MESSAGE, typestore=store)
        static = msgs.tf([msgs.transform(first.t, base_frame, laser_frame, mount)])
        _, ns0 = msgs.header(first.t, base_frame)
        writer.write(c_static, ns0, static)
        if truth is not None:
            c_truth = writer.add_connection(truth_topic, ODOMETRY, typestore=store)
            for t, x, y, th in np.asarray(truth, dtype=float).reshape(-1, 4):
                writer.write(c_truth, *msgs.odometry(float(t), truth_frame, Pose2D(float(x), float(y), float(th))))
        for rec in log.scans:
            p = rec.odom_pose
            ns, data = msgs.odometry(rec.t, odom_frame, p)
            writer.write(c_odom, ns, data)
            if c_tf is not None:
                writer.write(c_tf, ns, msgs.tf([msgs.transform(rec.t, odom_frame, base_frame, p)]))
            writer.write(c_scan, *msgs.scan(rec, laser_frame))
    return path


def _fixed_mounting(log: CarmenLog) -> Pose2D:
    """The laser's mounting (its pose in the odometry's frame), the same in every record; a
    MissionError where it changes (one static transform cannot hold it)."""
    first = log.scans[0]
    mount = first.odom_pose.between(first.laser_pose)
    for rec in log.scans:
        d = rec.odom_pose.between(rec.laser_pose)
        if max(abs(d.x - mount.x), abs(d.y - mount.y), abs(float(wrap_angle(d.theta - mount.theta)))) > 1e-6:
            raise MissionError("the laser's mounting changes along the log; it cannot be one static transform")
    return mount


def _open_writer(path: Path, ros: int, storage: str) -> Any:
    """A rosbags writer: a ROS 1 ``.bag`` file, or a ROS 2 bag folder with ``storage``."""
    if ros == 1:
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(path)
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    return Writer2(path, version=9, storage_plugin=plugin)


class _Messages:
    """Serialised messages for one bag. Every header takes the next sequence number (ROS 1 keeps
    it), so messages must be made in the order they are written."""

    def __init__(self, store: Any, ros: int, base_frame: str) -> None:
        self.T, self.ros, self.base_frame, self.seq = store.types, ros, base_frame, 0
        self.ser = store.serialize_ros1 if ros == 1 else store.serialize_cdr
        self.cov = np.zeros(36, dtype=np.float64)
        self.zero_twist = self.T["geometry_msgs/msg/TwistWithCovariance"](
            twist=self.T["geometry_msgs/msg/Twist"](linear=self.vec(0, 0), angular=self.vec(0, 0)),
            covariance=self.cov)

    def header(self, t: float, frame: str) -> tuple[Any, int]:
        """A header stamped ``t`` in ``frame``, and the stamp in nanoseconds."""
        T = self.T
        sec = math.floor(t)
        nsec = round((t - sec) * 1e9)
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        stamp = T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nsec))
        self.seq += 1
        if self.ros == 1:
            return T["std_msgs/msg/Header"](seq=self.seq, stamp=stamp, frame_id=frame), sec * 1_000_000_000 + nsec
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame), sec * 1_000_000_000 + nsec

    def quat(self, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))

    def vec(self, x: float, y: float) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0)

    def transform(self, t: float, parent: str, child: str, p: Pose2D) -> Any:
        T = self.T
        h, _ = self.header(t, parent)
        return T["geometry_msgs/msg/TransformStamped"](
            header=h, child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=self.vec(p.x, p.y), rotation=self.quat(p.theta)))

    def tf(self, transforms: list[Any]) -> bytes:
        return self.ser(self.T[TF_MESSAGE](transforms=transforms), TF_MESSAGE)

    def odometry(self, t: float, frame: str, p: Pose2D) -> tuple[int, bytes]:
        """An Odometry message of the base at ``p`` in ``frame`` (no twist), with its stamp."""
        T = self.T
        h, ns = self.header(t, frame)
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p.x, y=p.y, z=0.0), orientation=self.quat(p.theta))
        om = T[ODOMETRY](header=h, child_frame_id=self.base_frame, twist=self.zero_twist,
                         pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=self.cov))
        return ns, self.ser(om, ODOMETRY)

    def scan(self, rec: Any, frame: str) -> tuple[int, bytes]:
        """A LaserScan of a log record: no-return beams ``+inf``, ``range_max`` the log's range."""
        n = len(rec.ranges)
        a0, a1 = float(rec.angles[0]), float(rec.angles[-1])
        ranges = np.where(np.isfinite(rec.ranges), rec.ranges, np.inf).astype(np.float32)
        h, ns = self.header(rec.t, frame)
        scan = self.T[LASER_SCAN](
            header=h, angle_min=a0, angle_max=a1, angle_increment=(a1 - a0) / (n - 1) if n > 1 else 0.0,
            time_increment=0.0, scan_time=0.0, range_min=0.0, range_max=float(rec.max_range),
            ranges=ranges, intensities=np.zeros(0, dtype=np.float32))
        return ns, self.ser(scan, LASER_SCAN)
