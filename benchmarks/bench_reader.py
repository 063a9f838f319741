"""Benchmark of the Boreas reader (hybrid/data): prints per-operation times.

    OMP_NUM_THREADS=1 python benchmarks/bench_reader.py [--seconds 600]

Measures, on full Boreas sizes: radar PNG decode (400 x 3371), polar -> cartesian (640 px at
0.2384 m/px and the default 256 px at 0.5 m/px), camera PNG read + resize from 2448 x 2048,
IMU CSV write/read (200 Hz), ``build_frames`` over a sequence of ``--seconds`` (radar files are
listed, never opened, so they are empty placeholders here) and one ``FrameWindowDataset`` item.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from hybrid.constants import (CAMERA_NATIVE_WH, GRAVITY_MPS2, RADAR_AZIMUTHS, RADAR_CART_PX,
                              RADAR_CART_RES_M, RADAR_ENCODER_SIZE, RADAR_RANGE_BINS,
                              RADAR_RANGE_RES_M)
from hybrid.data.calib import Calibration, write_calibration
from hybrid.data.camera import read_camera_png, write_camera_png
from hybrid.data.config import DataConfig
from hybrid.data.dataset import FrameWindowDataset
from hybrid.data.frames import build_frames
from hybrid.data.imu import ImuData, read_imu_csv, write_imu_csv
from hybrid.data.poses import PoseTable, write_pose_csv
from hybrid.data.radar import RadarScan, decode_radar_png, encode_radar_png, polar_to_cartesian
from hybrid.data.sequence import BoreasSequence
from hybrid.geometry import make_pose, rot_z

T0_US = 1_630_000_000_000_000


def _time(fn, repeat: int) -> float:
    fn()  # warm-up (caches, lazy imports)
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def realistic_scan(rng: np.random.Generator, t_us: int) -> RadarScan:
    """Noise floor plus sparse strong returns (compresses like a real scan, unlike pure noise)."""
    power = np.clip(rng.normal(30, 8, (RADAR_AZIMUTHS, RADAR_RANGE_BINS)), 0, 255).astype(np.uint8)
    hits = rng.integers(0, RADAR_RANGE_BINS, (RADAR_AZIMUTHS, 20))
    power[np.arange(RADAR_AZIMUTHS)[:, None], hits] = rng.integers(120, 256, hits.shape)
    az_t = t_us + 625 * (np.arange(RADAR_AZIMUTHS) - (RADAR_AZIMUTHS // 2 - 1))
    encoder = (np.arange(RADAR_AZIMUTHS) * RADAR_ENCODER_SIZE // RADAR_AZIMUTHS).astype(np.uint16)
    return RadarScan.from_azimuths(az_t, encoder, power, RADAR_RANGE_RES_M)


def write_bench_sequence(root: Path, seconds: float, rng: np.random.Generator) -> Path:
    seq = root / "boreas-2021-08-05-13-34"
    for sub in ("applanix", "calib", "radar", "camera"):
        (seq / sub).mkdir(parents=True)
    write_calibration(seq / "calib", Calibration(T_applanix_lidar=np.eye(4)))
    r_us = T0_US + 250_000 * np.arange(int(seconds * 4))
    theta = 0.05 * (r_us - T0_US) / 1e6
    T = make_pose(np.stack([rot_z(a) for a in theta]),
                  np.stack([10 * np.cos(theta), 10 * np.sin(theta), 0 * theta], 1))
    write_pose_csv(seq / "applanix" / "radar_poses.csv",
                   PoseTable(r_us, T, np.zeros((len(r_us), 3)), np.zeros((len(r_us), 3))))
    imu_us = np.arange(T0_US - 10_000, int(r_us[-1]) + 10_000, 5_000)
    n = len(imu_us)
    write_imu_csv(seq / "applanix" / "imu_raw.csv",
                  ImuData(imu_us, rng.normal(0, 0.01, (n, 3)),
                          rng.normal(0, 0.1, (n, 3)) + [0, 0, -GRAVITY_MPS2]))
    for k, t in enumerate(r_us):
        path = seq / "radar" / f"{int(t)}.png"
        if k < 6:
            encode_radar_png(path, realistic_scan(rng, int(t)))
        else:
            path.touch()
    for t in np.arange(T0_US, T0_US + 2_000_000, 100_000):
        write_camera_png(seq / "camera" / f"{int(t)}.png",
                         rng.integers(0, 256, (96, 128, 3), dtype=np.uint8))
    return seq


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="sequence length [s]")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scan_path = tmp / "scan.png"
        encode_radar_png(scan_path, realistic_scan(rng, T0_US))
        t_dec = _time(lambda: decode_radar_png(scan_path, RADAR_RANGE_RES_M, RADAR_RANGE_BINS), 20)
        scan = decode_radar_png(scan_path, RADAR_RANGE_RES_M)
        t_p2c = _time(lambda: polar_to_cartesian(scan, RADAR_CART_PX, RADAR_CART_RES_M), 20)
        t_p2c_small = _time(lambda: polar_to_cartesian(scan, 256, 0.5), 20)
        print(f"radar decode 400x{RADAR_RANGE_BINS + 11} PNG ({scan_path.stat().st_size / 1e6:.2f} MB): "
              f"{t_dec * 1e3:.2f} ms")
        print(f"polar->cartesian 640 px @ 0.2384 m/px: {t_p2c * 1e3:.2f} ms; "
              f"256 px @ 0.5 m/px: {t_p2c_small * 1e3:.2f} ms")
        jittered = [RadarScan.from_azimuths(scan.azimuth_t_us,
                                            (scan.encoder + rng.integers(0, 3, RADAR_AZIMUTHS))
                                            .astype(np.uint16), scan.power, scan.range_res_m)
                    for _ in range(21)]
        it = iter(jittered)
        t_p2c_new = _time(lambda: polar_to_cartesian(next(it), RADAR_CART_PX, RADAR_CART_RES_M), 20)
        print(f"polar->cartesian 640 px, new encoder list every scan (map cache miss): "
              f"{t_p2c_new * 1e3:.2f} ms")
        print(f"radar decode + cartesian (640 px): {(t_dec + t_p2c) * 1e3:.2f} ms cached map, "
              f"{(t_dec + t_p2c_new) * 1e3:.2f} ms new map")

        w, h = CAMERA_NATIVE_WH
        cam_path = tmp / "cam.png"
        smooth = cv2.resize(rng.integers(0, 256, (h // 16, w // 16, 3), dtype=np.uint8), (w, h))
        write_camera_png(cam_path, smooth)
        t_cam = _time(lambda: read_camera_png(cam_path, 256, 320), 3)
        print(f"camera read {w}x{h} PNG + INTER_AREA to 320x256: {t_cam * 1e3:.1f} ms")

        t0 = time.perf_counter()
        seq_dir = write_bench_sequence(tmp, args.seconds, rng)
        t_write = time.perf_counter() - t0
        imu_csv = seq_dir / "applanix" / "imu_raw.csv"
        t0 = time.perf_counter()
        imu = read_imu_csv(imu_csv)
        t_imu = time.perf_counter() - t0
        print(f"IMU CSV read, {len(imu)} rows ({args.seconds:.0f} s at 200 Hz): {t_imu:.2f} s "
              f"(bench sequence written in {t_write:.1f} s)")
        cfg = DataConfig()
        seq = BoreasSequence(seq_dir, cfg)
        t0 = time.perf_counter()
        frames = build_frames(seq, cfg)
        t_frames = time.perf_counter() - t0
        print(f"build_frames: {len(frames)} frames in {t_frames:.2f} s "
              f"({t_frames / max(len(frames), 1) * 1e3:.3f} ms/frame, incl. CSV reads)")
        ds = FrameWindowDataset([seq], DataConfig(radar_cart_px=256, radar_cart_res_m=0.5), window=4)
        t_item = _time(lambda: ds[0], 5)
        print(f"FrameWindowDataset item (W=4: 5 radar scans at 256 px, 5 camera images): "
              f"{t_item * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
