"""Simulate a whole dataset from a recipe YAML: train/val/test splits across weathers and pieces.

Recipe format (``configs/sim/*.yaml``)::

    sim:                      # optional SimConfig overrides applied to every sequence
      camera: {width: 160, height: 128}
    splits:
      train:
        - trajectory: procedural:800      # or boreas-demo:SEQ:START_M:LENGTH_M
          weathers: [sunny, snow]         # one sequence per weather ...
          seed: 10                        # ... with seeds 10, 11, ...
          same_seed: false                # optional; true: every weather uses seed 10 (the
                                          # same route and world, only the weather differs)
          strength: 1.0                   # optional (default: sim.strength)
          faults: []                      # optional CLI-style fault specs
      val: [...]
      test: [...]

Output: ``<out_dir>/<split>/<sequence>/`` (each written by
:func:`hybrid.sim.writer.simulate_sequence`) and ``<out_dir>/dataset.yaml`` listing them.
Sequences are generated in parallel processes (one sequence per process, ``workers`` at once).
"""
from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from hybrid.config_files import resolve_config_file
from hybrid.configio import build_dataclass, merge, read_yaml, to_dict
from hybrid.constants import WEATHERS
from hybrid.data.fileio import write_text_atomic
from hybrid.errors import ConfigError, SimulationError
from hybrid.sim.config import SimConfig
from hybrid.sim.faults import parse_fault_specs
from hybrid.sim.trajectory_spec import parse_trajectory_spec, sequence_name
from hybrid.sim.writer import simulate_sequence

DATASET_FILE = "dataset.yaml"
_SPLIT_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_-")


@dataclass(frozen=True)
class RecipeEntry:
    """One line of a split: a trajectory piece simulated in one or more weathers."""

    trajectory: str
    weathers: tuple[str, ...]
    seed: int
    strength: float | None = None
    faults: tuple[str, ...] = ()
    same_seed: bool = False


@dataclass(frozen=True)
class SequenceJob:
    """One sequence to simulate (what a worker process receives)."""

    split: str
    trajectory: str
    weather: str
    seed: int
    strength: float
    faults: tuple[str, ...]

    @property
    def name(self) -> str:
        return sequence_name(self.trajectory, self.weather, self.seed)


@dataclass(frozen=True)
class Recipe:
    sim: SimConfig
    jobs: tuple[SequenceJob, ...]


def load_recipe(path: str | Path, base_cfg: SimConfig | None = None) -> Recipe:
    """Read and validate a recipe; every sequence's spec, weather and faults are checked here.

    Raises:
        ConfigError: unknown keys or wrong types (naming ``<file>:splits.<split>[i]``), no splits.
        SimulationError: bad trajectory spec, unknown weather, bad fault spec, duplicate sequence.
    """
    path = resolve_config_file(path, under="sim")
    raw = read_yaml(path)
    unknown = sorted(set(raw) - {"sim", "splits"})
    if unknown:
        raise ConfigError(f"{path}: unknown recipe key(s) {unknown}; a recipe has: sim, splits")
    base = to_dict(base_cfg if base_cfg is not None else SimConfig())
    sim = build_dataclass(SimConfig, merge(base, raw.get("sim") or {}), f"{path}:sim")
    splits = raw.get("splits")
    if not isinstance(splits, dict) or not splits:
        raise ConfigError(f"{path}: 'splits' must be a non-empty mapping of split name -> list "
                          f"of sequences, got {type(splits).__name__}")
    jobs: list[SequenceJob] = []
    seen: dict[str, str] = {}
    for split, entries in splits.items():
        split = str(split)
        if not split or set(split) - _SPLIT_NAME_CHARS:
            raise ConfigError(f"{path}: split name {split!r} must be lower-case letters, digits, _ or -")
        if not isinstance(entries, list) or not entries:
            raise ConfigError(f"{path}:splits.{split}: expected a non-empty list of sequences")
        for i, entry in enumerate(entries):
            where = f"{path}:splits.{split}[{i}]"
            if not isinstance(entry, dict):
                raise ConfigError(f"{where}: expected a mapping, got {entry!r}")
            e = build_dataclass(RecipeEntry, entry, where)
            try:
                parse_trajectory_spec(e.trajectory)
                parse_fault_specs(e.faults, sim.faults)
            except SimulationError as err:
                raise SimulationError(f"{where}: {err}") from err
            if not e.weathers:
                raise ConfigError(f"{where}: 'weathers' is empty")
            for j, weather in enumerate(e.weathers):
                if weather not in WEATHERS:
                    raise SimulationError(f"{where}: unknown weather {weather!r}; valid: "
                                          f"{', '.join(WEATHERS)}")
                job = SequenceJob(split, e.trajectory, weather, e.seed + (0 if e.same_seed else j),
                                  sim.strength if e.strength is None else float(e.strength), e.faults)
                if job.name in seen:
                    raise SimulationError(f"{where}: sequence {job.name} is already in split "
                                          f"{seen[job.name]!r} (change the seed)")
                seen[job.name] = split
                jobs.append(job)
    return Recipe(sim, tuple(jobs))


def _run_job(out_dir: Path, job: SequenceJob, cfg: SimConfig, demo_root: str | Path | None,
             overwrite: bool) -> Path:
    faults = parse_fault_specs(job.faults, cfg.faults)
    return simulate_sequence(out_dir / job.split, job.trajectory, job.weather, job.seed, cfg,
                             faults=faults, strength=job.strength, demo_root=demo_root,
                             overwrite=overwrite, workers=1)


def simulate_recipe(recipe_yaml: str | Path, out_dir: str | Path, workers: int = 2,
                    base_cfg: SimConfig | None = None, demo_root: str | Path | None = None,
                    overwrite: bool = False, progress: bool = True) -> dict[str, list[Path]]:
    """Simulate every sequence of a recipe into ``out_dir/<split>/`` with ``workers`` processes.

    Returns:
        ``{split: [sequence folders]}`` in recipe order; also written to ``out_dir/dataset.yaml``.

    Raises:
        ConfigError / SimulationError: as :func:`load_recipe`; a sequence that already exists
        (unless ``overwrite``).
    """
    if workers < 1:
        raise SimulationError(f"simulate_recipe: workers must be >= 1, got {workers}")
    recipe = load_recipe(recipe_yaml, base_cfg)
    out_dir = Path(out_dir)
    for job in recipe.jobs:
        target = out_dir / job.split / job.name
        if target.exists() and not overwrite:
            raise SimulationError(f"{target}: already exists (pass overwrite=True to replace it)")
        (out_dir / job.split).mkdir(parents=True, exist_ok=True)
    cfg = dataclasses.replace(recipe.sim, workers=1)
    paths: dict[SequenceJob, Path] = {}
    bar = tqdm(total=len(recipe.jobs), desc="simulate", unit="seq", disable=None if progress else True)
    try:
        if workers == 1:
            for job in recipe.jobs:
                paths[job] = _run_job(out_dir, job, cfg, demo_root, overwrite)
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=workers) as ex:
                futures = {ex.submit(_run_job, out_dir, job, cfg, demo_root, overwrite): job
                           for job in recipe.jobs}
                for fut in as_completed(futures):
                    paths[futures[fut]] = fut.result()
                    bar.update(1)
    finally:
        bar.close()
    result: dict[str, list[Path]] = {}
    for job in recipe.jobs:
        result.setdefault(job.split, []).append(paths[job])
    listing: dict[str, Any] = {
        "recipe": str(Path(recipe_yaml).name),
        "splits": {split: [{"name": p.name, "weather": job.weather, "trajectory": job.trajectory,
                            "seed": job.seed, "strength": job.strength}
                           for job, p in ((j, paths[j]) for j in recipe.jobs if j.split == split)]
                   for split in result},
    }
    write_text_atomic(out_dir / DATASET_FILE, yaml.safe_dump(listing, sort_keys=False))
    return result
