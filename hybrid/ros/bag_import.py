"""A ROS bag written as a Boreas-layout sequence folder (:func:`import_bag`): byte-for-byte the
same data (radar rows, camera pixels, IMU and file text exact; GNSS through latitude/longitude to
< 1e-6 m), for the tools that read folders (training, ``hybrid inspect``). ``run-sequence`` reads
a bag directly (:class:`hybrid.ros.bag_recording.BagRecording`).
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from hybrid.data.calib import read_calibration
from hybrid.data.camera import write_camera_png
from hybrid.data.fileio import write_text_atomic
from hybrid.data.gnss import write_gnss_csv
from hybrid.data.imu import write_imu_csv
from hybrid.data.radar import encode_radar_png
from hybrid.data.sequence import METADATA_FILE
from hybrid.errors import DataError
from hybrid.outdir import path_below, safe_name
from hybrid.ros import messages as m
from hybrid.ros.bag_files import (GNSS_FILE, IMU_BODY_FILE, IMU_RAW_FILE, BagReader, BagTables,
                                  carried_files, carried_metadata, check_topics, radar_or_skip)
from hybrid.ros.config import RosConfig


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
    reader = BagReader(bag)
    path = reader.path
    try:
        types = check_topics(reader, ros)
        files = carried_files(reader, ros)
        if name is None:
            meta = carried_metadata(path, files)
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


def _write_folder(reader: BagReader, root: Path, ros: RosConfig, files: dict[str, str],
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
    tables = BagTables(reader.path, ros)
    n_radar = 0
    topics = {ros.radar_topic, ros.camera_topic, ros.imu_topic, ros.gnss_topic}
    for topic, msgtype, msg in reader.messages(topics):
        if topic == ros.radar_topic:
            scan = radar_or_skip(reader.path, msg, 1.0)
            if scan is None:
                continue
            encode_radar_png(root / "radar" / f"{scan.t_us}.png", scan)
            n_radar += 1
        elif topic == ros.camera_topic:
            write_camera_png(root / "camera" / f"{m.stamp_us(msg)}.png", m.rgb_from_message(msg, msgtype))
        else:
            tables.add(topic, msg)
    if n_radar == 0:
        raise DataError(f"{reader.path}: no messages on the radar topic {ros.radar_topic}")
    for frame in tables.imu:
        write_imu_csv(root / (IMU_RAW_FILE if frame == ros.imu_frame_id else IMU_BODY_FILE),
                      tables.imu_data(frame))
    fixes = tables.gnss()
    if fixes is not None:
        write_gnss_csv(root / GNSS_FILE, fixes)
