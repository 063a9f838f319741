"""A Boreas-layout sequence as a ROS bag (``hybrid export-bag SEQ OUT``).

Radar, camera, IMU and GNSS become sensor messages (:mod:`hybrid.ros.messages`); the files
without a message type (ground-truth pose CSVs, calibration, ``metadata.yaml``) travel as
``std_msgs/String`` on ``ros.files_topic``, ``"<relative path>\n<text>"`` each, so a run on
the bag is scored against the same ground truth as a run on the folder.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from hybrid.data.config import DataConfig
from hybrid.data.fileio import decode_image_source
from hybrid.data.imu import read_imu_csv
from hybrid.data.radar import RadarScan
from hybrid.data.sequence import METADATA_FILE, BoreasSequence
from hybrid.errors import DataError
from hybrid.ros import messages as m
from hybrid.ros.bag_files import GNSS_FILE, IMU_BODY_FILE, IMU_RAW_FILE, BagWriter
from hybrid.ros.config import RosConfig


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
    with BagWriter(out, storage) as bag:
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
