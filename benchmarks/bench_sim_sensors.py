"""Simulated radar and camera: speed per scan/frame, and how much motion each sensor carries.

Prints, on a drive (procedural or a real Boreas demo piece):

* world generation time, ms per radar scan, ms per camera frame per weather (median);
* classical radar odometry (k-strongest + ICP, ``hybrid.baselines.radar_icp``): mean translation
  [m] and yaw [deg] error per 0.25 s frame, per weather, and the ratio to clear weather;
* camera optical flow (pyramidal LK on Shi-Tomasi corners) against the flow implied by the true
  motion and ``render_depth``: mean over frame pairs of the median end-point error [px], per
  weather, and the ratio to clear weather.

    OMP_NUM_THREADS=1 python benchmarks/bench_sim_sensors.py [--trajectory procedural:400]
        [--seed 0] [--pairs 16] [--weathers sunny,overcast,snow,rain,night,glare,fog]

``run(...)`` returns the numbers as a dict (for ``benchmarks/bench_sim.py``).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hybrid.baselines.radar_icp import odometry, relative_pose_errors
from hybrid.constants import WEATHERS
from hybrid.geometry import inverse
from hybrid.sim.calibration import sim_calibration
from hybrid.sim.camera import CameraSimulator
from hybrid.sim.camera_flow import motion_flow, tracked_flow_error
from hybrid.sim.config import sensor_rng
from hybrid.sim.motion import Motion
from hybrid.sim.radar import RadarSimulator
from hybrid.sim.sensor_config import CameraSimConfig, RadarSimConfig, WorldConfig
from hybrid.sim.weather import weather_params
from hybrid.sim.world import World

RADAR_PERIOD_US = 250_000
CAMERA_PERIOD_US = 100_000


def _motion(spec: str, seed: int) -> Motion:
    kind, *rest = spec.split(":")
    if kind == "procedural":
        return Motion.procedural(seed, float(rest[0]) if rest else 400.0)
    if kind == "boreas-demo":
        seq, start, length = rest
        return Motion.from_boreas_demo(seq, float(start), float(length))
    raise SystemExit(f"--trajectory: expected procedural[:LENGTH_M] or "
                     f"boreas-demo:SEQ:START_M:LENGTH_M, got {spec!r}")


def run(trajectory: str = "procedural:400", seed: int = 0, pairs: int = 16,
        weathers: tuple[str, ...] = WEATHERS) -> dict:
    """Measure; returns ``{"world_s", "radar_ms", "radar_cpu_ms", "icp_ms", "camera_ms": {w},
    "camera_cpu_ms": {w}, "icp": {w: (t_m, yaw_deg)}, "flow_px": {w}}`` (ms are medians; wall
    and process CPU time, which differ when other processes share the cores)."""
    motion = _motion(trajectory, seed)
    calib, K = sim_calibration(CameraSimConfig().width, CameraSimConfig().height)
    t_start = time.perf_counter()
    world = World.generate(motion.pose(motion.stamps(5.0)), seed, WorldConfig())
    out: dict = {"world_s": time.perf_counter() - t_start, "camera_ms": {}, "camera_cpu_ms": {},
                 "icp": {},
                 "flow_px": {}, "pairs": pairs, "trajectory": trajectory}
    span = motion.t1_us - motion.t0_us - 2 * RADAR_PERIOD_US
    # radar: (pairs + 1) consecutive scans in the middle of the drive
    t_radar0 = motion.t0_us + max(0, (span - (pairs + 1) * RADAR_PERIOD_US) // 2)
    # camera: pairs of consecutive frames spread over the drive
    t_cam = motion.t0_us + RADAR_PERIOD_US + np.linspace(0, span - CAMERA_PERIOD_US,
                                                         pairs).astype(np.int64)
    radar_ms, radar_cpu_ms, icp_ms = [], [], []
    for name in weathers:
        wx = weather_params(name)
        rsim = RadarSimulator(world, RadarSimConfig(), wx, calib.T_applanix_radar)
        rng = sensor_rng(seed, "radar")
        scans = []
        for k in range(pairs + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            scans.append(rsim.scan(motion.pose, int(t_radar0 + k * RADAR_PERIOD_US), rng))
            radar_ms.append(1e3 * (time.perf_counter() - t0))
            radar_cpu_ms.append(1e3 * (time.process_time() - c0))
        t0 = time.perf_counter()
        est = odometry(scans)
        icp_ms.append(1e3 * (time.perf_counter() - t0) / pairs)
        T_enu_radar = motion.pose(np.array([s.t_us for s in scans])) @ calib.T_applanix_radar
        trans, yaw = relative_pose_errors(est, inverse(T_enu_radar[:-1]) @ T_enu_radar[1:])
        out["icp"][name] = (float(trans.mean()), float(yaw.mean()))

        csim = CameraSimulator(world, CameraSimConfig(), wx, K, calib.T_applanix_camera)
        rng = sensor_rng(seed, "camera")
        frame_ms, frame_cpu_ms, epe = [], [], []
        for t in t_cam:
            stamps = np.array([t, t + CAMERA_PERIOD_US])
            T_enu_camera = motion.pose(stamps) @ calib.T_applanix_camera
            imgs = []
            for i in range(2):
                t0, c0 = time.perf_counter(), time.process_time()
                imgs.append(csim.render(T_enu_camera[i], int(stamps[i]), rng))
                frame_ms.append(1e3 * (time.perf_counter() - t0))
                frame_cpu_ms.append(1e3 * (time.process_time() - c0))
            flow, valid = motion_flow(csim.render_depth(T_enu_camera[0], int(stamps[0])), K,
                                      inverse(T_enu_camera[0]) @ T_enu_camera[1])
            epe.append(tracked_flow_error(imgs[0], imgs[1], flow, valid))
        out["camera_ms"][name] = float(np.median(frame_ms))
        out["camera_cpu_ms"][name] = float(np.median(frame_cpu_ms))
        out["flow_px"][name] = float(np.mean(epe))
    out["radar_ms"] = float(np.median(radar_ms))
    out["radar_cpu_ms"] = float(np.median(radar_cpu_ms))
    out["icp_ms"] = float(np.median(icp_ms))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trajectory", default="procedural:400")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pairs", type=int, default=16)
    parser.add_argument("--weathers", default=",".join(WEATHERS))
    args = parser.parse_args()
    res = run(args.trajectory, args.seed, args.pairs, tuple(args.weathers.split(",")))
    print(f"trajectory {res['trajectory']}  seed {args.seed}  pairs {res['pairs']}  "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"world generation            {res['world_s'] * 1e3:8.1f} ms")
    print(f"radar scan (median)         {res['radar_ms']:8.1f} ms wall, "
          f"{res['radar_cpu_ms']:.1f} ms CPU  (400 azimuths x {RadarSimConfig().range_bins} bins)")
    print(f"radar ICP per pair (median) {res['icp_ms']:8.1f} ms")
    clear_t, clear_y = res["icp"].get("sunny", next(iter(res["icp"].values())))
    clear_f = res["flow_px"].get("sunny", next(iter(res["flow_px"].values())))
    print(f"{'weather':10s} {'cam ms':>7s} {'cam CPU':>7s} {'ICP t [m]':>10s} {'x clear':>8s} "
          f"{'ICP yaw [deg]':>14s} {'x clear':>8s} {'flow EPE [px]':>14s} {'x clear':>8s}")
    for name in res["icp"]:
        t, y = res["icp"][name]
        f = res["flow_px"][name]
        print(f"{name:10s} {res['camera_ms'][name]:7.1f} {res['camera_cpu_ms'][name]:7.1f} "
              f"{t:10.3f} {t / clear_t:8.2f} {y:14.3f} "
              f"{y / clear_y:8.2f} {f:14.2f} {f / clear_f:8.2f}")


if __name__ == "__main__":
    main()
