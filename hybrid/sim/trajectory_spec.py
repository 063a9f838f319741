"""What ``--trajectory`` names: a piece of a real Boreas drive (``boreas-demo:SEQ:START_M:LENGTH_M``)
or a procedural one (``procedural[:LENGTH_M]``), its :class:`~hybrid.sim.motion.Motion` and the
folder name of the simulated sequence."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from hybrid.errors import SimulationError
from hybrid.sim.motion import Motion


@dataclass(frozen=True)
class TrajectorySpec:
    """``boreas-demo:SEQ:START_M:LENGTH_M`` or ``procedural[:LENGTH_M]``."""

    kind: str  # "boreas-demo" | "procedural"
    length_m: float
    seq: str = ""
    start_m: float = 0.0

    def __str__(self) -> str:
        if self.kind == "procedural":
            return f"procedural:{self.length_m:g}"
        return f"boreas-demo:{self.seq}:{self.start_m:g}:{self.length_m:g}"

    @property
    def tag(self) -> str:
        """Short file-name-safe form, e.g. ``proc1000`` or ``demo20210805-500-1000``."""
        if self.kind == "procedural":
            return f"proc{self.length_m:g}"
        date = re.sub(r"[^0-9]", "", self.seq)[:8]
        return f"demo{date}-{self.start_m:g}-{self.length_m:g}"


DEFAULT_PROCEDURAL_M = 1000.0


def parse_trajectory_spec(spec: str) -> TrajectorySpec:
    """Parse a trajectory spec string.

    Raises:
        SimulationError: unknown kind, wrong number of fields, non-numeric or non-positive lengths.
    """
    valid = "boreas-demo:SEQ:START_M:LENGTH_M or procedural[:LENGTH_M]"
    parts = str(spec).strip().split(":")
    try:
        if parts[0] == "procedural" and len(parts) in (1, 2):
            length = float(parts[1]) if len(parts) == 2 else DEFAULT_PROCEDURAL_M
            if not length > 0:
                raise ValueError("length")
            return TrajectorySpec("procedural", length)
        if parts[0] == "boreas-demo" and len(parts) == 4:
            start, length = float(parts[2]), float(parts[3])
            if not (start >= 0 and length > 0):
                raise ValueError("range")
            return TrajectorySpec("boreas-demo", length, parts[1], start)
    except ValueError as err:
        raise SimulationError(f"trajectory spec {spec!r}: lengths must be numbers, START_M >= 0 "
                              f"and LENGTH_M > 0 [m]; expected {valid}") from err
    raise SimulationError(f"trajectory spec {spec!r}: expected {valid}")


def make_motion(spec: TrajectorySpec | str, seed: int, demo_root: str | Path | None = None) -> Motion:
    """The :class:`Motion` of a trajectory spec (procedural drives depend on ``seed``)."""
    spec = parse_trajectory_spec(spec) if isinstance(spec, str) else spec
    if spec.kind == "procedural":
        return Motion.procedural(seed, spec.length_m)
    return Motion.from_boreas_demo(spec.seq, spec.start_m, spec.length_m, demo_root)


def sequence_name(spec: TrajectorySpec | str, weather: str, seed: int) -> str:
    """Folder name ``boreas-sim-<weather>-<trajectory tag>-s<seed>``."""
    spec = parse_trajectory_spec(spec) if isinstance(spec, str) else spec
    return f"boreas-sim-{weather}-{spec.tag}-s{int(seed)}"
