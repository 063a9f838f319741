"""One Boreas sequence folder, read lazily.

Layout (DESIGN §4)::

    boreas-YYYY-MM-DD-HH-MM/
        applanix/  radar_poses.csv camera_poses.csv lidar_poses.csv gps_post_process.csv
                   imu.csv imu_raw.csv [gnss.csv]
        calib/     T_applanix_lidar.txt T_radar_lidar.txt T_camera_lidar.txt P_camera.txt ...
        radar/     <t_us>.png      (required)
        camera/    <t_us>.png      (optional)
        metadata.yaml              (optional; written by the simulator, absent in real Boreas)

Required: ``applanix/``, ``calib/``, ``radar/`` with at least one scan, and the IMU file chosen by
``DataConfig.imu_file``. Construction only lists file names (stamps come from the 16-digit µs
names); calibration, poses, IMU and GNSS are read on first use and cached; images are read one at
a time on request and never cached.

``metadata.yaml`` keys read here: ``weather``, ``radar.range_res_m``, ``radar.range_bins`` (or
``radar.bins``). Anything else is kept in :attr:`BoreasSequence.metadata` untouched.
"""
from __future__ import annotations

import functools
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.constants import (
    KNOWN_WEATHER,
    RADAR_RANGE_RES_M,
    RADAR_RANGE_RES_NEW_M,
    RADAR_RES_CHANGE_DATE,
    US_PER_S,
)
from hybrid.configio import load_yaml_text
from hybrid.data.calib import Calibration, read_calibration
from hybrid.data.camera import read_camera_png
from hybrid.data.config import DataConfig, ImuFile, ImuGravity
from hybrid.data.fileio import check_stamp_range, stamp_from_filename
from hybrid.data.gnss import GnssFixes, read_gnss_csv
from hybrid.data.imu import ImuData, ImuFrame, from_body, read_imu_csv, to_body
from hybrid.data.plausibility import check_imu_plausible, check_radar_intervals, check_scan_not_blank
from hybrid.data.poses import PoseTable, read_pose_csv
from hybrid.data.radar import RadarScan, decode_radar_png
from hybrid.errors import ConfigError, DataError, SyncError

REQUIRED_DIRS = ("applanix", "calib", "radar")
POSE_FILES = {
    "radar": "radar_poses.csv",
    "camera": "camera_poses.csv",
    "lidar": "lidar_poses.csv",
    "applanix": "gps_post_process.csv",
}
METADATA_FILE = "metadata.yaml"
UNKNOWN_WEATHER = "unknown"
_DATE_RE = re.compile(r"(\d{4}-\d{2}-\d{2})")


def _list_stamped_files(folder: Path, suffix: str) -> tuple[np.ndarray, list[Path]]:
    """Files ``<stamp><suffix>`` of ``folder``, sorted by stamp -> (stamps (N,) int64, paths)."""
    entries = sorted(e.name for e in os.scandir(folder) if e.is_file() and e.name.endswith(suffix)
                     and not e.name.startswith("."))
    paths = [folder / name for name in entries]
    stamps = np.array([stamp_from_filename(p) for p in paths], dtype=np.int64)
    order = np.argsort(stamps, kind="stable")
    stamps, paths = stamps[order], [paths[i] for i in order]
    dup = np.diff(stamps) <= 0
    if np.any(dup):
        i = int(np.argmax(dup))
        raise SyncError(f"{paths[i + 1]}: duplicate stamp {int(stamps[i + 1])} µs (also "
                        f"{paths[i].name})")
    return stamps, paths


def sequence_weather(name: str, metadata: dict[str, Any]) -> str:
    """Weather from ``metadata.yaml``, else the known-sequence table, else ``"unknown"``."""
    value = metadata.get("weather")
    return str(value) if value is not None else KNOWN_WEATHER.get(name, UNKNOWN_WEATHER)


def radar_range_res_m(name: str, metadata: dict[str, Any], override: float | None = None) -> float:
    """Range bin size [m] of a sequence: ``override``, else ``metadata.yaml``'s
    ``radar.range_res_m``, else Boreas's date rule (0.0596 m before 2021-09-21, 0.04381 m from).

    Raises:
        DataError: none of the three applies (no metadata and no date in the folder name).
    """
    if override is not None:
        return float(override)
    radar_meta = metadata.get("radar") if isinstance(metadata.get("radar"), dict) else {}
    if radar_meta.get("range_res_m") is not None:
        value = radar_meta["range_res_m"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise DataError(f"{name}/{METADATA_FILE}: radar.range_res_m must be a number > 0 m, "
                            f"got {value!r}")
        return float(value)
    match = _DATE_RE.search(name)
    if match is None:
        raise DataError(f"{name}: cannot tell the radar range resolution: no {METADATA_FILE} "
                        f"radar.range_res_m and no YYYY-MM-DD date in the folder name")
    return RADAR_RANGE_RES_NEW_M if match.group(1) >= RADAR_RES_CHANGE_DATE else RADAR_RANGE_RES_M


class BoreasFiles:
    """What a Boreas-layout recording reads from its text files under ``root``: a sequence folder,
    or the files a ROS bag carries (:class:`hybrid.data.fileio.CarriedPath`, read by
    :class:`hybrid.ros.bag.BagRecording`): ``metadata.yaml``, the weather and the radar bin size
    it gives, the ground-truth pose tables (read once, cached) and the check that the IMU covers
    the radar scans. A subclass sets ``root``, ``cfg``, ``name``, ``_poses = {}``,
    ``radar_stamps_us``, ``imu_path`` and ``imu_body()``.
    """

    root: Any
    cfg: DataConfig
    _poses: dict[str, PoseTable]

    @functools.cached_property
    def metadata(self) -> dict[str, Any]:
        """Contents of ``metadata.yaml`` (``{}`` when absent, as in real Boreas)."""
        path = self.root / METADATA_FILE
        if not path.is_file():
            return {}
        try:
            data = load_yaml_text(path.read_text(), str(path))
        except ConfigError as err:
            raise DataError(str(err)) from err
        except (OSError, UnicodeDecodeError) as err:
            raise DataError(f"{path}: not readable: {err}") from err
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise DataError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
        return data

    @property
    def weather(self) -> str:
        """Weather from ``metadata.yaml``, else the known-sequence table, else ``"unknown"``."""
        return sequence_weather(self.name, self.metadata)

    @functools.cached_property
    def range_res_m(self) -> float:
        """Radar range bin size [m] (see :func:`radar_range_res_m`)."""
        return radar_range_res_m(self.name, self.metadata, self.cfg.radar_range_res_m)

    def pose_path(self, sensor: str):
        if sensor not in POSE_FILES:
            raise DataError(f"{self.name}: unknown pose sensor {sensor!r}, expected one of "
                            f"{sorted(POSE_FILES)}")
        return self.root / "applanix" / POSE_FILES[sensor]

    def has_poses(self, sensor: str) -> bool:
        return self.pose_path(sensor).is_file()

    def poses(self, sensor: str = "radar") -> PoseTable:
        """Ground-truth poses ``T_enu_<sensor>``; sensor in radar/camera/lidar/applanix.

        Raises:
            DataError: the pose file is missing or malformed (names it).
        """
        if sensor not in self._poses:
            path = self.pose_path(sensor)
            if not path.is_file():
                raise DataError(f"{path}: ground-truth pose file not found")
            self._poses[sensor] = read_pose_csv(path)
        return self._poses[sensor]

    def check_tables(self, last_scan: str) -> None:
        """The IMU reaches the last radar scan (named ``last_scan`` in the message) and every
        ground-truth pose table reads.

        Raises:
            SyncError: the IMU ends more than ``data.max_gap_radar_s`` before the last scan (a frame
                needs IMU up to its end); DataError / SyncError of the pose tables.
        """
        imu = self.imu_body()
        late_us = int(self.radar_stamps_us[-1]) - int(imu.t_us[-1])
        if late_us > self.cfg.max_gap_radar_s * US_PER_S:
            raise SyncError(f"{self.imu_path}: IMU ends at {int(imu.t_us[-1])} µs, {late_us / US_PER_S:.3g} s "
                            f"before the last radar scan{last_scan}; the file is cut short")
        for sensor in POSE_FILES:
            if self.has_poses(sensor):
                self.poses(sensor)


class BoreasSequence(BoreasFiles):
    """Lazy reader of one Boreas sequence folder (see the module docstring for the layout).

    Attributes:
        root: the sequence folder.
        cfg: reader settings.
        radar_stamps_us: (N_radar,) int64 scan stamps from the file names, increasing.
        camera_stamps_us: (N_camera,) int64 image stamps (empty without ``camera/``).
    """

    def __init__(self, root: str | Path, cfg: DataConfig | None = None) -> None:
        self.root = Path(root)
        self.cfg = cfg if cfg is not None else DataConfig()
        if not self.root.is_dir():
            raise DataError(f"{self.root}: sequence folder not found")
        for sub in REQUIRED_DIRS:
            if not (self.root / sub).is_dir():
                raise DataError(f"{self.root / sub}: required folder not found (a Boreas "
                                f"sequence has {', '.join(d + '/' for d in REQUIRED_DIRS)})")
        if not self.imu_path.is_file():
            raise DataError(f"{self.imu_path}: IMU file not found (data.imu_file = "
                            f"{self.cfg.imu_file.value})")
        self.radar_stamps_us, self._radar_paths = _list_stamped_files(self.root / "radar", ".png")
        if len(self.radar_stamps_us) == 0:
            raise DataError(f"{self.root / 'radar'}: no radar scans (<t_us>.png)")
        check_radar_intervals(self.radar_stamps_us, self._radar_paths)
        camera_dir = self.root / "camera"
        if camera_dir.is_dir():
            self.camera_stamps_us, self._camera_paths = _list_stamped_files(camera_dir, ".png")
        else:
            self.camera_stamps_us, self._camera_paths = np.zeros(0, np.int64), []
        self._poses: dict[str, PoseTable] = {}

    def __repr__(self) -> str:
        return (f"BoreasSequence({str(self.root)!r}, radar={len(self.radar_stamps_us)}, "
                f"camera={len(self.camera_stamps_us)})")

    def __len__(self) -> int:
        return int(len(self.radar_stamps_us))

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def radar_bins(self) -> int | None:
        """Number of range bins declared by ``metadata.yaml`` (None when unknown)."""
        radar_meta = self.metadata.get("radar")
        if not isinstance(radar_meta, dict):
            return None
        value = radar_meta.get("range_bins", radar_meta.get("bins"))
        return int(value) if isinstance(value, int) and not isinstance(value, bool) else None

    # --- calibration, poses, IMU, GNSS (read once, cached) ------------------------------------

    @functools.cached_property
    def calib(self) -> Calibration:
        return read_calibration(self.root / "calib")


    @property
    def imu_path(self) -> Path:
        return self.root / "applanix" / f"{self.cfg.imu_file.value}.csv"

    @functools.cached_property
    def _imu_file(self) -> ImuData:
        if self.cfg.imu_file is ImuFile.IMU_RAW:
            return read_imu_csv(self.imu_path, frame=ImuFrame.IMU, gravity_included=True)
        return read_imu_csv(self.imu_path, frame=ImuFrame.APPLANIX,
                            gravity_included=self.cfg.imu_gravity is ImuGravity.INCLUDED)

    @functools.cached_property
    def _imu_body(self) -> ImuData:
        imu = to_body(self._imu_file, self.calib)
        check_imu_plausible(imu, self.imu_path)  # units, frame, gravity: refused here, in one line
        return imu

    def imu(self, frame: ImuFrame | str = ImuFrame.APPLANIX) -> ImuData:
        """IMU samples of the configured file (read once).

        Args:
            frame: ``applanix`` (default: the body frame the network and the graph use; raw
                samples are rotated with ``calib.T_applanix_imu``) or ``imu`` (raw IMU frame).
                ``ImuData.frame`` and ``ImuData.gravity_included`` say what was returned.
        """
        frame = ImuFrame(frame)
        if self._imu_file.frame is frame:
            return self._imu_file  # as stored: no calibration needed
        if frame is ImuFrame.APPLANIX:
            return self._imu_body
        return from_body(self._imu_file, self.calib)

    @property
    def imu_stamps_us(self) -> np.ndarray:
        """(N,) int64 stamps of the configured IMU file [µs]."""
        return self._imu_file.t_us

    def imu_body(self) -> ImuData:
        """Same as ``imu("applanix")``."""
        return self._imu_body

    @property
    def gnss_path(self) -> Path:
        return self.root / "applanix" / "gnss.csv"

    def gnss(self) -> GnssFixes | None:
        """GNSS fixes from ``applanix/gnss.csv``, or None when the sequence has none."""
        if not self.gnss_path.is_file():
            return None
        if not hasattr(self, "_gnss"):
            self._gnss = read_gnss_csv(self.gnss_path)
        return self._gnss

    def close(self) -> None:
        """Nothing to release: every file is opened for one read (the bag recording has readers
        to close; the commands close either kind)."""

    def validate(self) -> None:
        """Read and check everything but the images now, and decode the first radar scan and
        camera image: a bad table, calibration or ``metadata.yaml`` fails here, before any
        network runs (the tables are cached, so this costs one read).

        Raises:
            DataError, SyncError, CalibrationError: the first problem found (names the file).
        """
        _ = self.metadata, self.range_res_m, self.calib
        self.check_tables(f" ({self._radar_paths[-1].name})")
        check_stamp_range(self.root / "radar", self.radar_stamps_us, "radar file-name")
        check_stamp_range(self.root / "camera", self.camera_stamps_us, "camera file-name")
        self.gnss()
        decode_radar_png(self._radar_paths[0], self.range_res_m, self.radar_bins)  # blank is fine
        if self._camera_paths:
            self.load_camera(0)

    # --- images (never cached) ----------------------------------------------------------------

    def radar_path(self, i: int) -> Path:
        return self._radar_paths[i]

    def camera_path(self, i: int) -> Path:
        return self._camera_paths[i]

    def load_radar(self, i: int) -> RadarScan:
        """Decode radar scan ``i`` (file order).

        Raises:
            DataError: unreadable, or blank (no returns): the engine skips it as a lost scan.
        """
        scan = decode_radar_png(self._radar_paths[i], self.range_res_m, self.radar_bins)
        check_scan_not_blank(scan, self._radar_paths[i])
        return scan

    def load_camera(self, i: int, height: int | None = None, width: int | None = None) -> np.ndarray:
        """Camera image ``i`` as (H, W, 3) uint8 RGB at the configured (or given) size."""
        return read_camera_png(self._camera_paths[i], height or self.cfg.camera_height,
                               width or self.cfg.camera_width)


def is_sequence_dir(path: Path) -> bool:
    """Whether ``path`` looks like a Boreas sequence (has ``applanix/`` and ``radar/``)."""
    return (path / "applanix").is_dir() and (path / "radar").is_dir()


def find_sequences(root: str | Path) -> list[Path]:
    """Sequence folders in ``root`` (sorted by name); ``root`` itself if it is one.

    Raises:
        DataError: ``root`` is missing or holds no sequence.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: folder not found")
    if is_sequence_dir(root):
        return [root]
    found = sorted(p for p in root.iterdir() if p.is_dir() and is_sequence_dir(p))
    if not found:
        raise DataError(f"{root}: no Boreas sequence found (folders with applanix/ and radar/)")
    return found
