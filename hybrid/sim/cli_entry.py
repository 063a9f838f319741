"""The one library call behind ``hybrid simulate`` (the CLI module only parses arguments).

* without ``--recipe``: :func:`hybrid.sim.writer.simulate_sequence` into ``OUT/<sequence name>``;
* with ``--recipe``: :func:`hybrid.sim.recipe.simulate_recipe` into ``OUT/<split>/<name>``;
* ``--preview``: ``OUT/preview.png``, a contact sheet (``hybrid.sim.preview.write_contact_sheet``)
  of the sequences just written, read back through the reader.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from hybrid.data.config import DataConfig
from hybrid.sim.config import SimConfig
from hybrid.sim.faults import parse_fault_specs

PREVIEW_FILE = "preview.png"


def run_simulate(cfg: SimConfig, out_dir: str | Path, trajectory: str = "procedural",
                 weather: str = "sunny", strength: float | None = None, seed: int | None = None,
                 recipe: str | Path | None = None, workers: int = 2, preview: bool = False,
                 faults: tuple[str, ...] = (), data_cfg: DataConfig | None = None) -> list[Path]:
    """Simulate one sequence or a recipe; returns the sequence folders written.

    ``strength``/``seed`` default to ``cfg.strength``/``cfg.seed``; ``faults`` are CLI specs
    added to ``cfg.faults`` (see :func:`hybrid.sim.faults.parse_fault_specs`). With a recipe,
    ``workers`` processes each simulate one sequence; otherwise they render one sequence.

    Raises:
        SimulationError / ConfigError: bad spec, weather, fault, recipe or existing target.
    """
    out_dir = Path(out_dir)
    if recipe is not None:
        from hybrid.sim.recipe import simulate_recipe

        splits = simulate_recipe(recipe, out_dir, workers=workers, base_cfg=cfg)
        paths = [p for split in splits.values() for p in split]
    else:
        from hybrid.sim.writer import simulate_sequence

        fault_cfg = parse_fault_specs(tuple(faults), cfg.faults)
        cfg = dataclasses.replace(cfg, workers=max(int(workers), 1))
        paths = [simulate_sequence(out_dir, trajectory, weather, cfg.seed if seed is None else seed,
                                   cfg, faults=fault_cfg, strength=strength)]
    if preview:
        from hybrid.sim.preview import write_contact_sheet

        write_contact_sheet(paths, out_dir / PREVIEW_FILE, data_cfg or DataConfig())
    return paths
