"""The ``hybrid`` command line: argparse only, one library call per subcommand.

Project errors (:class:`hybrid.errors.HybridError`) and file-system errors (``OSError``: a full
disk, no permission) become one line on stderr and exit code 2; anything else is a bug and
keeps its traceback. Argument values are checked by argparse types (exit 2, one line).
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import warnings
from pathlib import Path

from hybrid import __version__
from hybrid.errors import HybridError

log = logging.getLogger("hybrid")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (no usage dump), exit code 2 as usual."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def _strength(text: str) -> float:
    from hybrid.constants import SIM_MAX_STRENGTH

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= SIM_MAX_STRENGTH:  # also rejects nan
        raise argparse.ArgumentTypeError(f"expected a strength in [0, {SIM_MAX_STRENGTH:g}], got {text}")
    return value


def _device(text: str) -> str:
    """A torch device this build can use: ``auto``, ``cpu``, ``cuda`` or ``cuda:N``."""
    if text == "auto":
        return text
    import torch

    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError):
        raise argparse.ArgumentTypeError(f"{text!r} is not a device; expected auto, cpu, cuda or "
                                         "cuda:N") from None
    if dev.type not in ("cpu", "cuda"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected auto, cpu, cuda or cuda:N")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = "this torch build has no CUDA" if torch.version.cuda is None else "no GPU is visible"
            raise argparse.ArgumentTypeError(f"{text!r}: {why}; use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise argparse.ArgumentTypeError(f"{text!r}: only {torch.cuda.device_count()} GPU(s) visible")
    return text


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None,
                   help="YAML config (default: configs/default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set train.epochs=3 (repeatable)")


def _load_cfg(args: argparse.Namespace, base_overrides: list[str] | None = None):
    from hybrid.config import load_config

    return load_config(args.config, (base_overrides or []) + args.overrides)


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=2, sort_keys=False))


# --- subcommands: each unpacks its arguments into one library call ---------------------------

def cmd_inspect(args: argparse.Namespace) -> int:
    from hybrid.inspect import (format_inspect, format_radar_folder, inspect_radar_folder,
                                inspect_sequence, is_boreas_sequence)

    data_cfg = _load_cfg(args).data  # --config / --set are checked on every path
    if args.layout is None and is_boreas_sequence(args.sequence):
        report, fmt = inspect_sequence(args.sequence, data_cfg), format_inspect
    else:  # a real-radar recording of any layout (hybrid/data/layouts)
        report, fmt = inspect_radar_folder(args.sequence, args.layout), format_radar_folder
    if args.json:
        _print_json(report)
    else:
        print(fmt(report))
    return 0


def cmd_metrics(args: argparse.Namespace) -> int:
    from hybrid.metrics import evaluate_prediction_file
    from hybrid.report import format_protocol_result

    protocol = args.protocol or (f"{args.dim}d" if args.dim else None)
    result = evaluate_prediction_file(args.prediction, args.sequence_dir, protocol, args.frame)
    if args.json:
        _print_json(result.to_dict())
    else:
        print(format_protocol_result(result, args.prediction))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from hybrid.sim.cli_entry import run_simulate
    from hybrid.sim.sensor_config import radar_preset_overrides

    run_simulate(
        cfg=_load_cfg(args, radar_preset_overrides(args.radar)).sim,
        out_dir=args.out,
        trajectory=args.trajectory,
        weather=args.weather,
        strength=args.strength,
        seed=args.seed,
        recipe=args.recipe,
        workers=args.workers,
        preview=args.preview,
        faults=tuple(args.fault),
    )
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from hybrid.train.trainer import train

    train(_load_cfg(args), data_dir=args.data, out_dir=args.out, resume=args.resume,
          overwrite=args.overwrite)
    return 0


def _add_initial_pose_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--initial-pose", default=None, metavar="POSE",
                   help="first body (Applanix) pose: 'identity' (default; the GNSS run: 'gnss'), "
                        "'gnss' (first GNSS fix, heading along the track), or 12 numbers "
                        "'r11,r12,r13,x,r21,...,z' (rows 1-3 of T_world_applanix, as a Boreas "
                        "odometry line without its stamp)")


def cmd_run_sequence(args: argparse.Namespace) -> int:
    from hybrid.pipeline.run_sequence import run_sequence

    summary = run_sequence(
        sequence=args.sequence,
        checkpoint=args.checkpoint,
        front_end=args.front_end,
        out_dir=args.out,
        mode=args.mode,
        use_gnss=args.gnss,
        overrides=tuple(args.overrides),
        config_path=args.config,
        device=args.device,
        initial_pose=args.initial_pose,
        rerun_path=args.rerun,
        calib_dir=args.calib,
        odometry_bag=args.odometry_bag,
    )
    if args.json:
        _print_json(summary.metrics)
    else:
        print(summary.table)
    return 0


def cmd_export_bag(args: argparse.Namespace) -> int:
    from hybrid.ros.bag import export_bag

    cfg = _load_cfg(args)
    ros = cfg.ros
    if args.compressed:
        from dataclasses import replace

        ros = replace(ros, camera_compressed=True)
    out = export_bag(args.sequence, args.out, ros, cfg.data, storage=args.storage)
    print(out)
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from hybrid.pipeline.evaluate import evaluate

    tables = evaluate(
        checkpoints=args.checkpoint,
        data_dir=args.data,
        out_dir=args.out,
        split=args.split,
        use_gnss=not args.no_gnss,
        overrides=tuple(args.overrides),
        config_path=args.config,
        plots=not args.no_plots,
        cache_dir=args.cache,
        mode=args.mode,
        open_loop_only=args.open_loop_only,
        initial_pose=args.initial_pose,
    )
    print(tables)
    return 0


# --- parser ------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    from hybrid.sim.sensor_config import RADAR_PRESETS

    parser = _Parser(
        prog="hybrid",
        description="RaCI-Net + GTSAM radar/camera/IMU odometry for adverse weather "
                    "(Boreas layout).",
    )
    parser.add_argument("--version", action="version", version=f"raci-hybrid {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("inspect", help="counts, rates, gaps and weather of a sequence; layout, "
                                       "bins and rate of a real radar recording",
                       description="Summarise a Boreas-layout sequence: counts and rates per "
                                   "sensor, duration, path length, gaps and weather. Any other "
                                   "folder is read as a real radar recording (Boreas, Oxford, "
                                   "MulRan or RADIATE layout, detected): layout, bins, bin size, "
                                   "scan count, rate, duration.")
    p.add_argument("sequence", type=Path, help="sequence folder (boreas-YYYY-MM-DD-HH-MM) or "
                                               "radar recording folder")
    p.add_argument("--layout", choices=("boreas", "oxford", "mulran", "radiate"), default=None,
                   help="read DIR as this radar layout (only where detection cannot decide)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    _add_config_args(p)
    p.set_defaults(func=cmd_inspect)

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
    p.set_defaults(func=cmd_metrics)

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
    p.add_argument("--strength", type=_strength, default=1.0,
                   help="weather strength, 0 (none) .. 1 (default) .. 2 (extreme)")
    p.add_argument("--seed", type=_non_negative_int, default=0,
                   help="random seed >= 0 (same seed -> same bytes)")
    p.add_argument("--recipe", type=Path, default=None,
                   help="dataset recipe YAML (configs/sim/NAME.yaml): train/val/test splits")
    p.add_argument("--workers", type=_positive_int, default=2, help="parallel processes for --recipe")
    p.add_argument("--radar", default="cpu", choices=sorted(RADAR_PRESETS),
                   help="radar geometry: cpu (default, 272 bins of 0.25 m) or navtech (the real "
                        "Boreas Navtech, 3360 bins of 0.0596 m, as the Boreas devkit reads it); "
                        "--set sim.radar.* still overrides")
    p.add_argument("--preview", action="store_true",
                   help="also write preview.png: a contact sheet of radar and camera frames")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault, e.g. camera_blackout:START_S:END_S, radar_drop:N, "
                        "imu_gap:START_S:END_S, jitter:SIGMA_US, corrupt:radar (repeatable)")
    _add_config_args(p)
    p.set_defaults(func=cmd_simulate)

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
    _add_config_args(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("run-sequence", help="front end + factor graph on one sequence; "
                                            "open-loop vs smoothed metrics and plots",
                       description="Run a front end (RaCI-Net, radar ICP, KISS-ICP or the "
                                   "correlation prior) over a sequence, compose the open-loop "
                                   "trajectory, smooth it with IMU preintegration (and GNSS), "
                                   "evaluate both with the KITTI metrics, write trajectories, "
                                   "metrics.json and plots. Without SEQUENCE, simulates a short "
                                   "seeded default sequence and uses the shipped checkpoint.")
    p.add_argument("sequence", type=Path, nargs="?", default=None,
                   help="sequence folder or ROS bag (.bag, ROS 2 folder/.db3/.mcap; topics from "
                        "--set ros.*) (default: simulate the embedded default sequence)")
    p.add_argument("--calib", type=Path, default=None,
                   help="Boreas calib/ folder for a bag that carries no calibration")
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
    p.add_argument("--device", type=_device, default=None,
                   help="torch device: auto, cpu, cuda or cuda:N (default: cuda if available)")
    _add_initial_pose_arg(p)
    p.add_argument("--json", action="store_true", help="print metrics.json instead of the table")
    p.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                   help="also write a Rerun recording (radar with matches, camera, trajectories, "
                        "covariance ellipsoids over time; needs the 'viewer' extra)")
    _add_config_args(p)
    p.set_defaults(func=cmd_run_sequence)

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
    _add_config_args(p)
    p.set_defaults(func=cmd_export_bag)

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
    _add_initial_pose_arg(p)
    p.add_argument("--open-loop-only", action="store_true",
                   help="no factor graph: only the open-loop trajectory and the per-frame "
                        "covariance consistency (screening networks in a fraction of the time)")
    p.add_argument("--mode", choices=("batch", "incremental"), default="batch",
                   help="batch Levenberg-Marquardt or incremental ISAM2 smoothing")
    p.add_argument("--cache", type=Path, default=None, metavar="DIR",
                   help="keep each model's relative poses per sequence in DIR and reuse them "
                        "while network weights, data/model settings and frames match (sweep graph "
                        "settings with --set graph.* without rerunning the network)")
    _add_config_args(p)
    p.set_defaults(func=cmd_evaluate)
    return parser


class _OncePerCause(logging.Filter):
    """Let each warning text through once; count the repeats (:meth:`summary`).

    The smoothed and the smoothed + GNSS trajectories, or a reader and the dataset that wraps
    it, report the same cause; a Python ``warnings`` warning (``py.warnings``) is compared by its
    message text, so a logged warning and the same text as a warning count as one cause.
    """

    def __init__(self) -> None:
        super().__init__()
        self.repeats: dict[str, int] = {}

    @staticmethod
    def _cause(record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.name == "py.warnings":  # "file:line: Category: message\n  source line"
            text = text.splitlines()[0].split("Warning: ", 1)[-1]
        return text

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or record.levelno >= logging.ERROR:
            return True
        if hasattr(record, "once_shown"):  # the same record at a second handler
            return record.once_shown
        cause = self._cause(record)
        record.once_shown = cause not in self.repeats
        if record.once_shown:
            self.repeats[cause] = 0
        else:
            self.repeats[cause] += 1
        return record.once_shown

    def summary(self) -> str | None:
        n = sum(self.repeats.values())
        if not n:
            return None
        return f"{n} repeated warning(s) of {sum(1 for v in self.repeats.values() if v)} cause(s) not shown again"


def _one_line(text: str) -> str:
    """A message on one line (a wrapped library message keeps its parts, joined by ' | ')."""
    return " | ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.captureWarnings(True)
    once = _OncePerCause()
    for handler in logging.getLogger().handlers:
        handler.addFilter(once)
    try:
        # Every warning reaches the once-per-cause filter (Python's own registry would drop the
        # repeats before they are counted, and keep state between in-process runs).
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            rc = args.func(args)
        if once.summary():
            log.info("%s", once.summary())
        return rc
    except HybridError as err:
        print(f"hybrid {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return 2
    except OSError as err:  # the file system's answer (full disk, permissions): not a bug
        where = f": {err.filename}" if err.filename else ""
        print(f"hybrid {args.command}: error: {err.strerror or err}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hybrid {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        for handler in logging.getLogger().handlers:
            handler.removeFilter(once)


if __name__ == "__main__":
    sys.exit(main())
