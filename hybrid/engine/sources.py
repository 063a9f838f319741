"""Relative-pose sources for the factor graph: the network, or perturbed ground truth.

A source turns the estimation frames of a sequence into per-frame relative poses ``[t, r]``
(network order, frame of ``DataConfig.pose_frame``) with a 6x6 covariance in the same order.
The perturbed-ground-truth source has known, correct covariances, so the graph can be tested
honestly (smoothed must beat open-loop; NEES near the dimension).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.data.frames import EstimationFrame
from hybrid.geometry import pose_to_vec


@dataclass(frozen=True)
class RelativePoses:
    """Per-frame relative poses of a sequence.

    pose ``(N, 6)`` ``[x, y, z, roll, pitch, yaw]`` [m, rad] of ``T_k_k1``; cov ``(N, 6, 6)`` in
    that order; masks ``{name: (N, D)}`` (network only); flags ``(N, 2)`` ``[camera, radar]``
    validity (network only). What the front end measured: ``rotation_measured`` (False: the
    rotation is the integrated gyro's) and ``planar`` (a radar alone: no z, roll or pitch); the
    factor graph leaves what was not measured to the IMU (:func:`graphs.factors.learned_covariance`).
    ``radar_yaw`` ``(N,)`` bool: the frames whose rotation is the radar's own yaw all the same
    (an IMU gap inside the frame, :mod:`hybrid.engine.radar_yaw`); None: none.
    """

    frames: list[EstimationFrame]
    pose: np.ndarray
    cov: np.ndarray
    masks: dict[str, np.ndarray]
    flags: np.ndarray | None = None
    rotation_measured: bool = True
    planar: bool = False
    radar_yaw: np.ndarray | None = None

    def measures_of(self, k: int) -> dict[str, bool]:
        """What frame ``k``'s relative pose measures, as ``hybrid.bridge.network_to_measurement``
        takes it."""
        radar_yaw = self.radar_yaw is not None and bool(self.radar_yaw[k])
        return {"rotation_measured": bool(self.rotation_measured or radar_yaw), "planar": bool(self.planar)}


def perturbed_ground_truth(frames: list[EstimationFrame], sigmas_t_r: np.ndarray,
                           seed: int = 0) -> RelativePoses:
    """Ground-truth relative poses with Gaussian noise of known per-component sigmas.

    The noise is added in the network's own parametrisation, ``[t, rpy] = [t, rpy]_gt + n`` with
    ``n ~ N(0, diag(sigmas^2))``, and the reported covariance is exactly ``diag(sigmas^2)``:
    the same error model the network's Gaussian NLL assumes, so the bridge and the graph see
    a perfectly calibrated source.
    """
    sig = np.asarray(sigmas_t_r, dtype=float)
    if sig.shape != (6,) or np.any(sig <= 0):
        raise ValueError(f"perturbed_ground_truth: expected 6 positive sigmas [t(3) m, r(3) rad], "
                         f"got {sig}")
    rng = np.random.default_rng(seed)
    pose = np.stack([pose_to_vec(f.T_rel_gt) for f in frames])
    pose = pose + rng.normal(0.0, 1.0, pose.shape) * sig
    cov = np.broadcast_to(np.diag(sig**2), (len(frames), 6, 6)).copy()
    return RelativePoses(frames=frames, pose=pose, cov=cov, masks={})


# --- cache of a model's relative poses ---------------------------------------------------------
# The network is the slow part of an evaluation (minutes per kilometre on a CPU); the factor
# graph takes seconds. Caching the relative poses of each sequence lets graph settings
# (--set graph.*) be swept on the same network outputs. A cache file is keyed by a source id
# (the network's weights and the data/model settings that shape its input) and by the frames'
# stamps, so a stale file is recomputed, never reused.

CACHE_FORMAT = 1


def source_id(settings: dict, weights: dict | None = None) -> str:
    """SHA-256 of the JSON of ``settings`` and of a network's ``weights`` (a state_dict: names,
    shapes, dtypes and values; the checkpoint file's other contents, e.g. its graph settings, do
    not change the relative poses and are left out)."""
    import hashlib
    import json

    import torch

    h = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    for name in sorted(weights or {}):
        t = weights[name].detach().cpu().contiguous()
        h.update(f"{name}:{tuple(t.shape)}:{t.dtype}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def _stamps(frames: list[EstimationFrame]) -> np.ndarray:
    return np.array([[f.t0_us, f.t1_us] for f in frames], dtype=np.int64).reshape(-1, 2)


def save_relative_poses(path: Path, rel: RelativePoses, source: str) -> None:
    """Write ``rel`` (without its frames, which are rebuilt from the sequence) to ``path``
    (``.npz``), atomically."""
    import io

    from hybrid.data.fileio import write_bytes_atomic

    arrays = {"format": np.array(CACHE_FORMAT), "source": np.array(source),
              "stamps_us": _stamps(rel.frames), "pose": rel.pose, "cov": rel.cov}
    if rel.flags is not None:
        arrays["flags"] = rel.flags
    if rel.radar_yaw is not None:
        arrays["radar_yaw"] = rel.radar_yaw
    arrays.update({f"mask_{name}": m for name, m in rel.masks.items()})
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, buf.getvalue())


def load_relative_poses(path: Path, frames: list[EstimationFrame], source: str
                        ) -> tuple[RelativePoses | None, str]:
    """The cached relative poses in ``path`` if they are of ``source`` for exactly ``frames``;
    otherwise ``(None, why)`` (missing, other format, other source, other frames, unreadable)."""
    import zipfile

    if not path.is_file():
        return None, "no cache file"
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["format"]) != CACHE_FORMAT:
                return None, f"cache format {int(z['format'])}, expected {CACHE_FORMAT}"
            if str(z["source"]) != source:
                return None, "made by other network weights or other data/model settings"
            if not np.array_equal(z["stamps_us"], _stamps(frames)):
                return None, "made for other frames"
            n = len(frames)
            pose, cov = np.asarray(z["pose"], float), np.asarray(z["cov"], float)
            if pose.shape != (n, 6) or cov.shape != (n, 6, 6):
                return None, f"pose/cov of shape {pose.shape}/{cov.shape}, expected ({n}, 6)/({n}, 6, 6)"
            flags = np.asarray(z["flags"]) if "flags" in z.files else None
            radar_yaw = np.asarray(z["radar_yaw"], bool) if "radar_yaw" in z.files else None
            masks = {k[len("mask_"):]: np.asarray(z[k]) for k in z.files if k.startswith("mask_")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:  # truncated/foreign
        return None, f"unreadable ({err})"
    return RelativePoses(frames=frames, pose=pose, cov=cov, masks=masks, flags=flags,
                         radar_yaw=radar_yaw), ""
