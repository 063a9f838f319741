"""Test helper: tiny Boreas-format sequences written with the project's own writers.

The vehicle drives a circle at constant speed ``v`` and yaw rate ``w`` in the ENU plane, so every
quantity has a closed form:

* heading angle ``theta(t) = theta0 + w t``; body (Applanix) x = (cos, sin, 0), y (forward) =
  (-sin, cos, 0), z up;
* position ``p(t) = (v / w) (cos theta - cos theta0, sin theta - sin theta0, 0)``;
* ``omega_b = (0, 0, w)``; specific force ``f_b = (-v w, 0, +g)`` (centripetal plus gravity).

Radar scans have few azimuths and bins (fast); camera images are tiny. This is not the
simulator: only a fixture with known answers for the reader's tests.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from hybrid.constants import GRAVITY_MPS2, RADAR_ENCODER_SIZE
from hybrid.data.calib import Calibration, write_calibration
from hybrid.data.camera import write_camera_png
from hybrid.data.gnss import GnssFixes, write_gnss_csv
from hybrid.data.imu import ImuData, ImuFrame, from_body, write_imu_csv
from hybrid.data.poses import PoseTable, write_pose_csv
from hybrid.data.radar import RadarScan, encode_radar_png
from hybrid.geometry import inverse, make_pose, rot_z

T0_US = 1_630_000_000_000_000  # 16-digit µs
RADAR_PERIOD_US = 250_000
CAMERA_PERIOD_US = 100_000
IMU_PERIOD_US = 5_000

# A lidar mount yawed by -45 deg, 0.45 m up and 0.1 m forward, so extrinsics are not trivial.
T_APPLANIX_LIDAR = make_pose(rot_z(-np.pi / 4), np.array([0.0, 0.1, 0.45]))


@dataclass(frozen=True)
class Synth:
    """Parameters of a synthetic sequence."""

    name: str = "boreas-sim-test"
    n_radar: int = 8
    azimuths: int = 32
    bins: int = 48
    range_res_m: float = 0.5
    camera_hw: tuple[int, int] = (24, 32)
    speed_mps: float = 6.0
    yaw_rate_rps: float = 0.3
    theta0_rad: float = 0.4
    with_camera: bool = True
    with_gnss: bool = True
    with_metadata: bool = True
    weather: str = "snow"
    drop_radar: tuple[int, ...] = ()  # radar scan indices not written (radar gaps)
    camera_blackout_us: tuple[int, int] | None = None  # camera images absent in [a, b)
    imu_blackout_us: tuple[int, int] | None = None  # IMU rows absent in [a, b)
    pose_stamp_offset_us: int = 0  # pose rows at scan stamps + offset (forces interpolation)
    seed: int = 0
    extra_metadata: dict = field(default_factory=dict)


def calibration() -> Calibration:
    """Non-trivial T_applanix_lidar plus the default (real Boreas) radar/camera/IMU extrinsics."""
    return Calibration(T_applanix_lidar=T_APPLANIX_LIDAR)


def body_pose(spec: Synth, t_us: np.ndarray) -> np.ndarray:
    """``T_enu_applanix`` (N, 4, 4) of the circular motion at stamps ``t_us``."""
    t_s = (np.asarray(t_us, np.int64) - T0_US) / 1e6
    theta = spec.theta0_rad + spec.yaw_rate_rps * t_s
    radius = spec.speed_mps / spec.yaw_rate_rps
    pos = np.stack([radius * (np.cos(theta) - np.cos(spec.theta0_rad)),
                    radius * (np.sin(theta) - np.sin(spec.theta0_rad)),
                    np.zeros_like(theta)], axis=1)
    R = np.stack([rot_z(th) for th in theta])
    return make_pose(R, pos)


def radar_stamps(spec: Synth) -> np.ndarray:
    return T0_US + RADAR_PERIOD_US * np.arange(spec.n_radar, dtype=np.int64)


def make_scan(spec: Synth, t_scan_us: int, rng: np.random.Generator) -> RadarScan:
    """A scan with evenly spaced azimuths and random power, stamped so that row A/2-1 is t_scan."""
    num_az = spec.azimuths
    step_us = RADAR_PERIOD_US // num_az
    az_t = t_scan_us + step_us * (np.arange(num_az) - (num_az // 2 - 1))
    encoder = (np.arange(num_az) * RADAR_ENCODER_SIZE // num_az).astype(np.uint16)
    power = rng.integers(0, 256, (num_az, spec.bins), dtype=np.uint8)
    return RadarScan.from_azimuths(az_t, encoder, power, spec.range_res_m)


def write_sequence(root: Path, spec: Synth = Synth()) -> Path:
    """Write the sequence ``root/spec.name`` and return its folder."""
    rng = np.random.default_rng(spec.seed)
    seq = Path(root) / spec.name
    for sub in ("applanix", "calib", "radar", "camera"):
        if sub != "camera" or spec.with_camera:
            (seq / sub).mkdir(parents=True, exist_ok=True)
    calib = calibration()
    write_calibration(seq / "calib", calib)

    r_us = radar_stamps(spec)
    t_end = int(r_us[-1]) + RADAR_PERIOD_US

    # Ground truth radar poses.
    pose_us = r_us + spec.pose_stamp_offset_us
    pose_us = np.concatenate([[pose_us[0] - RADAR_PERIOD_US], pose_us, [pose_us[-1] + RADAR_PERIOD_US]])
    T_enu_b = body_pose(spec, pose_us)
    T_enu_radar = T_enu_b @ calib.T_applanix_radar
    theta = spec.theta0_rad + spec.yaw_rate_rps * (pose_us - T0_US) / 1e6
    vel_enu = spec.speed_mps * np.stack([-np.sin(theta), np.cos(theta), 0 * theta], axis=1)
    R_radar_b = inverse(calib.T_applanix_radar)[:3, :3]
    omega_radar = np.tile(R_radar_b @ [0.0, 0.0, spec.yaw_rate_rps], (len(pose_us), 1))
    write_pose_csv(seq / "applanix" / "radar_poses.csv",
                   PoseTable(pose_us, T_enu_radar, vel_enu, omega_radar))

    # IMU at 200 Hz, from one period before the first scan to one after the last.
    imu_us = np.arange(int(r_us[0]) - RADAR_PERIOD_US, t_end + 1, IMU_PERIOD_US, dtype=np.int64)
    if spec.imu_blackout_us is not None:
        a, b = spec.imu_blackout_us
        imu_us = imu_us[(imu_us < a) | (imu_us >= b)]
    n = len(imu_us)
    omega_b = np.tile([0.0, 0.0, spec.yaw_rate_rps], (n, 1))
    f_b = np.tile([-spec.speed_mps * spec.yaw_rate_rps, 0.0, GRAVITY_MPS2], (n, 1))
    body = ImuData(imu_us, omega_b, f_b, ImuFrame.APPLANIX, True)
    write_imu_csv(seq / "applanix" / "imu_raw.csv", from_body(body, calib))
    removed = f_b - [0.0, 0.0, GRAVITY_MPS2]
    write_imu_csv(seq / "applanix" / "imu.csv", ImuData(imu_us, omega_b, removed, ImuFrame.APPLANIX, False))

    if spec.with_gnss:
        g_us = np.arange(int(r_us[0]), t_end, 1_000_000, dtype=np.int64)
        pos = body_pose(spec, g_us)[:, :3, 3]
        write_gnss_csv(seq / "applanix" / "gnss.csv",
                       GnssFixes(g_us, pos, np.tile([0.5, 0.5, 1.0], (len(g_us), 1))))

    for k, t in enumerate(r_us):
        scan = make_scan(spec, int(t), rng)
        if k not in spec.drop_radar:
            encode_radar_png(seq / "radar" / f"{int(t)}.png", scan)

    if spec.with_camera:
        cam_us = np.arange(int(r_us[0]) - 20_000, t_end, CAMERA_PERIOD_US, dtype=np.int64)
        h, w = spec.camera_hw
        for t in cam_us:
            if spec.camera_blackout_us and spec.camera_blackout_us[0] <= t < spec.camera_blackout_us[1]:
                continue
            write_camera_png(seq / "camera" / f"{int(t)}.png",
                             rng.integers(0, 256, (h, w, 3), dtype=np.uint8))

    if spec.with_metadata:
        meta = {"weather": spec.weather, "seed": spec.seed,
                "radar": {"range_res_m": spec.range_res_m, "range_bins": spec.bins,
                          "azimuths": spec.azimuths}}
        meta.update(spec.extra_metadata)
        (seq / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return seq
