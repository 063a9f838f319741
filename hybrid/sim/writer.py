"""Write one simulated sequence in the exact Boreas layout (plus ``metadata.yaml``).

Layout written (DESIGN §4; read back unchanged by :class:`hybrid.data.sequence.BoreasSequence`)::

    boreas-sim-<weather>-<trajectory>-s<seed>/
        applanix/ radar_poses.csv camera_poses.csv (16-digit µs stamps, as the file names)
                  lidar_poses.csv gps_post_process.csv (200 Hz, Applanix frame)
                  imu_raw.csv (raw IMU frame, gravity included) imu.csv (Applanix, gravity removed)
                  gnss.csv
        calib/    T_applanix_lidar.txt T_radar_lidar.txt T_camera_lidar.txt P_camera.txt
                  T_applanix_imu.txt
        radar/    <t_us>.png   one per 4 Hz revolution, stamped at azimuth 199
        camera/   <t_us>.png   10 Hz, stamped at mid-exposure
        metadata.yaml

Timing over the piece ``[t0, t1]`` of the motion: radar revolution ``k`` starts at
``t0 + k / radar_hz``; camera image ``j`` is exposed around ``t0 + 50 ms + j / camera_hz``; IMU
and ``gps_post_process`` on the 200 Hz grid from ``t0``. Ground-truth pose files are evaluated at
the stamps written in the sensor files (with a jitter fault, the reported ones), in the same
16-digit µs form as the file names: the Boreas devkit (pyboreas) builds each frame's file name
from the pose file's stamp text, so the two must match digit for digit.

Determinism: every frame draws from its own generator ``sensor_rng(seed, sensor, index)``, so
the bytes do not depend on the number of worker processes, and no wall clock is recorded.
Atomicity: everything is written into a hidden temporary folder beside the target, renamed
into place at the end.
"""
from __future__ import annotations

import logging
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hybrid import __version__
from hybrid.configio import to_dict
from hybrid.constants import GT_HZ, IMU_HZ
from hybrid.data.calib import Calibration, write_calibration
from hybrid.data.fileio import write_text_atomic
from hybrid.data.gnss import write_gnss_csv
from hybrid.data.imu import ImuData, write_imu_csv
from hybrid.data.poses import PoseTable, write_pose_csv
from hybrid.errors import SimulationError
from hybrid.sim.calibration import sim_calibration
from hybrid.sim.config import BlackoutMode, FaultConfig, SimConfig, sensor_rng
from hybrid.sim.faults import (camera_blackout, check_fault_times, corrupt_index, dropped_radar_scans,
                               imu_keep, jitter_stamps, truncate_file)
from hybrid.sim.frame_render import RenderJob, render_frames
from hybrid.sim.gnss import simulate_gnss
from hybrid.sim.imu import simulate_imu
from hybrid.sim.motion import Motion
from hybrid.sim.trajectory_spec import TrajectorySpec, make_motion, parse_trajectory_spec, sequence_name

log = logging.getLogger(__name__)

METADATA_FILE = "metadata.yaml"
CAMERA_PHASE_US = 50_000  # first camera exposure centre after the piece start [us]
LIDAR_PHASE_US = 20_000  # first lidar pose after the piece start [us]
ROUTE_HZ = 5.0  # pose rate of the route handed to World.generate [Hz]


def sensor_pose_table(motion: Motion, t_us: np.ndarray, T_applanix_sensor: np.ndarray) -> PoseTable:
    """Ground truth of a sensor rigidly mounted at ``T_applanix_sensor`` at stamps ``t_us`` (N,).

    ``vel_enu`` is the velocity of the sensor origin, ``v + R_enu_b (omega_b x r_b)``;
    ``omega_sensor = R_applanix_sensor^T omega_b``.
    """
    t_us = np.asarray(t_us, dtype=np.int64)
    T_b = motion.pose(t_us)
    R_b_s, r_b = T_applanix_sensor[:3, :3], T_applanix_sensor[:3, 3]
    omega_b = motion.omega_b(t_us)
    vel = motion.velocity_enu(t_us) + np.einsum("nij,nj->ni", T_b[:, :3, :3], np.cross(omega_b, r_b))
    return PoseTable(t_us, T_b @ T_applanix_sensor, vel, omega_b @ R_b_s)


def _imu_subset(imu: ImuData, keep: np.ndarray) -> ImuData:
    """The samples of ``imu`` where ``keep``."""
    return ImuData(imu.t_us[keep], imu.omega[keep], imu.acc[keep], imu.frame, imu.gravity_included)


def _metadata(name: str, spec: TrajectorySpec, weather_name: str, strength: float, seed: int,
              cfg: SimConfig, motion: Motion, faults: FaultConfig, weather: Any,
              n_radar: int, n_camera: int, dropped: list[int], corrupted: list[str],
              length_m: float) -> dict[str, Any]:
    """``metadata.yaml``: what was simulated, with which settings, faults and weather."""
    return {
        "format": "boreas-sim",
        "name": name,
        "code_version": __version__,
        "weather": weather_name,
        "strength": float(strength),
        "seed": int(seed),
        "trajectory": str(spec),
        "t0_us": int(motion.t0_us),
        "t1_us": int(motion.t1_us),
        "length_m": round(float(length_m), 3),
        "radar": {**to_dict(cfg.radar), "scans": n_radar},
        "camera": {**to_dict(cfg.camera), "images": n_camera},
        "imu": {"rate_hz": IMU_HZ, "imu_raw": "raw IMU frame (calib/T_applanix_imu), gravity included",
                "imu": "Applanix frame, gravity removed", **to_dict(cfg.imu)},
        "gnss": to_dict(cfg.gnss),
        "faults": {**to_dict(faults), "dropped_radar_scans": dropped, "corrupted_files": corrupted},
        "world": to_dict(cfg.world),
        "weather_params": to_dict(weather),
    }


def simulate_sequence(out_dir: str | Path, trajectory_spec: str, weather: str, seed: int,
                      cfg: SimConfig | None = None, faults: FaultConfig | None = None,
                      strength: float | None = None, name: str | None = None,
                      demo_root: str | Path | None = None, overwrite: bool = False,
                      workers: int | None = None) -> Path:
    """Simulate one sequence into ``out_dir/<name>`` and return that folder.

    Args:
        out_dir: parent folder (created if needed).
        trajectory_spec: ``boreas-demo:SEQ:START_M:LENGTH_M`` or ``procedural[:LENGTH_M]``.
        weather: one of :data:`hybrid.constants.WEATHERS`.
        seed: seed of every random stream (same seed -> byte-identical files).
        cfg: simulator settings (default ``SimConfig()``).
        faults: injected faults (default ``cfg.faults``).
        strength: weather strength in [0, 2] (default ``cfg.strength``).
        name: folder name (default :func:`sequence_name`).
        demo_root: ``shared/boreas-demo`` to read real trajectories from (default: shipped copy).
        overwrite: replace an existing folder of the same name.
        workers: processes rendering radar/camera frames (default ``cfg.workers``).

    Raises:
        SimulationError: bad spec/weather/strength, target exists, piece too short.
    """
    from hybrid.sim.weather import weather_params
    from hybrid.sim.world import World

    cfg = SimConfig() if cfg is None else cfg
    faults = cfg.faults if faults is None else faults
    strength = cfg.strength if strength is None else float(strength)
    workers = cfg.workers if workers is None else int(workers)
    spec = parse_trajectory_spec(trajectory_spec)
    wx = weather_params(weather, strength)
    name = sequence_name(spec, weather, seed) if name is None else name
    out_dir = Path(out_dir)
    final = out_dir / name
    if final.exists() and not overwrite:
        raise SimulationError(f"{final}: already exists (pass overwrite=True to replace it)")
    out_dir.mkdir(parents=True, exist_ok=True)

    motion = make_motion(spec, seed, demo_root)
    calib, K = sim_calibration(cfg.camera.width, cfg.camera.height)
    t0, t1 = motion.t0_us, motion.t1_us
    n_radar = int(np.floor((t1 - t0) / (1e6 / cfg.radar.hz)))
    if n_radar < 6:
        raise SimulationError(f"trajectory {spec}: only {n_radar} radar revolutions fit in "
                              f"{(t1 - t0) * 1e-6:.2f} s; need >= 6 (use a longer piece)")
    check_fault_times(faults, (t1 - t0) * 1e-6)
    world = World.generate(motion.pose(motion.stamps(ROUTE_HZ)), seed, cfg.world)

    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=out_dir))
    try:
        for sub in ("applanix", "calib", "radar", "camera"):
            (tmp / sub).mkdir()
        write_calibration(tmp / "calib", calib)
        frames = _frame_items(motion, cfg, faults, seed, n_radar)
        job = RenderJob(tmp, int(seed), motion, world, wx, cfg, calib, K, faults)
        radar_stamps = np.asarray(render_frames(job, frames.radar, frames.camera, workers), np.int64)
        cam_written = np.array([it[2] for it in frames.camera], np.int64)
        corrupted = _corrupt_files(tmp, faults, radar_stamps, cam_written)
        _write_ground_truth(tmp / "applanix", motion, calib, cfg, radar_stamps, cam_written)
        _write_imu_and_gnss(tmp / "applanix", motion, calib, cfg, faults, seed)
        meta = _metadata(name, spec, weather, strength, seed, cfg, motion, faults, wx,
                         len(radar_stamps), len(cam_written), frames.dropped, corrupted,
                         motion.length_m())
        text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None, width=100)
        write_text_atomic(tmp / METADATA_FILE, text)
        _publish(tmp, final, out_dir, name)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("simulated %s: %d radar scans, %d camera images, %.0f m", final,
             len(radar_stamps), len(cam_written), meta["length_m"])
    return final


@dataclass
class _FrameItems:
    """The frames to render: radar ``(k, t_first_us, offset_us)`` (dropped scans left out),
    camera ``(j, t_true_us, t_name_us, black)`` (missing blackout images left out)."""

    radar: list[tuple[int, int, int]]
    camera: list[tuple[int, int, int, bool]]
    dropped: list[int]


def _frame_items(motion: Motion, cfg: SimConfig, faults: FaultConfig, seed: int, n_radar: int) -> _FrameItems:
    t0, t1 = motion.t0_us, motion.t1_us
    radar_period_us = 1e6 / cfg.radar.hz
    cam_period_us = 1e6 / cfg.camera.hz
    # Radar: revolution k starts at t0 + k * period; dropped scans are never rendered.
    dropped = sorted(dropped_radar_scans(n_radar, faults, sensor_rng(seed, "fault-radar-drop")))
    t_first = t0 + np.round(np.arange(n_radar) * radar_period_us).astype(np.int64)
    radar_offsets = jitter_stamps(np.zeros(n_radar, np.int64), radar_period_us, faults,
                                  sensor_rng(seed, "fault-radar-jitter"))
    radar_items = [(k, int(t_first[k]), int(radar_offsets[k])) for k in range(n_radar)
                   if k not in dropped]
    # Camera: exposure centres on a 10 Hz grid; blackouts black or absent.
    half_exp_us = int(round(cfg.camera.exposure_s * 5e5))
    t_cam = motion.stamps(cfg.camera.hz, t0 + CAMERA_PHASE_US, t1 - half_exp_us)
    t_cam_name = jitter_stamps(t_cam, cam_period_us, faults, sensor_rng(seed, "fault-camera-jitter"))
    black = camera_blackout((t_cam - t0) * 1e-6, faults)
    camera_items = [(j, int(t_cam[j]), int(t_cam_name[j]), bool(black[j])) for j in range(len(t_cam))
                    if not (black[j] and faults.camera_blackout_mode is BlackoutMode.MISSING)]
    return _FrameItems(radar_items, camera_items, dropped)


def _corrupt_files(tmp: Path, faults: FaultConfig, radar_stamps: np.ndarray, cam_written: np.ndarray
                   ) -> list[str]:
    """Truncate one written image per sensor named in ``faults.corrupt``; their names."""
    corrupted: list[str] = []
    for sensor, stamps in (("radar", radar_stamps), ("camera", cam_written)):
        if sensor in faults.corrupt and len(stamps):
            path = tmp / sensor / f"{int(stamps[corrupt_index(len(stamps))])}.png"
            truncate_file(path)
            corrupted.append(f"{sensor}/{path.name}")
    return corrupted


def _write_ground_truth(app: Path, motion: Motion, calib: Calibration, cfg: SimConfig,
                        radar_stamps: np.ndarray, cam_written: np.ndarray) -> None:
    """Ground truth at the written stamps (the radar's is its azimuth-199 stamp), the lidar's
    and the 200 Hz Applanix poses."""
    t0, t1 = motion.t0_us, motion.t1_us
    write_pose_csv(app / "radar_poses.csv",
                   sensor_pose_table(motion, radar_stamps, calib.T_applanix_radar))
    write_pose_csv(app / "camera_poses.csv",
                   sensor_pose_table(motion, cam_written, calib.T_applanix_camera))
    t_lidar = motion.stamps(cfg.lidar_hz, t0 + LIDAR_PHASE_US, t1)
    write_pose_csv(app / "lidar_poses.csv",
                   sensor_pose_table(motion, t_lidar, calib.T_applanix_lidar))
    t_gt = motion.stamps(GT_HZ)
    write_pose_csv(app / "gps_post_process.csv", sensor_pose_table(motion, t_gt, np.eye(4)))


def _write_imu_and_gnss(app: Path, motion: Motion, calib: Calibration, cfg: SimConfig, faults: FaultConfig,
                        seed: int) -> None:
    """The IMU files (both share one noise realisation) with their gaps; GNSS with its outages."""
    t_imu = motion.stamps(IMU_HZ)
    imu = simulate_imu(motion, calib, cfg.imu, t_imu, sensor_rng(seed, "imu"), IMU_HZ)
    keep = imu_keep((t_imu - motion.t0_us) * 1e-6, faults)
    write_imu_csv(app / "imu_raw.csv", _imu_subset(imu.raw, keep))
    write_imu_csv(app / "imu.csv", _imu_subset(imu.applanix, keep))
    if cfg.gnss.enabled:
        write_gnss_csv(app / "gnss.csv", simulate_gnss(motion, cfg.gnss, sensor_rng(seed, "gnss")))


def _publish(tmp: Path, final: Path, out_dir: Path, name: str) -> None:
    """The finished temporary folder renamed into place (replacing an earlier one), shareable."""
    # mkdtemp/mkstemp create private 0700/0600 entries; a dataset is meant to be shared.
    for path in (tmp, *tmp.rglob("*")):
        os.chmod(path, 0o755 if path.is_dir() else 0o644)
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".old", dir=out_dir))
        os.replace(final, old / name)
        os.replace(tmp, final)
        shutil.rmtree(old)
    else:
        os.replace(tmp, final)


# simulate_sequence's names, and the trajectory-spec helpers it takes its arguments through
__all__ = ["TrajectorySpec", "parse_trajectory_spec", "make_motion", "sequence_name",
           "sensor_pose_table", "simulate_sequence", "METADATA_FILE"]
