"""A ROS bag read in place: as a recording (:class:`BagRecording`, what ``hybrid run-sequence BAG``
runs) and as a stream of sensor messages (:class:`BagSource`, for :class:`hybrid.Estimator`).

:class:`BagRecording` offers the reading interface of :class:`hybrid.data.sequence.BoreasSequence`
that the engine, the frame rules and the scoring use, without writing anything: the small tables
(IMU, GNSS, stamps) and the text files the bag carries on ``ros.files_topic`` (calibration,
``metadata.yaml``, ground-truth pose CSVs) are held in memory, and the scans and images are read
from the bag in order as the replay reaches them. The same drive as a folder and as its exported
bag gives the same estimate and the same metrics (``tests/ros/test_run_from_bag.py``).

:class:`BagSource` streams the bag as it lies (bag-time order, IMU rotated into the body frame
per message), as a live system would receive it.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from hybrid.data.calib import Calibration, read_calibration
from hybrid.data.config import DataConfig
from hybrid.data.fileio import CarriedPath
from hybrid.data.gnss import GnssFixes
from hybrid.data.imu import ImuData, ImuFrame, to_body
from hybrid.data.plausibility import check_scan_not_blank
from hybrid.data.poses import PoseTable
from hybrid.data.radar import RadarScan
from hybrid.data.sequence import METADATA_FILE, BoreasFiles, radar_range_res_m
from hybrid.errors import DataError, SyncError
from hybrid.messages import CameraMessage, GnssMessage, ImuMessage, RadarMessage
from hybrid.outdir import safe_name
from hybrid.ros import messages as m
from hybrid.ros.bag_files import (BagReader, BagTables, carried_files, carried_metadata, check_topics,
                                  radar_or_skip)
from hybrid.ros.config import RosConfig

log = logging.getLogger(__name__)


def _bag_calibration(bag: Path, carried: CarriedPath, calib_dir: str | Path | None) -> Calibration:
    """``calib_dir`` where given, else the calibration the bag carries."""
    if calib_dir is not None:
        return read_calibration(calib_dir)
    if not (carried / "calib").is_dir():
        raise DataError(f"{bag}: the bag carries no calibration ({METADATA_FILE} and calib/ on the "
                        "files topic); pass --calib DIR (a Boreas calib/ folder)")
    return read_calibration(carried / "calib")


class _Cursor:
    """The messages of one topic read forward from the bag; ``get(k)`` decodes the ``k``-th
    (restarted from the beginning when an earlier one is asked for). A message that does not
    decode raises from ``get`` and leaves the cursor where it is."""

    def __init__(self, bag: Path, topic: str, decode: Callable[[str, Any], Any]) -> None:
        self.bag, self.topic, self.decode = bag, topic, decode
        self.reader: BagReader | None = None
        self.it: Iterator | None = None
        self.next = 0

    def get(self, k: int) -> Any:
        if self.it is None or k < self.next:
            self.close()
            self.reader = BagReader(self.bag)
            self.it = self.reader.messages({self.topic})
            self.next = 0
        for _, msgtype, msg in self.it:
            self.next += 1
            if self.next - 1 == k:
                return self.decode(msgtype, msg)
        self.close()
        raise DataError(f"{self.bag}: message {k} of {self.topic} is gone (the bag changed while read)")

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
        self.reader, self.it = None, None


class BagRecording(BoreasFiles):
    """A bag as a recording (see the module docstring): the reader interface of
    :class:`hybrid.data.sequence.BoreasSequence`, its metadata, weather, bin size and ground truth
    read from the carried files (:class:`hybrid.data.sequence.BoreasFiles`).

    Args:
        bag: ROS 1 ``.bag`` or ROS 2 bag (folder or its ``.db3`` / ``.mcap``).
        ros: topics and frame ids (``ros:`` settings).
        data: reader settings (radar bin size override, IMU file choice, camera size).
        calib_dir: a Boreas ``calib/`` folder for a bag that carries no calibration.

    Attributes:
        path: the bag; root: its carried files (:class:`hybrid.data.fileio.CarriedPath`), read by
            the pose, calibration and ground-truth readers as a folder would be;
        radar_stamps_us, camera_stamps_us: the messages' header stamps. A scan that does not
            decode, or is blank, is refused when loaded (``load_radar``), and the replay drops it
            as it drops an unreadable scan file.

    Raises:
        DataError: unreadable bag, a topic of the wrong type, no radar or IMU messages, IMU in an
            unknown frame, no calibration; SyncError: stamps out of order on a topic.
    """

    radar_bins = None  # a message's rows say how many bins it has

    def __init__(self, bag: str | Path, ros: RosConfig | None = None, data: DataConfig | None = None,
                 calib_dir: str | Path | None = None) -> None:
        self.ros = RosConfig() if ros is None else ros
        self.cfg = DataConfig() if data is None else data
        self._poses: dict[str, PoseTable] = {}
        reader = BagReader(bag)
        self.path = reader.path
        try:
            self.types = check_topics(reader, self.ros)
            self.root = CarriedPath(self.path, carried_files(reader, self.ros))
            self.name = safe_name(str(self.metadata.get("name") or self.path.stem), self.path.stem,
                                  f"{self.path} ({METADATA_FILE})")
            self.calib = _bag_calibration(self.path, self.root, calib_dir)
            self._read_tables(reader)
        finally:
            reader.close()
        self._radar = _Cursor(self.path, self.ros.radar_topic, self._decode_radar)
        self._camera = _Cursor(self.path, self.ros.camera_topic, self._decode_camera)

    def __repr__(self) -> str:
        return (f"BagRecording({str(self.path)!r}, radar={len(self.radar_stamps_us)}, "
                f"camera={len(self.camera_stamps_us)})")

    def __len__(self) -> int:
        return int(len(self.radar_stamps_us))

    def _read_tables(self, reader: BagReader) -> None:
        """One pass over the bag: the IMU and GNSS tables, the scans' and images' stamps."""
        ros = self.ros
        tables = BagTables(self.path, ros)
        radar, camera = [], []
        for topic, _, msg in reader.messages({ros.radar_topic, ros.camera_topic, ros.imu_topic,
                                              ros.gnss_topic}):
            if topic == ros.radar_topic:
                radar.append(m.stamp_us(msg))
            elif topic == ros.camera_topic:
                camera.append(m.stamp_us(msg))
            else:
                tables.add(topic, msg)
        if not radar:
            raise DataError(f"{self.path}: no messages on the radar topic {ros.radar_topic}")
        if not tables.imu:
            raise DataError(f"{self.path}: no messages on the IMU topic {ros.imu_topic}")
        self.radar_stamps_us = self._increasing(radar, ros.radar_topic)
        self.camera_stamps_us = self._increasing(camera, ros.camera_topic)
        self.imu_path = f"{self.path} ({ros.imu_topic})"
        self._imu_body = tables.imu_body(self.cfg, self.calib, self.imu_path)
        self._gnss = tables.gnss()

    def _increasing(self, stamps: list[int], topic: str) -> np.ndarray:
        t = np.asarray(stamps, np.int64)
        bad = np.nonzero(np.diff(t) <= 0)[0]
        if len(bad):
            i = int(bad[0])
            raise SyncError(f"{self.path}: {topic} message {i + 1} stamped {int(t[i + 1])} µs, not after "
                            f"the one before ({int(t[i])} µs)")
        return t

    def _decode_radar(self, msgtype: str, msg: Any) -> RadarScan:
        where = f"{self.path}: radar message at {m.stamp_us(msg)} µs"
        try:
            scan = m.radar_from_message(msg, self.range_res_m)
        except DataError as err:
            raise DataError(f"{where}: {err}") from err
        check_scan_not_blank(scan, where)
        return scan

    def _decode_camera(self, msgtype: str, msg: Any) -> np.ndarray:
        return m.rgb_from_message(msg, msgtype, self.cfg.camera_height, self.cfg.camera_width)

    # --- the reader interface ---------------------------------------------------------------------

    @property
    def gnss_path(self) -> str:
        return f"{self.path} ({self.ros.gnss_topic})"

    def imu_body(self) -> ImuData:
        return self._imu_body

    def gnss(self) -> GnssFixes | None:
        return self._gnss

    def validate(self) -> None:
        """The checks of ``BoreasSequence.validate`` on what the bag holds (the IMU, the stamps,
        the calibration and ``metadata.yaml`` were read by the constructor)."""
        _ = self.range_res_m
        self.check_tables("")

    def radar_path(self, i: int) -> Path:
        return self.path

    def camera_path(self, i: int) -> Path:
        return self.path

    def load_radar(self, i: int) -> RadarScan:
        """Scan ``i`` (in stamp order), read from the bag.

        Raises:
            DataError: it does not decode, or is blank (the engine skips it as a lost scan).
        """
        return self._radar.get(i)

    def load_camera(self, i: int) -> np.ndarray:
        """Image ``i`` as (H, W, 3) uint8 RGB at the configured size, read from the bag."""
        return self._camera.get(i)

    def close(self) -> None:
        self._radar.close()
        self._camera.close()


class BagSource:
    """A bag as the sensor messages (:mod:`hybrid.messages`) of the engine, in bag-time order.

    ``calibration``: the bag's own (``ros.files_topic``) or ``calib``; raw-frame IMU messages are
    rotated into the body frame with it. ``range_res_m``: the radar bin size (``data`` override,
    else the carried ``metadata.yaml``, else the Boreas date rule on the bag's name).

    Raises:
        DataError: as :class:`BagRecording`; no calibration; implausible IMU samples (checked on
            the whole IMU topic first, as a folder's IMU file is).
    """

    def __init__(self, bag: str | Path, ros: RosConfig | None = None,
                 data: DataConfig | None = None, calib: Calibration | None = None) -> None:
        self.ros = RosConfig() if ros is None else ros
        self.data = DataConfig() if data is None else data
        reader = BagReader(bag)
        self.path = reader.path
        try:
            self.types = reader.topics()
            files = carried_files(reader, self.ros)
        finally:
            reader.close()
        meta = carried_metadata(self.path, files)
        self.name = safe_name(str(meta.get("name") or self.path.stem), self.path.stem,
                              f"{self.path} ({METADATA_FILE})")
        self.range_res_m = radar_range_res_m(self.name, meta, self.data.radar_range_res_m)
        if calib is None:
            carried = CarriedPath(self.path, files)
            if not (carried / "calib").is_dir():
                raise DataError(f"{self.path}: the bag carries no calibration; pass calib=")
            calib = read_calibration(carried / "calib")
        self.calibration = calib
        self._check_imu()

    def _check_imu(self) -> None:
        """One pass over the IMU topic: samples no road vehicle produces (deg/s, g, gravity
        flipped, a saturated gyro) are refused before anything streams, as for a folder."""
        reader = BagReader(self.path)
        try:
            tables = BagTables(self.path, self.ros)
            for topic, _, msg in reader.messages({self.ros.imu_topic}):
                tables.add(topic, msg)
        finally:
            reader.close()
        if tables.imu:
            tables.imu_body(self.data, self.calibration, f"{self.path} ({self.ros.imu_topic})")

    def __iter__(self) -> Iterator[ImuMessage | RadarMessage | CameraMessage | GnssMessage]:
        ros = self.ros
        reader = BagReader(self.path)
        try:
            topics = {ros.radar_topic, ros.camera_topic, ros.imu_topic, ros.gnss_topic}
            for topic, msgtype, msg in reader.messages(topics):
                if topic == ros.radar_topic:
                    scan = radar_or_skip(self.path, msg, self.range_res_m)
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
