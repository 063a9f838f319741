"""Simulator throughput: one 1 km sequence at default sensor sizes, end to end (prints numbers).

Prints, for ``--trajectory`` (default a 1 km procedural drive) with ``SimConfig`` defaults (radar
400 x 272 bins, camera 320x256) and ``--workers`` processes rendering radar and camera frames:

* the wall time of :func:`hybrid.sim.writer.simulate_sequence` and the frames written per second
  for each sensor (radar scans, camera images, IMU and ground-truth rows) over that wall time;
* single-process frames/s of the radar and camera simulators alone (``--probe`` frames each),
  so that the cost of each sensor is visible separately;
* the CPU time of all processes, i.e. the wall time on otherwise idle cores (the machine may be
  shared).

The target is <= 60 s for 1 km on 2 cores.

    OMP_NUM_THREADS=1 python benchmarks/bench_sim.py [--workers 2] [--trajectory procedural:1000]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from hybrid.data.sequence import BoreasSequence
from hybrid.sim.calibration import sim_calibration
from hybrid.sim.config import SimConfig, sensor_rng
from hybrid.sim.trajectory_spec import make_motion, parse_trajectory_spec
from hybrid.sim.writer import ROUTE_HZ, simulate_sequence

TARGET_S = 60.0


def _probe(cfg: SimConfig, spec: str, seed: int, weather: str, n: int) -> dict[str, float]:
    """Single-process frames/s of the radar and camera simulators on ``n`` frames each."""
    from hybrid.sim.camera import CameraSimulator
    from hybrid.sim.radar import RadarSimulator
    from hybrid.sim.weather import weather_params
    from hybrid.sim.world import World

    motion = make_motion(parse_trajectory_spec(spec), seed)
    calib, K = sim_calibration(cfg.camera.width, cfg.camera.height)
    t = time.perf_counter()
    world = World.generate(motion.pose(motion.stamps(ROUTE_HZ)), seed, cfg.world)
    world_s = time.perf_counter() - t
    wx = weather_params(weather, cfg.strength)
    radar = RadarSimulator(world, cfg.radar, wx, calib.T_applanix_radar)
    camera = CameraSimulator(world, cfg.camera, wx, K, calib.T_applanix_camera)
    t_first = motion.t0_us + np.arange(n) * 250_000
    t = time.perf_counter()
    for k, tf in enumerate(t_first):
        radar.scan(motion.pose, int(tf), sensor_rng(seed, "radar", k))
    radar_fps = n / (time.perf_counter() - t)
    t_cam = motion.t0_us + 50_000 + np.arange(n) * 100_000
    t = time.perf_counter()
    for j, tc in enumerate(t_cam):
        T = motion.pose(np.array([tc]))[0] @ calib.T_applanix_camera
        camera.render(T, int(tc), sensor_rng(seed, "camera", j))
    camera_fps = n / (time.perf_counter() - t)
    return {"world_s": world_s, "radar_fps": radar_fps, "camera_fps": camera_fps}


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and its reaped children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectory", default="procedural:1000")
    ap.add_argument("--weather", default="snow")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--probe", type=int, default=40, help="frames per sensor of the probe")
    ap.add_argument("--out", type=Path, default=None, help="keep the sequence here")
    args = ap.parse_args()

    cfg = SimConfig(workers=args.workers)
    print(f"simulator benchmark: {args.trajectory}, weather {args.weather}, radar "
          f"{cfg.radar.azimuths}x{cfg.radar.range_bins} bins, camera {cfg.camera.width}x"
          f"{cfg.camera.height}, workers {args.workers}, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs")
    probe = _probe(dataclasses.replace(cfg, workers=1), args.trajectory, args.seed, args.weather,
                   args.probe)
    print(f"  world generation           {probe['world_s']:7.2f} s")
    print(f"  radar alone (1 process)    {probe['radar_fps']:7.1f} scans/s   (real time: 4)")
    print(f"  camera alone (1 process)   {probe['camera_fps']:7.1f} images/s  (real time: 10)")

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out if args.out is not None else Path(tmp)
        t, cpu = time.perf_counter(), _cpu_s()
        root = simulate_sequence(out, args.trajectory, args.weather, args.seed, cfg, overwrite=True)
        wall, cpu = time.perf_counter() - t, _cpu_s() - cpu
        seq = BoreasSequence(root)
        meta = seq.metadata
        n_radar, n_cam = len(seq.radar_stamps_us), len(seq.camera_stamps_us)
        n_imu, n_gt = len(seq.imu()), len(seq.poses("applanix"))
        size_mb = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6
        print(f"  sequence: {meta['length_m']:.0f} m, {(meta['t1_us'] - meta['t0_us']) * 1e-6:.1f} s "
              f"of driving, {size_mb:.0f} MB")
        print(f"  end to end                 {wall:7.2f} s  (target <= {TARGET_S:.0f} s: "
              f"{'met' if wall <= TARGET_S else 'NOT met'})")
        # On a shared machine the wall time includes waiting for the CPU; the CPU time spread
        # over the workers is what the run would take on otherwise idle cores.
        print(f"  CPU time (all processes)   {cpu:7.2f} s  -> {cpu / args.workers:.2f} s on "
              f"{args.workers} idle cores")
        for name, n in (("radar scans", n_radar), ("camera images", n_cam), ("IMU rows", n_imu),
                        ("ground-truth rows", n_gt)):
            print(f"  {name:<26} {n:7d}   {n / wall:9.1f} /s")


if __name__ == "__main__":
    main()
