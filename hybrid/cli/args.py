"""What the subcommands share: the parser class (one-line usage errors), the argument types that
check values (exit 2, one line), ``--config`` / ``--set`` and ``--initial-pose``, loading the
config they name, and JSON output."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


class CliParser(argparse.ArgumentParser):
    """argparse with one-line usage errors (no usage dump), exit code 2 as usual."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def strength(text: str) -> float:
    from hybrid.constants import SIM_MAX_STRENGTH

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= SIM_MAX_STRENGTH:  # also rejects nan
        raise argparse.ArgumentTypeError(f"expected a strength in [0, {SIM_MAX_STRENGTH:g}], got {text}")
    return value


def device(text: str) -> str:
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


def add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None,
                   help="YAML config (default: configs/default.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set train.epochs=3 (repeatable)")


def load_cfg(args: argparse.Namespace, base_overrides: list[str] | None = None):
    from hybrid.config import load_config

    return load_config(args.config, (base_overrides or []) + args.overrides)


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2, sort_keys=False))


def add_initial_pose_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--initial-pose", default=None, metavar="POSE",
                   help="first body (Applanix) pose: 'identity' (default; the GNSS run: 'gnss'), "
                        "'gnss' (first GNSS fix, heading along the track), or 12 numbers "
                        "'r11,r12,r13,x,r21,...,z' (rows 1-3 of T_world_applanix, as a Boreas "
                        "odometry line without its stamp)")


# The real-radar layouts by name (hybrid.data.layouts.LAYOUTS, not imported here: the parser
# stays light; tests/data/test_layouts.py holds the two equal).
LAYOUT_CHOICES = ("boreas", "oxford", "mulran", "radiate")


def add_layout_arg(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("--layout", choices=LAYOUT_CHOICES, default=None, help=help_text)
