"""Rendering the radar scans and camera images of a simulated sequence, in this process or in a
pool of workers: each frame draws from its own generator ``sensor_rng(seed, sensor, index)``, so
the bytes written do not depend on the number of workers."""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.data.calib import Calibration
from hybrid.data.camera import write_camera_png
from hybrid.data.radar import RadarScan, encode_radar_png
from hybrid.sim.config import FaultConfig, SimConfig, sensor_rng
from hybrid.sim.motion import Motion


@dataclass(frozen=True)
class RenderJob:
    """What a worker needs to render frames; pickled once per worker process."""

    root: Path
    seed: int
    motion: Motion
    world: Any
    weather: Any
    cfg: SimConfig
    calib: Calibration
    K: np.ndarray
    faults: FaultConfig


_WORKER_JOB: RenderJob | None = None
_WORKER_SIMS: dict[str, Any] = {}


def _init_worker(job: RenderJob) -> None:
    global _WORKER_JOB
    _WORKER_JOB = job
    _WORKER_SIMS.clear()


def _simulator(job: RenderJob, sensor: str) -> Any:
    if sensor not in _WORKER_SIMS:
        if sensor == "radar":
            from hybrid.sim.radar import RadarSimulator

            _WORKER_SIMS[sensor] = RadarSimulator(job.world, job.cfg.radar, job.weather,
                                                  job.calib.T_applanix_radar)
        else:
            from hybrid.sim.camera import CameraSimulator

            _WORKER_SIMS[sensor] = CameraSimulator(job.world, job.cfg.camera, job.weather, job.K,
                                                   job.calib.T_applanix_camera)
    return _WORKER_SIMS[sensor]


def _write_radar(job: RenderJob, k: int, t_first_us: int, offset_us: int) -> int:
    """Render revolution ``k`` and write it; returns the written (reported) scan stamp."""
    scan = _simulator(job, "radar").scan(job.motion.pose, int(t_first_us), sensor_rng(job.seed, "radar", k))
    if offset_us:
        scan = RadarScan.from_azimuths(scan.azimuth_t_us + offset_us, scan.encoder, scan.power,
                                       scan.range_res_m, scan.valid)
    encode_radar_png(job.root / "radar" / f"{scan.t_us}.png", scan)
    return int(scan.t_us)


def _write_camera(job: RenderJob, j: int, t_true_us: int, t_name_us: int, black: bool) -> None:
    cfg = job.cfg.camera
    if black:
        rgb = np.zeros((cfg.height, cfg.width, 3), np.uint8)
    else:
        T_enu_camera = job.motion.pose(np.array([t_true_us]))[0] @ job.calib.T_applanix_camera
        rgb = _simulator(job, "camera").render(T_enu_camera, int(t_true_us), sensor_rng(job.seed, "camera", j))
    write_camera_png(job.root / "camera" / f"{t_name_us}.png", rgb)


def _run_task(task: tuple[str, list[tuple]]) -> list[int]:
    sensor, items = task
    job = _WORKER_JOB
    assert job is not None, "worker not initialised"
    if sensor == "radar":
        return [_write_radar(job, *it) for it in items]
    for it in items:
        _write_camera(job, *it)
    return []


def render_frames(job: RenderJob, radar_items: list[tuple], camera_items: list[tuple],
                   workers: int) -> list[int]:
    """Write all radar and camera frames; returns the radar stamps in scan order."""
    if workers <= 1:
        _init_worker(job)
        stamps = _run_task(("radar", radar_items))
        _run_task(("camera", camera_items))
        return stamps
    # Interleaved chunks keep both sensors busy on every worker; results keep scan order.
    n_chunks = 4 * workers
    tasks = [("radar", radar_items[i::n_chunks]) for i in range(n_chunks)]
    tasks += [("camera", camera_items[i::n_chunks]) for i in range(n_chunks)]
    tasks = [t for t in tasks if t[1]]
    with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(job,)) as ex:
        results = list(ex.map(_run_task, tasks))
    by_k: dict[int, int] = {}
    for (sensor, items), res in zip(tasks, results):
        if sensor == "radar":
            by_k.update({it[0]: stamp for it, stamp in zip(items, res)})
    return [by_k[it[0]] for it in radar_items]
