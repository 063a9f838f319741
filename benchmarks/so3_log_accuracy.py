"""Accuracy of ``hybrid.geometry.so3_log`` against GTSAM's ``Rot3.Logmap``, near pi.

    python benchmarks/so3_log_accuracy.py [TRAJ.tum ...]

For each TUM file (e.g. ``out/run-sequence/trajectories/smoothed.tum``: radar z points down, so
absolute radar rotations sit near pi) and for 100 000 random rotations within 1e-12..1e-1 rad of
pi, prints the largest difference of the rotation vectors (up to the axis sign, arbitrary at
exactly pi) and how many rows differ by more than 1e-9 rad.
"""
from __future__ import annotations

import sys
from pathlib import Path

import gtsam
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.geometry import so3_exp, so3_log  # noqa: E402
from hybrid.trajectory import read_tum  # noqa: E402


def report(name: str, R: np.ndarray) -> None:
    ref = np.stack([gtsam.Rot3.Logmap(gtsam.Rot3(r)) for r in R])
    ours = so3_log(R)
    err = np.minimum(np.linalg.norm(ours - ref, axis=1), np.linalg.norm(ours + ref, axis=1))
    near = int((np.pi - np.linalg.norm(ref, axis=1) < 1e-2).sum())
    print(f"{name}: {len(R)} rotations ({near} within 0.01 rad of pi): max |so3_log - Logmap| "
          f"{err.max():.2e} rad, {(err > 1e-9).sum()} above 1e-9 rad")


def main(paths: list[str]) -> None:
    for p in paths:
        report(p, read_tum(p).T_world_sensor[:, :3, :3])
    rng = np.random.default_rng(0)
    axis = rng.normal(size=(100_000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    report("random near pi", so3_exp(axis * (np.pi - 10 ** rng.uniform(-12, -1, (100_000, 1)))))


if __name__ == "__main__":
    main(sys.argv[1:])
