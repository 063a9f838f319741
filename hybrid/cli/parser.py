"""The ``hybrid`` argument parser: one function per subcommand, each with its help text."""
from __future__ import annotations

import argparse
from pathlib import Path

from hybrid import __version__
from hybrid.cli import commands
from hybrid.cli.args import (CliParser, add_config_args, add_initial_pose_arg, add_layout_arg, device,
                             non_negative_int, positive_int, strength)


def build_parser() -> argparse.ArgumentParser:
    """The ``hybrid`` parser: global flags, then one subparser per command."""
    parser = CliParser(
        prog="hybrid",
        description="RaCI-Net + GTSAM radar/camera/IMU odometry for adverse weather "
                    "(Boreas layout).",
    )
    parser.add_argument("--version", action="version", version=f"raci-hybrid {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_inspect(sub)
    _add_metrics(sub)
    _add_simulate(sub)
    _add_train(sub)
    _add_run_sequence(sub)
    _add_export_bag(sub)
    _add_evaluate(sub)
    return parser


def _add_inspect(sub) -> None:
    p = sub.add_parser("inspect", help="counts, rates, gaps and weather of a sequence; layout, "
                                       "bins and rate of a real radar recording",
                       description="Summarise a Boreas-layout sequence: counts and rates per "
                                   "sensor, duration, path length, gaps and weather. Any other "
                                   "folder is read as a real radar recording (Boreas, Oxford, "
                                   "MulRan or RADIATE layout, detected): layout, bins, bin size, "
                                   "scan count, rate, duration.")
    p.add_argument("sequence", type=Path, help="sequence folder (boreas-YYYY-MM-DD-HH-MM) or "
                                               "radar recording folder")
    add_layout_arg(p, "read DIR as this radar layout (only where detection cannot decide)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_inspect)


def _add_metrics(sub) -> None:
    p = sub.add_parser("metrics", help="KITTI drift of a trajectory file on a Boreas protocol",
                       description="KITTI drift (as pyboreas computes it) of a trajectory file "
                                   "(Boreas odometry: µs stamp + 12 pose entries per line; or "
                                   ".tum) against a sequence's ground truth, under the devkit's "
                                   "2d (radar frame, radar stamps) or 3d (Applanix frame, lidar "
                                   "stamps) protocol. The file's frame comes from its '# frame:' "
                                   "header or its _<frame>.txt name, or --frame.")
    p.add_argument("prediction", type=Path, help="trajectory file (.txt Boreas odometry or .tum)")
    p.add_argument("sequence_dir", type=Path, help="sequence folder with applanix/ and calib/")
    p.add_argument("--protocol", choices=("2d", "3d"), default=None,
                   help="2d: radar frame (flattened), segments every 4 frames; 3d: Applanix "
                        "frame, every 10 (default: the protocol of the file's frame)")
    p.add_argument("--frame", choices=("radar", "applanix", "lidar", "camera"), default=None,
                   help="frame of a file that does not declare one")
    p.add_argument("--dim", type=int, choices=(2, 3), default=None,
                   help="the devkit's name for --protocol: 2 = 2d, 3 = 3d")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=commands.cmd_metrics)


def _add_simulate(sub) -> None:
    from hybrid.sim.sensor_config import RADAR_PRESETS

    p = sub.add_parser("simulate", help="simulate Boreas-format sequences with weather",
                       description="Simulate one Boreas-format sequence (radar, camera, IMU, "
                                   "GNSS, ground truth) from a real Boreas trajectory piece or a "
                                   "procedural route, or a whole dataset from a recipe.")
    p.add_argument("--out", type=Path, required=True,
                   help="output folder (one sequence folder, or the dataset root with --recipe)")
    p.add_argument("--trajectory", default="procedural",
                   help="boreas-demo:SEQ:START_M:LENGTH_M (real Boreas motion, e.g. "
                        "boreas-demo:boreas-2021-08-05-13-34:500:1000) or procedural[:LENGTH_M]")
    p.add_argument("--weather", default="sunny",
                   help="sunny, overcast, cloudy, snow, rain, night, glare or fog")
    p.add_argument("--strength", type=strength, default=1.0,
                   help="weather strength, 0 (none) .. 1 (default) .. 2 (extreme)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="random seed >= 0 (same seed -> same bytes)")
    p.add_argument("--recipe", type=Path, default=None,
                   help="dataset recipe YAML (configs/sim/NAME.yaml): train/val/test splits")
    p.add_argument("--workers", type=positive_int, default=2, help="parallel processes for --recipe")
    p.add_argument("--radar", default="cpu", choices=sorted(RADAR_PRESETS),
                   help="radar geometry: cpu (default, 272 bins of 0.25 m) or navtech (the real "
                        "Boreas Navtech, 3360 bins of 0.0596 m, as the Boreas devkit reads it); "
                        "--set sim.radar.* still overrides")
    p.add_argument("--preview", action="store_true",
                   help="also write preview.png: a contact sheet of radar and camera frames")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault, e.g. camera_blackout:START_S:END_S, radar_drop:N, "
                        "imu_gap:START_S:END_S, jitter:SIGMA_US, corrupt:radar (repeatable)")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_simulate)


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train RaCI-Net on simulated or Boreas sequences",
                       description="Train RaCI-Net (Adam, weighted MSE then Gaussian NLL) with "
                                   "validation by the KITTI metric every epoch. Works under "
                                   "torchrun for distributed (DDP) training.")
    p.add_argument("--data", type=Path, required=True,
                   help="dataset root with train/ and val/ folders of sequences")
    p.add_argument("--out", type=Path, required=True, help="run folder for checkpoints and logs")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--overwrite", action="store_true",
                   help="start again in a run folder that holds an earlier run (its last.pt, "
                        "best.pt and history.json are deleted); without it or --resume a "
                        "non-empty OUT is refused")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_train)


def _add_run_sequence(sub) -> None:
    p = sub.add_parser("run-sequence", help="front end + factor graph on one sequence; "
                                            "open-loop vs smoothed metrics and plots",
                       description="Run a front end (RaCI-Net, radar ICP, KISS-ICP or the "
                                   "correlation prior) over a sequence, compose the open-loop "
                                   "trajectory, smooth it with IMU preintegration (and GNSS), "
                                   "evaluate both with the KITTI metrics, write trajectories, "
                                   "metrics.json and plots. Without SEQUENCE, simulates a short "
                                   "seeded default sequence and uses the shipped checkpoint. "
                                   "A real-radar folder (Oxford, MulRan, RADIATE, Boreas scans; "
                                   "see 'hybrid inspect') is a radar-only run: the radar's own "
                                   "yaw and correlation per pair, between factors only, poses in "
                                   "the radar frame.")
    p.add_argument("sequence", type=Path, nargs="?", default=None,
                   help="sequence folder, real-radar folder or ROS bag (.bag, ROS 2 folder/.db3/"
                        ".mcap; topics from --set ros.*) (default: simulate the embedded default "
                        "sequence)")
    p.add_argument("--calib", type=Path, default=None,
                   help="Boreas calib/ folder for a bag that carries no calibration")
    add_layout_arg(p, "read SEQUENCE as this real-radar layout (radar-only run; detected for a "
                      "folder that is neither a Boreas sequence nor a bag)")
    p.add_argument("--odometry-bag", type=Path, default=None, metavar="BAG",
                   help="also write the smoothed poses as nav_msgs/Odometry (covariance in ROS "
                        "order x y z rx ry rz) to BAG (.bag: ROS 1, else a ROS 2 folder)")
    p.add_argument("--front-end", dest="front_end", default=None, metavar="NAME|CKPT",
                   help="what turns each radar frame into a relative pose: radar-icp, kiss-icp "
                        "('kiss' extra), correlation, or a RaCI-Net checkpoint (default: the "
                        "shipped checkpoint)")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="a RaCI-Net checkpoint (the same as --front-end CKPT)")
    p.add_argument("--out", type=Path, default=Path("out/run-sequence"), help="output folder")
    p.add_argument("--mode", choices=("batch", "incremental"), default="batch",
                   help="batch Levenberg-Marquardt or incremental ISAM2 smoothing")
    p.add_argument("--gnss", action="store_true",
                   help="add GNSS factors (applanix/gnss.csv, or derived from ground truth)")
    p.add_argument("--device", type=device, default=None,
                   help="torch device: auto, cpu, cuda or cuda:N (default: cuda if available)")
    add_initial_pose_arg(p)
    p.add_argument("--json", action="store_true", help="print metrics.json instead of the table")
    p.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                   help="also write a Rerun recording (radar with matches, camera, trajectories, "
                        "covariance ellipsoids over time; needs the 'viewer' extra)")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_run_sequence)


def _add_export_bag(sub) -> None:
    p = sub.add_parser("export-bag", help="write a Boreas-layout sequence as a ROS bag",
                       description="Write a sequence as a ROS bag: radar as sensor_msgs/Image "
                                   "(Boreas polar rows), camera Image (or CompressedImage), "
                                   "sensor_msgs/Imu, NavSatFix, and the ground-truth, calibration "
                                   "and metadata files as std_msgs/String. OUT.bag: ROS 1; "
                                   "otherwise a ROS 2 bag folder.")
    p.add_argument("sequence", type=Path, help="sequence folder")
    p.add_argument("out", type=Path, help="OUT.bag (ROS 1) or a new ROS 2 bag folder")
    p.add_argument("--storage", choices=("sqlite3", "mcap"), default=None,
                   help="ROS 2 storage (default: mcap if OUT ends in .mcap, else sqlite3)")
    p.add_argument("--compressed", action="store_true",
                   help="camera as CompressedImage (the PNG files) instead of rgb8 Image")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_export_bag)


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="the paper's tables for many sequences and models",
                       description="Evaluate one or more checkpoints on a folder of sequences: "
                                   "per segment length and per weather, open-loop vs smoothed "
                                   "(vs smoothed+GNSS), as Markdown and CSV.")
    p.add_argument("--checkpoint", type=Path, nargs="+", required=True, help="checkpoints")
    p.add_argument("--data", type=Path, required=True, help="dataset root or folder of sequences")
    p.add_argument("--split", default="test", help="split folder under --data (if present)")
    p.add_argument("--out", type=Path, required=True, help="output folder for tables")
    p.add_argument("--no-gnss", action="store_true", help="skip the smoothed+GNSS trajectory")
    p.add_argument("--no-plots", action="store_true", help="skip the per-sequence plots")
    add_initial_pose_arg(p)
    p.add_argument("--open-loop-only", action="store_true",
                   help="no factor graph: only the open-loop trajectory and the per-frame "
                        "covariance consistency (screening networks in a fraction of the time)")
    p.add_argument("--mode", choices=("batch", "incremental"), default="batch",
                   help="batch Levenberg-Marquardt or incremental ISAM2 smoothing")
    p.add_argument("--cache", type=Path, default=None, metavar="DIR",
                   help="keep each model's relative poses per sequence in DIR and reuse them "
                        "while network weights, data/model settings and frames match (sweep graph "
                        "settings with --set graph.* without rerunning the network)")
    add_config_args(p)
    p.set_defaults(func=commands.cmd_evaluate)
