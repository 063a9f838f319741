"""The subcommands: each unpacks its parsed arguments into one library call (imported when the
command runs, so ``hybrid --help`` stays fast)."""
from __future__ import annotations

import argparse

from hybrid.cli.args import load_cfg, print_json


def cmd_inspect(args: argparse.Namespace) -> int:
    from hybrid.inspect import (format_inspect, format_radar_folder, inspect_radar_folder,
                                inspect_sequence, is_boreas_sequence)

    data_cfg = load_cfg(args).data  # --config / --set are checked on every path
    if args.layout is None and is_boreas_sequence(args.sequence):
        report, fmt = inspect_sequence(args.sequence, data_cfg), format_inspect
    else:  # a real-radar recording of any layout (hybrid/data/layouts)
        report, fmt = inspect_radar_folder(args.sequence, args.layout), format_radar_folder
    if args.json:
        print_json(report)
    else:
        print(fmt(report))
    return 0


def cmd_metrics(args: argparse.Namespace) -> int:
    from hybrid.metrics import evaluate_prediction_file
    from hybrid.report import format_protocol_result

    protocol = args.protocol or (f"{args.dim}d" if args.dim else None)
    result = evaluate_prediction_file(args.prediction, args.sequence_dir, protocol, args.frame)
    if args.json:
        print_json(result.to_dict())
    else:
        print(format_protocol_result(result, args.prediction))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from hybrid.sim.cli_entry import run_simulate
    from hybrid.sim.sensor_config import radar_preset_overrides

    run_simulate(
        cfg=load_cfg(args, radar_preset_overrides(args.radar)).sim,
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

    train(load_cfg(args), data_dir=args.data, out_dir=args.out, resume=args.resume,
          overwrite=args.overwrite)
    return 0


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
        layout=args.layout,
    )
    if args.json:
        print_json(summary.metrics)
    else:
        print(summary.table)
    return 0


def cmd_export_bag(args: argparse.Namespace) -> int:
    from hybrid.ros.bag import export_bag

    cfg = load_cfg(args)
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
