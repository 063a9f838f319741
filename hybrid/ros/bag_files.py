"""ROS bag files: which path is a bag, one open bag to read or to write, and the pieces every
reader of the project's bags shares (topic type checks, radar messages that do not decode, the
text files a bag carries on ``ros.files_topic``, the IMU and GNSS tables). ``rosbags`` (extra ``[ros]``) does the I/O.

Which bag: a path ending in ``.bag`` is ROS 1; a folder with a rosbag2 ``metadata.yaml`` (or a
``.db3``/``.mcap`` file inside one) is ROS 2.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml

from hybrid.data.calib import Calibration
from hybrid.data.config import DataConfig, ImuFile
from hybrid.data.gnss import GnssFixes
from hybrid.data.imu import ImuData, ImuFrame, to_body
from hybrid.data.plausibility import check_imu_plausible
from hybrid.data.radar import RadarScan
from hybrid.data.sequence import METADATA_FILE
from hybrid.errors import ConfigError, DataError
from hybrid.extras import require_extra
from hybrid.ros import messages as m
from hybrid.ros.config import RosConfig

log = logging.getLogger(__name__)

IMU_RAW_FILE = "applanix/imu_raw.csv"
IMU_BODY_FILE = "applanix/imu.csv"
GNSS_FILE = "applanix/gnss.csv"
ROS2_STORAGES = ("sqlite3", "mcap")


def require_rosbags():
    require_extra("rosbags", "ROS bags", "ros", "rosbags")


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a ROS 1 ``.bag`` or a ROS 2 bag (folder or its ``.db3``/``.mcap``)."""
    path = Path(path)
    if path.suffix == ".bag":
        return True
    if path.suffix in (".db3", ".mcap") and path.is_file():
        return _is_rosbag2_dir(path.parent)
    return path.is_dir() and _is_rosbag2_dir(path)


def _is_rosbag2_dir(folder: Path) -> bool:
    meta = folder / "metadata.yaml"
    if not meta.is_file():
        return False
    try:
        return "rosbag2_bagfile_information" in (yaml.safe_load(meta.read_text()) or {})
    except yaml.YAMLError:
        return False


def bag_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix in (".db3", ".mcap") and path.is_file():
        return path.parent
    return path


class BagWriter:
    """One open bag with lazily added connections (ROS 1 or ROS 2, by the target's form)."""

    def __init__(self, out: Path, storage: str | None) -> None:
        require_rosbags()
        from rosbags.typesys import Stores, get_typestore

        self.out = out
        if out.exists():
            raise DataError(f"{out}: already exists (a bag is never overwritten)")
        self.ros1 = out.suffix == ".bag"
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.store = get_typestore(Stores.ROS1_NOETIC)
            self.writer = Writer(out)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            storage = storage or ("mcap" if out.suffix == ".mcap" else "sqlite3")
            if storage not in ROS2_STORAGES:
                raise ConfigError(f"bag storage {storage!r}: expected one of {ROS2_STORAGES}")
            self.store = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(out, version=8, storage_plugin=plugin)
        self.connections: dict[str, Any] = {}

    def __enter__(self) -> "BagWriter":
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def write(self, topic: str, msgtype: str, t_us: int, msg: Any) -> None:
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.writer.add_connection(topic, msgtype, typestore=self.store)
            self.connections[topic] = conn
        raw = (self.store.serialize_ros1(msg, msgtype) if self.ros1
               else self.store.serialize_cdr(msg, msgtype))
        self.writer.write(conn, int(t_us) * 1000, raw)


class BagReader:
    def __init__(self, bag: str | Path) -> None:
        require_rosbags()
        from rosbags.highlevel import AnyReader

        self.path = bag_path(bag)
        if not self.path.exists():
            raise DataError(f"{self.path}: bag not found")
        try:
            self.reader = AnyReader([self.path])
            self.reader.open()
        except Exception as err:  # rosbags raises several unrelated types for unreadable bags
            raise DataError(f"{self.path}: not a readable ROS bag: {err}") from err

    def close(self) -> None:
        self.reader.close()

    def topics(self) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self.reader.connections}

    def messages(self, topics: set[str]) -> Iterator[tuple[str, str, Any]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        for conn, _, raw in self.reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, self.reader.deserialize(raw, conn.msgtype)


def check_type(bag: Path, topic: str, msgtype: str | None, expected: tuple[str, ...]) -> None:
    if msgtype is not None and msgtype not in expected:
        raise DataError(f"{bag}: topic {topic} has type {msgtype}, expected {' or '.join(expected)}")


def radar_or_skip(bag: Path, msg: Any, range_res_m: float) -> RadarScan | None:
    """The scan of a radar message, or None (with one warning naming the bag and the stamp)
    when it does not decode: a lost scan, as a folder input treats an unreadable file."""
    try:
        return m.radar_from_message(msg, range_res_m)
    except DataError as err:
        log.warning("%s: radar message at %d µs unusable, skipped: %s", bag, m.stamp_us(msg), err)
        return None


def carried_metadata(bag: Path, files: dict[str, str]) -> dict[str, Any]:
    """The sequence ``metadata.yaml`` a bag carries as a file message ({} without one)."""
    try:
        meta = yaml.safe_load(files.get(METADATA_FILE, "")) or {}
    except yaml.YAMLError as err:
        raise DataError(f"{bag}: carried {METADATA_FILE} is not valid YAML "
                        f"({str(err).splitlines()[0]})") from err
    if not isinstance(meta, dict):
        raise DataError(f"{bag}: carried {METADATA_FILE} is a {type(meta).__name__}, expected a mapping")
    return meta


def carried_files(reader: BagReader, ros: RosConfig) -> dict[str, str]:
    """The text files the bag carries on ``ros.files_topic``: relative path -> text."""
    files: dict[str, str] = {}
    if ros.files_topic in reader.topics():
        for _, _, msg in reader.messages({ros.files_topic}):
            rel, _, text = str(msg.data).partition("\n")
            files[rel] = text
    return files


def check_topics(reader: BagReader, ros: RosConfig) -> dict[str, str]:
    """The bag's topic -> type, after checking that the sensor topics have the types the readers
    take and that the radar topic is there."""
    types = reader.topics()
    check_type(reader.path, ros.radar_topic, types.get(ros.radar_topic), (m.IMAGE_TYPE,))
    check_type(reader.path, ros.camera_topic, types.get(ros.camera_topic), (m.IMAGE_TYPE, m.COMPRESSED_TYPE))
    check_type(reader.path, ros.imu_topic, types.get(ros.imu_topic), (m.IMU_TYPE,))
    check_type(reader.path, ros.gnss_topic, types.get(ros.gnss_topic), (m.NAVSAT_TYPE,))
    if ros.radar_topic not in types:
        raise DataError(f"{reader.path}: no radar topic {ros.radar_topic} (topics: {sorted(types)}); "
                        f"set ros.radar_topic")
    return types


class BagTables:
    """The IMU samples (by frame id) and the GNSS fixes of a bag's messages, collected as the
    messages pass (:meth:`add`); the same tables for the folder import, the recording read in
    place and the streaming source's IMU check.

    IMU messages must be in ``ros.imu_frame_id`` (the raw IMU frame) or ``ros.body_frame_id``;
    any other frame is refused in one line naming the bag and the stamp.
    """

    def __init__(self, bag: Path, ros: RosConfig) -> None:
        self.bag, self.ros = bag, ros
        self.imu: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        self.fixes: list[tuple[int, np.ndarray, np.ndarray]] = []

    def add(self, topic: str, msg: Any) -> None:
        """Take the message if it is on the IMU or the GNSS topic."""
        ros = self.ros
        if topic == ros.imu_topic:
            frame = str(msg.header.frame_id)
            if frame not in (ros.imu_frame_id, ros.body_frame_id):
                raise DataError(f"{self.bag}: IMU message at {m.stamp_us(msg)} µs in frame {frame!r}; "
                                f"expected ros.imu_frame_id {ros.imu_frame_id!r} (raw IMU frame) or "
                                f"ros.body_frame_id {ros.body_frame_id!r}")
            self.imu.setdefault(frame, []).append(m.imu_from_message(msg))
        elif topic == ros.gnss_topic:
            fix = m.navsatfix_to_utm(msg, ros.utm_zone, ros.utm_north)
            if fix is not None:
                self.fixes.append(fix)

    def imu_data(self, frame: str) -> ImuData:
        """The samples in ``frame`` (an id of :attr:`imu`), sorted by stamp, gravity included."""
        rows = sorted(self.imu[frame], key=lambda r: r[0])
        return ImuData(np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
                       np.stack([r[2] for r in rows]),
                       ImuFrame.IMU if frame == self.ros.imu_frame_id else ImuFrame.APPLANIX, True)

    def imu_body(self, data: DataConfig, calib: Calibration, where: str) -> ImuData:
        """Body-frame samples, checked as a folder's IMU file is
        (:func:`hybrid.data.plausibility.check_imu_plausible`); messages in both frames:
        ``data.imu_file`` picks which."""
        ros = self.ros
        raw = ros.imu_frame_id in self.imu and (data.imu_file is ImuFile.IMU_RAW
                                                or ros.body_frame_id not in self.imu)
        body = to_body(self.imu_data(ros.imu_frame_id if raw else ros.body_frame_id), calib)
        check_imu_plausible(body, where)  # units, frame, gravity: refused in one line
        return body

    def gnss(self) -> GnssFixes | None:
        """The fixes sorted by stamp (None without any)."""
        if not self.fixes:
            return None
        fixes = sorted(self.fixes, key=lambda g: g[0])
        return GnssFixes(np.array([g[0] for g in fixes], np.int64), np.stack([g[1] for g in fixes]),
                         np.stack([g[2] for g in fixes]))
