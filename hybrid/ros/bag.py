"""ROS bags in and out: ROS 1 ``.bag`` files and ROS 2 bag folders (``sqlite3`` ``.db3`` or
``mcap``), read and written with the pure-Python ``rosbags`` package (extra ``[ros]``).

* :func:`export_bag`: a Boreas-layout sequence as a bag (``hybrid export-bag SEQ OUT``): radar,
  camera, IMU and GNSS as sensor messages (:mod:`hybrid.ros.messages`), and the files without a
  message type (ground-truth pose CSVs, calibration, ``metadata.yaml``) as ``std_msgs/String``
  on ``ros.files_topic``.
* :func:`import_bag`: a bag as a Boreas folder, byte-for-byte the same data (radar rows, camera
  pixels, IMU and file text exact; GNSS through latitude/longitude to < 1e-6 m): what
  ``hybrid run-sequence BAG`` runs, so a bag goes through whichever pipeline reads folders.
* :class:`BagSource`: the bag as one time-ordered stream of sensor messages (IMU in the body
  frame, :class:`~hybrid.data.radar.RadarScan`, RGB, GNSS in ENU) for :class:`hybrid.Estimator`.
* :class:`OdometryBagWriter`: estimates as ``nav_msgs/Odometry`` with the ROS-order covariance.

Which bag: a path ending in ``.bag`` is ROS 1; a folder with a rosbag2 ``metadata.yaml`` (or a
``.db3``/``.mcap`` file inside one) is ROS 2. Foreign bags: topics from ``ros.*`` (``--set``),
calibration from a Boreas ``calib/`` folder (``--calib``) when the bag carries none, radar bin
size from ``data.radar_range_res_m`` when no ``metadata.yaml`` travels with it.
"""
from __future__ import annotations

import logging
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml

from hybrid.data.calib import Calibration, read_calibration
from hybrid.data.camera import write_camera_png
from hybrid.data.config import DataConfig
from hybrid.data.fileio import decode_image_source, write_text_atomic
from hybrid.data.gnss import GnssFixes, write_gnss_csv
from hybrid.data.imu import ImuData, ImuFrame, read_imu_csv, to_body, write_imu_csv
from hybrid.data.radar import RadarScan, encode_radar_png
from hybrid.data.sequence import METADATA_FILE, BoreasSequence, radar_range_res_m
from hybrid.errors import ConfigError, DataError
from hybrid.extras import require_extra
from hybrid.messages import CameraMessage, GnssMessage, ImuMessage, RadarMessage
from hybrid.outdir import path_below, safe_name
from hybrid.ros import messages as m
from hybrid.ros.config import RosConfig

log = logging.getLogger(__name__)

IMU_RAW_FILE = "applanix/imu_raw.csv"
IMU_BODY_FILE = "applanix/imu.csv"
GNSS_FILE = "applanix/gnss.csv"
_ROS2_STORAGES = ("sqlite3", "mcap")


def _rosbags():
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


def _bag_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix in (".db3", ".mcap") and path.is_file():
        return path.parent
    return path


# --- writing -----------------------------------------------------------------------------------

class _BagWriter:
    """One open bag with lazily added connections (ROS 1 or ROS 2, by the target's form)."""

    def __init__(self, out: Path, storage: str | None) -> None:
        _rosbags()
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
            if storage not in _ROS2_STORAGES:
                raise ConfigError(f"bag storage {storage!r}: expected one of {_ROS2_STORAGES}")
            self.store = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(out, version=8, storage_plugin=plugin)
        self.connections: dict[str, Any] = {}

    def __enter__(self) -> "_BagWriter":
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


def _text_files(seq_root: Path, skip: set[str]) -> list[str]:
    files = [METADATA_FILE] if (seq_root / METADATA_FILE).is_file() else []
    for sub in ("applanix", "calib"):
        if (seq_root / sub).is_dir():
            files += sorted(f"{sub}/{p.name}" for p in (seq_root / sub).iterdir() if p.is_file())
    return [f for f in files if f not in skip]


def export_bag(sequence: str | Path, out: str | Path, ros: RosConfig | None = None,
               data: DataConfig | None = None, storage: str | None = None) -> Path:
    """Write the Boreas-layout ``sequence`` as a bag at ``out`` and return ``out``.

    ``out`` ending in ``.bag``: ROS 1; otherwise a ROS 2 bag folder (``storage`` ``sqlite3``,
    the default, or ``mcap``; a name ending in ``.mcap`` picks mcap). The IMU file the reader
    uses (``data.imu_file``) becomes ``sensor_msgs/Imu`` in its own frame (``imu_raw.csv``:
    ``ros.imu_frame_id``; ``imu.csv``: ``ros.body_frame_id``); ``applanix/gnss.csv`` becomes
    ``NavSatFix`` (UTM zone ``ros.utm_zone``). Written to a temporary name and renamed.

    Raises:
        DataError: ``out`` exists, and the reader's errors on the sequence.
    """
    ros = RosConfig() if ros is None else ros
    data = DataConfig() if data is None else data
    seq = BoreasSequence(sequence, data)
    out = Path(out)
    if out.exists():
        raise DataError(f"{out}: already exists (a bag is never overwritten)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    tmp = tmp_dir / out.name
    try:
        _write_bag(seq, tmp, ros, storage)
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return out


def _write_bag(seq: BoreasSequence, out: Path, ros: RosConfig, storage: str | None) -> None:
    imu_rel = IMU_RAW_FILE if seq.imu_path.name == Path(IMU_RAW_FILE).name else IMU_BODY_FILE
    imu_frame = ros.imu_frame_id if imu_rel == IMU_RAW_FILE else ros.body_frame_id
    t_first = int(min([*seq.radar_stamps_us[:1], *seq.camera_stamps_us[:1]]))
    with _BagWriter(out, storage) as bag:
        st = bag.store
        for rel in _text_files(seq.root, {imu_rel, GNSS_FILE}):
            text = (seq.root / rel).read_text()
            bag.write(ros.files_topic, m.STRING_TYPE, t_first, m.string_message(st, f"{rel}\n{text}"))
        imu = read_imu_csv(seq.root / imu_rel)
        for t, w, a in zip(imu.t_us, imu.omega, imu.acc):
            bag.write(ros.imu_topic, m.IMU_TYPE, int(t), m.imu_message(st, int(t), w, a, imu_frame))
        for i in range(len(seq.radar_stamps_us)):
            pixels, _ = decode_image_source(seq.radar_path(i), "radar", "scan")
            scan = _scan_from_pixels(pixels)
            bag.write(ros.radar_topic, m.IMAGE_TYPE, scan.t_us,
                      m.radar_message(st, scan, ros.radar_frame_id))
        for i, t in enumerate(seq.camera_stamps_us):
            path = seq.camera_path(i)
            if ros.camera_compressed:
                bag.write(ros.camera_topic, m.COMPRESSED_TYPE, int(t),
                          m.compressed_image_message(st, int(t), path.read_bytes(), ros.camera_frame_id))
            else:
                rgb = _native_rgb(path)
                bag.write(ros.camera_topic, m.IMAGE_TYPE, int(t),
                          m.image_message(st, int(t), rgb, ros.camera_frame_id))
        gnss = seq.gnss() if (seq.root / GNSS_FILE).is_file() else None
        if gnss is not None:
            for t, p, s in zip(gnss.t_us, gnss.pos_enu, gnss.sigma_enu_m):
                bag.write(ros.gnss_topic, m.NAVSAT_TYPE, int(t),
                          m.navsatfix_message(st, int(t), p, s, ros.gnss_frame_id, ros.utm_zone,
                                              ros.utm_north))


def _scan_from_pixels(pixels: np.ndarray) -> RadarScan:
    from hybrid.data.radar import decode_radar_png

    return decode_radar_png(pixels, 1.0)  # bin size is not carried by the rows


def _native_rgb(path: Path) -> np.ndarray:
    import cv2

    img, _ = decode_image_source(path, "camera", "image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB)


# --- reading -----------------------------------------------------------------------------------

class _BagReader:
    def __init__(self, bag: str | Path) -> None:
        _rosbags()
        from rosbags.highlevel import AnyReader

        self.path = _bag_path(bag)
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


def _check_type(bag: Path, topic: str, msgtype: str | None, expected: tuple[str, ...]) -> None:
    if msgtype is not None and msgtype not in expected:
        raise DataError(f"{bag}: topic {topic} has type {msgtype}, expected {' or '.join(expected)}")


def _radar_or_skip(bag: Path, msg: Any, range_res_m: float) -> RadarScan | None:
    """The scan of a radar message, or None (with one warning naming the bag and the stamp)
    when it does not decode: a lost scan, as a folder input treats an unreadable file."""
    try:
        return m.radar_from_message(msg, range_res_m)
    except DataError as err:
        log.warning("%s: radar message at %d µs unusable, skipped: %s", bag, m.stamp_us(msg), err)
        return None


def _carried_metadata(bag: Path, files: dict[str, str]) -> dict[str, Any]:
    """The sequence ``metadata.yaml`` a bag carries as a file message ({} without one)."""
    try:
        meta = yaml.safe_load(files.get(METADATA_FILE, "")) or {}
    except yaml.YAMLError as err:
        raise DataError(f"{bag}: carried {METADATA_FILE} is not valid YAML "
                        f"({str(err).splitlines()[0]})") from err
    if not isinstance(meta, dict):
        raise DataError(f"{bag}: carried {METADATA_FILE} is a {type(meta).__name__}, expected a mapping")
    return meta


def import_bag(bag: str | Path, out_root: str | Path, ros: RosConfig | None = None,
               calib_dir: str | Path | None = None, name: str | None = None,
               overwrite: bool = False) -> Path:
    """Write the bag as a Boreas-layout sequence folder under ``out_root`` and return it.

    The folder is named ``name``, else the ``name`` in a carried ``metadata.yaml``, else the
    bag's stem. IMU messages in ``ros.imu_frame_id`` go to ``applanix/imu_raw.csv``, in
    ``ros.body_frame_id`` to ``applanix/imu.csv``; NavSatFix to ``applanix/gnss.csv``.

    Raises:
        DataError: unreadable bag, a sensor topic of the wrong type, no radar messages, IMU in
            an unknown frame, no calibration in the bag and no ``calib_dir``.
    """
    ros = RosConfig() if ros is None else ros
    reader = _BagReader(bag)
    path = reader.path
    try:
        types = reader.topics()
        _check_type(path, ros.radar_topic, types.get(ros.radar_topic), (m.IMAGE_TYPE,))
        _check_type(path, ros.camera_topic, types.get(ros.camera_topic), (m.IMAGE_TYPE, m.COMPRESSED_TYPE))
        _check_type(path, ros.imu_topic, types.get(ros.imu_topic), (m.IMU_TYPE,))
        _check_type(path, ros.gnss_topic, types.get(ros.gnss_topic), (m.NAVSAT_TYPE,))
        if ros.radar_topic not in types:
            raise DataError(f"{path}: no radar topic {ros.radar_topic} (topics: {sorted(types)}); "
                            f"set ros.radar_topic")
        files = {}
        if ros.files_topic in types:
            for _, _, msg in reader.messages({ros.files_topic}):
                rel, _, text = str(msg.data).partition("\n")
                files[rel] = text
        if name is None:
            meta = _carried_metadata(path, files)
            name = str(meta.get("name") or Path(path).stem)
        name = safe_name(name, Path(path).stem, f"{path} ({METADATA_FILE})")
        final = path_below(out_root, name, f"{path}: sequence folder")
        if final.exists():
            if not overwrite:
                raise DataError(f"{final}: already exists")
            shutil.rmtree(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=final.parent))
        try:
            _write_folder(reader, tmp, ros, files, types, calib_dir)
            tmp.rename(final)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return final
    finally:
        reader.close()


def _write_folder(reader: _BagReader, root: Path, ros: RosConfig, files: dict[str, str],
                  types: dict[str, str], calib_dir: str | Path | None) -> None:
    for sub in ("applanix", "calib", "radar", "camera"):
        (root / sub).mkdir()
    for rel, text in files.items():
        target = (root / rel).resolve()
        if root.resolve() not in target.parents:
            raise DataError(f"{reader.path}: file message {rel!r} points outside the sequence")
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(target, text)
    if calib_dir is not None:
        read_calibration(calib_dir)  # a bad folder is reported here, by its own name
        for f in sorted(Path(calib_dir).iterdir()):
            if f.is_file():
                shutil.copyfile(f, root / "calib" / f.name)
    elif not any(rel.startswith("calib/") for rel in files):
        raise DataError(f"{reader.path}: the bag carries no calibration ({ros.files_topic}); "
                        f"pass --calib DIR (a Boreas calib/ folder)")
    imu: dict[str, list] = {}
    gnss: list[tuple[int, np.ndarray, np.ndarray]] = []
    n_radar = 0
    topics = {ros.radar_topic, ros.camera_topic, ros.imu_topic, ros.gnss_topic}
    for topic, msgtype, msg in reader.messages(topics):
        if topic == ros.radar_topic:
            scan = _radar_or_skip(reader.path, msg, 1.0)
            if scan is None:
                continue
            encode_radar_png(root / "radar" / f"{scan.t_us}.png", scan)
            n_radar += 1
        elif topic == ros.camera_topic:
            write_camera_png(root / "camera" / f"{m.stamp_us(msg)}.png", m.rgb_from_message(msg, msgtype))
        elif topic == ros.imu_topic:
            frame = str(msg.header.frame_id)
            if frame not in (ros.imu_frame_id, ros.body_frame_id):
                raise DataError(f"{reader.path}: IMU message at {m.stamp_us(msg)} µs in frame "
                                f"{frame!r}; expected ros.imu_frame_id {ros.imu_frame_id!r} (raw "
                                f"IMU frame) or ros.body_frame_id {ros.body_frame_id!r}")
            imu.setdefault(frame, []).append(m.imu_from_message(msg))
        else:
            fix = m.navsatfix_to_utm(msg, ros.utm_zone, ros.utm_north)
            if fix is not None:
                gnss.append(fix)
    if n_radar == 0:
        raise DataError(f"{reader.path}: no messages on the radar topic {ros.radar_topic}")
    for frame, rows in imu.items():
        rel = IMU_RAW_FILE if frame == ros.imu_frame_id else IMU_BODY_FILE
        rows.sort(key=lambda r: r[0])
        data = ImuData(np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
                       np.stack([r[2] for r in rows]),
                       ImuFrame.IMU if frame == ros.imu_frame_id else ImuFrame.APPLANIX, True)
        write_imu_csv(root / rel, data)
    if gnss:
        gnss.sort(key=lambda g: g[0])
        write_gnss_csv(root / GNSS_FILE, GnssFixes(np.array([g[0] for g in gnss], np.int64),
                                                   np.stack([g[1] for g in gnss]),
                                                   np.stack([g[2] for g in gnss])))


# --- streaming ---------------------------------------------------------------------------------

class BagSource:
    """A bag as the sensor messages (:mod:`hybrid.messages`) of the engine, in bag-time order.

    ``calibration``: the bag's own (``ros.files_topic``) or ``calib``; raw-frame IMU messages are
    rotated into the body frame with it. ``range_res_m``: the radar bin size (``data`` override,
    else the carried ``metadata.yaml``, else the Boreas date rule on the bag's name).

    Raises:
        DataError: as :func:`import_bag`; no calibration.
    """

    def __init__(self, bag: str | Path, ros: RosConfig | None = None,
                 data: DataConfig | None = None, calib: Calibration | None = None) -> None:
        self.ros = RosConfig() if ros is None else ros
        self.data = DataConfig() if data is None else data
        reader = _BagReader(bag)
        self.path = reader.path
        try:
            self.types = reader.topics()
            files = {}
            if self.ros.files_topic in self.types:
                for _, _, msg in reader.messages({self.ros.files_topic}):
                    rel, _, text = str(msg.data).partition("\n")
                    files[rel] = text
        finally:
            reader.close()
        meta = _carried_metadata(self.path, files)
        self.name = safe_name(str(meta.get("name") or self.path.stem), self.path.stem,
                              f"{self.path} ({METADATA_FILE})")
        self.range_res_m = radar_range_res_m(self.name, meta, self.data.radar_range_res_m)
        if calib is None:
            calib_files = {rel: text for rel, text in files.items() if rel.startswith("calib/")}
            if not calib_files:
                raise DataError(f"{self.path}: the bag carries no calibration; pass calib=")
            with tempfile.TemporaryDirectory() as tmp:
                for rel, text in calib_files.items():
                    target = path_below(tmp, rel, f"{self.path}: file message")
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_text(text)
                calib = read_calibration(Path(tmp) / "calib")
        self.calibration = calib

    def __iter__(self) -> Iterator[ImuMessage | RadarMessage | CameraMessage | GnssMessage]:
        ros = self.ros
        reader = _BagReader(self.path)
        try:
            topics = {ros.radar_topic, ros.camera_topic, ros.imu_topic, ros.gnss_topic}
            for topic, msgtype, msg in reader.messages(topics):
                if topic == ros.radar_topic:
                    scan = _radar_or_skip(self.path, msg, self.range_res_m)
                    if scan is not None:
                        yield RadarMessage(scan.t_us, scan)
                elif topic == ros.camera_topic:
                    yield CameraMessage(m.stamp_us(msg), m.rgb_from_message(msg, msgtype))
                elif topic == ros.imu_topic:
                    t, w, a = m.imu_from_message(msg)
                    if str(msg.header.frame_id) == ros.imu_frame_id:
                        body = to_body(ImuData(np.array([t]), w[None], a[None], ImuFrame.IMU, True),
                                       self.calibration)
                        w, a = body.omega[0], body.acc[0]
                    yield ImuMessage(t, w, a)
                else:
                    fix = m.navsatfix_to_utm(msg, ros.utm_zone, ros.utm_north)
                    if fix is not None:
                        yield GnssMessage(*fix)
        finally:
            reader.close()


class OdometryBagWriter:
    """Write estimates to a bag as ``nav_msgs/Odometry`` on ``ros.odometry_topic``.

    Each message: ``header.frame_id = ros.world_frame_id``, ``child_frame_id =
    ros.body_frame_id``, the body pose and its covariance in ROS order ``[x y z rx ry rz]`` in
    world axes (:func:`hybrid.ros.messages.ros_pose_covariance`); twist unknown (covariance -1).
    """

    def __init__(self, out: str | Path, ros: RosConfig | None = None, storage: str | None = None):
        self.ros = RosConfig() if ros is None else ros
        self._bag = _BagWriter(Path(out), storage).__enter__()

    def write(self, t_us: int, T_w_b: np.ndarray, cov_rot_trans_body: np.ndarray) -> None:
        self._bag.write(self.ros.odometry_topic, m.ODOMETRY_TYPE, t_us,
                        m.odometry_message(self._bag.store, t_us, T_w_b, cov_rot_trans_body,
                                           self.ros.world_frame_id, self.ros.body_frame_id))

    def close(self) -> None:
        self._bag.__exit__(None, None, None)

    def __enter__(self) -> "OdometryBagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_odometry_bag(bag: str | Path, ros: RosConfig | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``nav_msgs/Odometry`` of ``ros.odometry_topic`` -> (t_us (N,), T_w_b (N, 4, 4), ROS-order
    covariances (N, 6, 6))."""
    ros = RosConfig() if ros is None else ros
    reader = _BagReader(bag)
    try:
        rows = [m.odometry_from_message(msg) for _, _, msg in reader.messages({ros.odometry_topic})]
    finally:
        reader.close()
    if not rows:
        raise DataError(f"{reader.path}: no messages on {ros.odometry_topic}")
    return (np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
            np.stack([r[2] for r in rows]))


def write_run_odometry(run_dir: str | Path, calib: Calibration, out: str | Path,
                       ros: RosConfig | None = None, name: str = "smoothed",
                       storage: str | None = None) -> int:
    """The ``name`` trajectory of a ``run-sequence`` output folder as an Odometry bag.

    Reads ``trajectories/<name>_cov.csv`` (t_us + body-frame ``[rot, trans]`` covariance) and the
    radar-frame TUM file of the same run (``<name>_radar.tum`` or ``<name>.tum``); the body pose
    is ``T_w_radar @ inv(T_applanix_radar)``. Returns the number of messages written.

    Raises:
        DataError: missing files, stamps that do not match.
    """
    from hybrid.geometry import inverse
    from hybrid.trajectory import read_tum

    traj_dir = Path(run_dir) / "trajectories"
    cov_csv = traj_dir / f"{name}_cov.csv"
    tum = next((p for p in (traj_dir / f"{name}_radar.tum", traj_dir / f"{name}.tum") if p.is_file()),
               None)
    if tum is None or not cov_csv.is_file():
        raise DataError(f"{traj_dir}: no {name} trajectory with covariances ({cov_csv.name} and "
                        f"{name}_radar.tum / {name}.tum)")
    rows = np.loadtxt(cov_csv, delimiter=",", skiprows=1, ndmin=2)
    t_cov = rows[:, 0].astype(np.int64)
    traj = read_tum(tum)
    # TUM keeps seconds to the µs; match each covariance row to its pose within 1 µs.
    idx = np.clip(np.searchsorted(traj.t_us, t_cov), 0, len(traj.t_us) - 1)
    near = np.where(np.abs(traj.t_us[np.maximum(idx - 1, 0)] - t_cov) < np.abs(traj.t_us[idx] - t_cov),
                    np.maximum(idx - 1, 0), idx)
    if np.any(np.abs(traj.t_us[near] - t_cov) > 1):
        raise DataError(f"{cov_csv}: covariance stamps do not match the poses of {tum.name}")
    T_radar_applanix = inverse(calib.T_applanix_radar)
    with OdometryBagWriter(out, ros, storage) as bag:
        for t, k, c in zip(t_cov, near, rows[:, 1:].reshape(-1, 6, 6)):
            bag.write(int(t), traj.T_world_sensor[k] @ T_radar_applanix, c)
    return len(t_cov)
