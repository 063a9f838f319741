"""A pose-prior model made from a trained checkpoint without training: what the prior alone gives.

    python benchmarks/untrained_prior.py CHECKPOINT --prior imu --out runs/prior-imu.pt \
        [--sequence data/sim/train/SEQ] [--set model.radar_max_range_m=68]

The new model (``model.pose_prior`` = ``--prior``) takes every weight and buffer of CHECKPOINT
whose name and shape it shares (encoders, temporal model, the heads' normalisation ...); the
pose head is a residual head whose last layer is zero, so its pose is exactly the prior: the
integrated gyro's rotation and, for ``imu``, the training mean's translation, for
``imu_radar`` the translation of the radar inliers at the gyro's yaw (``network.inliers``,
untrained: the kernel around the consensus of the matches). Evaluate the written file with
``hybrid evaluate --open-loop-only``. ``--sequence`` sets the stored ``R_pose_body`` from that
drive's calibration (every caller in the project passes its own; the buffer serves others).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.config import config_from_dict, config_to_dict  # noqa: E402
from hybrid.configio import merge, parse_overrides  # noqa: E402
from hybrid.data.dataset import pose_body_rotation  # noqa: E402
from hybrid.data.sequence import BoreasSequence  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.checkpoint import load_checkpoint, save_checkpoint  # noqa: E402
from network.raci_net import RaciNet  # noqa: E402


def make_prior_model(checkpoint: Path, prior: str, overrides: list[str], sequence: Path | None
                     ) -> tuple[RaciNet, object, list[str], object]:
    ckpt = load_checkpoint(checkpoint, map_location="cpu")
    raw = merge(config_to_dict(ckpt.config), {"model": {"pose_prior": prior}})
    cfg = config_from_dict(merge(raw, parse_overrides(overrides)))
    torch.manual_seed(0)
    model = RaciNet(cfg.model)
    own = model.state_dict()
    shared = {k: v for k, v in ckpt.model_state.items() if k in own and tuple(v.shape) == tuple(own[k].shape)}
    fresh = sorted(k for k in own if k not in shared and k != "R_pose_body")
    model.load_state_dict({**own, **shared}, strict=True)
    if sequence is not None:
        model.set_pose_frame_rotation(torch.from_numpy(pose_body_rotation(BoreasSequence(sequence, cfg.data),
                                                                          cfg.data)))
    torch.nn.init.zeros_(model.pose_head.mlp[-1].weight)
    torch.nn.init.zeros_(model.pose_head.mlp[-1].bias)
    return model, cfg, fresh, ckpt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--prior", choices=["imu", "imu_radar"], required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--sequence", type=Path, default=None, help="a drive whose calibration gives R_pose_body")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    try:
        model, cfg, fresh, ckpt = make_prior_model(args.checkpoint, args.prior, args.overrides, args.sequence)
    except (HybridError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    save_checkpoint(args.out, config=cfg, model_state=model.state_dict(), epoch=0,
                    loss_weights=ckpt.loss_weights,
                    metrics={"untrained_prior": {"from": str(args.checkpoint), "prior": args.prior}})
    print(f"wrote {args.out}: pose_prior={args.prior}; not from {args.checkpoint.name} (new or other shape): "
          f"{', '.join(sorted({k.rsplit('.', 1)[0] for k in fresh})) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
