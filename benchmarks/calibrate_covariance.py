"""Calibrate a network's predicted covariance on the validation split.

    python benchmarks/calibrate_covariance.py CKPT --data data/sim --split val --cache C \
        [--write-checkpoint OUT.pt]

Per frame of every validation drive, the error of the network's relative pose against the
ground truth, ``e = pose - target`` in ``[x, y, z, roll, pitch, yaw]`` (radar frame), and its
predicted sigmas. Per axis:

* ``ratio``: how much wider the errors are than the sigmas, robustly (the errors have heavy
  tails): ``sqrt(median(e^2 / sigma^2) / 0.455)``, 0.455 being the median of chi-square(1);
* ``rho``: the lag-1 autocorrelation of the errors (pooled over the drives, each error clipped at
  3 robust sigmas so that a few outliers do not decide it). A sum of n frames
  of an AR(1) error varies ``(1 + rho) / (1 - rho)`` times more than n independent ones, and the
  factor graph sums frames;
* ``scale = ratio * sqrt((1 + rho) / (1 - rho))``: the factor for ``model.covariance_sigma_scale``
  (``--no-inflation``: ``ratio`` alone, for a graph with ``graph.learned_error_correlation``,
  which models the correlation with error states instead).

Prints the table with the per-frame NEES per degree of freedom and the 1σ / 2σ coverage of the
measured axes before and after (after the autocorrelation inflation the per-frame coverage is
above 68 / 95 % on purpose: the frames are not independent). Axes the network does not measure
(the rotation when it is the integrated gyro's) keep 1. ``--write-checkpoint`` stores the factors
in a copy of the checkpoint (its ``metrics["covariance_calibration"]`` notes the fit).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hybrid.data.sequence import BoreasSequence, find_sequences  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.evaluated_model import EvaluatedModel  # noqa: E402

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
CHI2_1_MEDIAN = 0.4549
MAX_RHO = 0.9  # beyond this the inflation says more about a bias than about noise


def frame_errors(model: EvaluatedModel, paths: list[Path], cache: Path | None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per drive: errors (N, 6) and predicted sigmas (N, 6), network order, angles wrapped."""
    out = []
    for p in paths:
        seq = BoreasSequence(p, model.cfg.data)
        rel = model.cached_relative_poses(seq, cache)
        target = np.stack([f.target for f in rel.frames])
        err = np.asarray(rel.pose, dtype=float) - target
        err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        sig = np.sqrt(np.stack([np.diag(c) for c in np.asarray(rel.cov, dtype=float)]))
        ok = np.all(np.isfinite(err), axis=1) & np.all(np.isfinite(sig), axis=1)
        out.append((err[ok], sig[ok]))
    return out


def fit(drives: list[tuple[np.ndarray, np.ndarray]], measured: np.ndarray,
        inflate: bool = True) -> dict[str, np.ndarray]:
    """The per-axis ``ratio``, ``rho`` and ``scale`` of the module docstring."""
    z2 = np.concatenate([(e / s) ** 2 for e, s in drives])
    ratio = np.sqrt(np.median(z2, axis=0) / CHI2_1_MEDIAN)
    rho = np.zeros(6)
    for a in range(6):
        # errors clipped at 3 robust sigmas: a few metre-sized outliers would otherwise decide
        # the products and hide the correlation of the other frames
        clipped = []
        for e, _ in drives:
            if len(e) <= 2:
                continue
            x = e[:, a] - np.median(e[:, a])
            lim = 3.0 * 1.4826 * np.median(np.abs(x))
            x = np.clip(x, -lim, lim) if lim > 0 else x
            clipped.append(x - x.mean())
        pairs = [(x[:-1], x[1:]) for x in clipped]
        num = sum(float(np.dot(u, v)) for u, v in pairs)
        den = sum(float(np.dot(u, u)) for u, _ in pairs)
        rho[a] = num / den if den > 0 else 0.0
    rho = np.clip(rho, 0.0, MAX_RHO)
    inflation = np.sqrt((1 + rho) / (1 - rho)) if inflate else np.ones(6)
    scale = np.where(measured, ratio * inflation, 1.0)
    return {"ratio": ratio, "rho": rho, "scale": scale}


def consistency(drives: list[tuple[np.ndarray, np.ndarray]], scale: np.ndarray,
                measured: np.ndarray) -> dict[str, float]:
    """Per-frame NEES per degree of freedom (mean, median) and coverage over the measured axes."""
    z = np.concatenate([e / (s * scale) for e, s in drives])[:, measured]
    nees = np.sum(z**2, axis=1) / measured.sum()
    return {"nees_mean": float(nees.mean()), "nees_median": float(np.median(nees)),
            "cov_1sigma": float(np.mean(np.abs(z) <= 1)), "cov_2sigma": float(np.mean(np.abs(z) <= 2))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--write-checkpoint", type=Path, default=None, metavar="OUT.pt")
    ap.add_argument("--no-inflation", action="store_true",
                    help="scale = ratio only, for a graph that models the correlation itself "
                         "(graph.learned_error_correlation)")
    args = ap.parse_args()
    try:
        root = args.data / args.split if (args.data / args.split).is_dir() else args.data
        paths = find_sequences(root)
        if not paths:
            raise HybridError(f"{root}: no sequences")
        model = EvaluatedModel(str(args.checkpoint), (), None, "cpu", train_dir=args.data / "train")
        if any(v != 1.0 for v in model.cfg.model.covariance_sigma_scale):
            raise HybridError(f"{args.checkpoint}: already calibrated (model.covariance_sigma_scale = "
                              f"{list(model.cfg.model.covariance_sigma_scale)}); calibrate the uncalibrated one")
        measured = np.array([True] * 6)
        if model.cfg.model.rotation_from_gyro:
            measured[3:] = False
        drives = frame_errors(model, paths, args.cache)
        res = fit(drives, measured, inflate=not args.no_inflation)
        before = consistency(drives, np.ones(6), measured)
        after = consistency(drives, res["scale"], measured)
    except HybridError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    n = sum(len(e) for e, _ in drives)
    print(f"{len(drives)} drives, {n} frames of {root}")
    print("| axis | measured | error / sigma (robust) | lag-1 autocorrelation | scale |")
    print("|---|---|---:|---:|---:|")
    for a, name in enumerate(AXES):
        print(f"| {name} | {'yes' if measured[a] else 'no'} | {res['ratio'][a]:.2f} | {res['rho'][a]:.2f} "
              f"| {res['scale'][a]:.2f} |")
    for label, c in (("before", before), ("after", after)):
        print(f"{label}: per-frame NEES/dof mean {c['nees_mean']:.2f}, median {c['nees_median']:.2f}; "
              f"coverage 1σ {c['cov_1sigma']:.2f}, 2σ {c['cov_2sigma']:.2f}")
    scale = [round(float(v), 3) for v in res["scale"]]
    print(f"model.covariance_sigma_scale={scale}")
    if args.write_checkpoint is not None:
        from tune_graph import write_tuned_checkpoint

        note = f"covariance calibrated on {root} ({len(drives)} drives, {n} frames)"
        write_tuned_checkpoint(args.checkpoint, args.write_checkpoint,
                               [f"model.covariance_sigma_scale={scale}"], note)
        print(f"written: {args.write_checkpoint}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
