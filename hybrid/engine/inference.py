"""Run RaCI-Net over a whole sequence, in order, carrying the temporal state.

The batched implementation of the engine's network step (:class:`hybrid.engine.estimator.Estimator`),
used by training validation: frames are fed in chunks of consecutive frames (each scan/image
encoded once); the LSTM state and the encodings of the scan/image two chunks share are carried
from chunk to chunk and reset after a gap (frames spanning a radar gap are dropped by the reader,
so the state would otherwise bridge an unseen interval). It gives the engine's outputs
(``tests/test_engine.py``: relative poses to 1e-5, the same camera flags). With 2 CPU threads it
is 4.3x faster than the engine's per-frame step with 2 threads, and about as fast as that step
with 1 thread, which is what the replay uses (``benchmarks/bench_replay.py``, numbers in
``hybrid.engine.replay.REPLAY_CPU_THREADS``).
"""
from __future__ import annotations

import numpy as np
import torch

from hybrid.data.config import DataConfig
from hybrid.data.dataset import FrameWindowDataset
from hybrid.data.frames import EstimationFrame
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError
from hybrid.geometry import compose_relative, vec_to_pose
from hybrid.engine.sources import RelativePoses
from hybrid.progress import Progress
from hybrid.trajectory import Trajectory
from network.prior import frame_dt_from_stamps


def _to_device(item: dict, device: torch.device) -> dict:
    return {k: (v[None].to(device) if isinstance(v, torch.Tensor) else v) for k, v in item.items()}


def consecutive_runs(frames: list[EstimationFrame]) -> list[tuple[int, int]]:
    """[start, end) index ranges of consecutive frames (split where a frame follows a gap)."""
    runs, start = [], 0
    for i in range(1, len(frames) + 1):
        if i == len(frames) or frames[i].follows_gap or frames[i].t0_us != frames[i - 1].t1_us:
            runs.append((start, i))
            start = i
    return runs


@torch.no_grad()
def predict_sequence(model: torch.nn.Module, sequence: BoreasSequence | str,
                     data_cfg: DataConfig, device: torch.device | str = "cpu",
                     chunk: int = 16, progress: bool = False) -> RelativePoses:
    """Network relative poses and covariances for every frame of ``sequence``, in order
    (``flags`` ``[camera_valid, radar_valid]`` and the attention masks filled)."""
    device = torch.device(device)
    ds = FrameWindowDataset([sequence], data_cfg, window=1, stride=1)
    frames = ds.frames[0]
    if not frames:
        raise DataError(f"{ds.sequences[0].root}: no estimation frames (need >= 2 radar scans "
                        "with IMU and ground truth)")
    model.eval()
    poses, covs, flags = [], [], []
    masks: dict[str, list[np.ndarray]] = {}
    runs = consecutive_runs(frames)
    run_starts = {a for a, _ in runs}
    chunks = [(s, min(chunk, e - s)) for a, e in runs for s in range(a, e, chunk)]
    state, cache = None, None
    with Progress(len(frames), f"network {ds.sequences[0].name}", progress) as bar:
        for start, n in chunks:
            if start in run_starts:  # a new run (after a gap): reset the temporal state
                state, cache = None, None
            batch = _to_device(ds.load_window(0, start, n), device)
            out = model(batch["radar"], batch["camera"], batch["imu"],
                        camera_valid=batch["camera_valid"], radar_valid=batch["radar_valid"],
                        state=state, cache=cache, frame_dt_s=frame_dt_from_stamps(batch["t_us"]),
                        R_pose_body=batch["R_pose_body"])
            state, cache = out.state, out.cache  # the next chunk starts at this chunk's last scan
            poses.append(out.pose[0].double().cpu().numpy())
            covs.append(out.cov[0].double().cpu().numpy())
            flags.append(out.flags[0].cpu().numpy())
            for name, m in out.masks.items():
                masks.setdefault(name, []).append(m[0].float().cpu().numpy())
            bar.advance(n)
    return RelativePoses(
        frames=frames,
        pose=np.concatenate(poses),
        cov=np.concatenate(covs),
        masks={k: np.concatenate(v) for k, v in masks.items()},
        flags=np.concatenate(flags),
    )


def compose_open_loop(frames: list[EstimationFrame], pose_vec: np.ndarray,
                      T_w_0: np.ndarray | None = None) -> Trajectory:
    """Chain relative poses ``(N, 6)`` into a trajectory at the radar stamps.

    Across a dropped interval (a frame whose t0 is not the previous t1) the previous relative
    pose is repeated, scaled to the interval length in whole frames (constant velocity): the
    open-loop trajectory has no other information there.
    """
    T_rel = vec_to_pose(pose_vec)
    stamps = [frames[0].t0_us]
    rels = []
    for i, f in enumerate(frames):
        if f.t0_us != stamps[-1]:
            # constant-velocity bridge from the last frame
            rels.append(rels[-1] if rels else np.eye(4))
            stamps.append(f.t0_us)
        rels.append(T_rel[i])
        stamps.append(f.t1_us)
    T = compose_relative(np.eye(4) if T_w_0 is None else T_w_0, np.stack(rels))
    return Trajectory(t_us=np.asarray(stamps, dtype=np.int64), T_world_sensor=T)


def resolve_device(name: str | None) -> torch.device:
    """``None``/``auto``: CUDA when present, else CPU."""
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)

