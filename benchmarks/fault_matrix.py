"""Fault matrix: the shipped checkpoint on one simulated drive, clean and with each sensor fault.

For every fault the drive is simulated again with the fault injected (the simulator's faults,
or an edit of the clean drive's files for the faults the simulator does not make: a radar
dropout of consecutive scans, GNSS outliers, a GNSS outage), then ``run-sequence --gnss`` runs
on it. Printed per fault: smoothed and smoothed + GNSS KITTI t_err and ATE, their ratio to the
clean drive, the GNSS fixes the innovation gate rejected, the run's warning lines, and whether
the targets hold (no crash; smoothed + GNSS <= 1.5x clean for every fault; smoothed <= 1.5x
clean for the camera blackout, the radar dropout and the 1 s IMU gap; smoothed ATE <= 1.5x clean
for the 10 s IMU gaps, one on a straight and one through the turns). The open-loop ATE is printed
beside them.

    OMP_NUM_THREADS=1 python benchmarks/fault_matrix.py [--work /work/runs/i17/fault_matrix]
        [--faults clean,imu_gap_5s,...] [--trajectory procedural:500 --weather snow --seed 11]
        [--checkpoint hybrid/assets/raci_default.pt] [--json OUT.json]

Simulated drives are kept in ``WORK/sims`` and reused by a later run (same fault, same drive).
"""
from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from hybrid.data.gnss import GnssFixes, read_gnss_csv, write_gnss_csv
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT, run_sequence
from hybrid.sim.config import FaultConfig, SimConfig
from hybrid.sim.faults import parse_fault_specs
from hybrid.sim.writer import simulate_sequence

TARGET_RATIO = 1.5
START_S = 15.0  # the faults start this far into the drive (the default drive: a straight from 0 to 39 s)
TURNS_S = 39.0  # the default drive turns from 39.5 s to its end (54 s, a roundabout): 184 deg in 39-49 s


def _drop_radar(seq: Path, t0_s: float, t1_s: float) -> None:
    """Delete the radar scans whose stamp lies in [t0, t1) s after the first scan."""
    scans = sorted((seq / "radar").glob("*.png"))
    t = np.array([int(p.stem) for p in scans])
    rel = (t - t[0]) * 1e-6
    for p, r in zip(scans, rel):
        if t0_s <= r < t1_s:
            p.unlink()


def _edit_gnss(seq: Path, edit: Callable[[GnssFixes, np.random.Generator], GnssFixes]) -> None:
    path = seq / "applanix" / "gnss.csv"
    write_gnss_csv(path, edit(read_gnss_csv(path), np.random.default_rng(5)))


def gnss_outliers(fixes: GnssFixes, rng: np.random.Generator) -> GnssFixes:
    """5 % of the fixes (at least 4) moved 20-50 m in a random horizontal direction."""
    n = len(fixes)
    rows = rng.choice(np.arange(2, n - 2), size=max(4, n // 20), replace=False)
    pos = fixes.pos_enu.copy()
    ang = rng.uniform(0, 2 * np.pi, rows.size)
    dist = rng.uniform(20.0, 50.0, rows.size)
    pos[rows, 0] += dist * np.cos(ang)
    pos[rows, 1] += dist * np.sin(ang)
    return GnssFixes(fixes.t_us, pos, fixes.sigma_enu_m)


def gnss_outage(fixes: GnssFixes, rng: np.random.Generator) -> GnssFixes:
    """No fixes for 20 s from START_S."""
    rel = (fixes.t_us - fixes.t_us[0]) * 1e-6
    keep = ~((rel >= START_S) & (rel < START_S + 20.0))
    return GnssFixes(fixes.t_us[keep], fixes.pos_enu[keep], fixes.sigma_enu_m[keep])


@dataclass(frozen=True)
class Fault:
    name: str
    specs: tuple[str, ...] = ()  # simulator fault specs
    edit: Optional[Callable[[Path], None]] = None  # edit of the clean drive's files
    smoothed_target: bool = False  # smoothed <= 1.5x clean is a target for this fault
    smoothed_ate_target: bool = False  # smoothed ATE <= 1.5x clean is a target for this fault


FAULTS = [
    Fault("clean"),
    Fault("camera_blackout_30s", (f"camera_blackout:{START_S}:{START_S + 30}",), smoothed_target=True),
    Fault("radar_dropout_5s", edit=lambda s: _drop_radar(s, START_S, START_S + 5), smoothed_target=True),
    Fault("imu_gap_1s", (f"imu_gap:{START_S}:{START_S + 1}",), smoothed_target=True),
    Fault("imu_gap_5s", (f"imu_gap:{START_S}:{START_S + 5}",)),
    Fault("imu_gap_10s", (f"imu_gap:{START_S}:{START_S + 10}",), smoothed_ate_target=True),
    Fault("imu_gap_10s_turns", (f"imu_gap:{TURNS_S}:{TURNS_S + 10}",), smoothed_ate_target=True),
    Fault("gnss_outliers", edit=lambda s: _edit_gnss(s, gnss_outliers)),
    Fault("gnss_outage_20s", edit=lambda s: _edit_gnss(s, gnss_outage)),
    Fault("stamp_jitter_2ms", ("jitter:2000",)),
    Fault("corrupt_scans", ("corrupt:radar", "corrupt:camera")),
]


class _Count(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


@dataclass
class Row:
    fault: str
    ok: bool = False
    error: str = ""
    metrics: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0


def simulate(fault: Fault, work: Path, args: argparse.Namespace) -> Path:
    """The drive with ``fault`` (simulated once; reused from ``work/sims``)."""
    folder = work / "sims" / fault.name
    done = folder / ".done"
    if done.exists():
        return Path(done.read_text().strip())
    shutil.rmtree(folder, ignore_errors=True)
    if fault.edit is not None:
        clean = simulate(FAULTS[0], work, args)
        seq = folder / clean.name
        shutil.copytree(clean, seq)
        fault.edit(seq)
    else:
        faults = parse_fault_specs(fault.specs, FaultConfig())
        seq = simulate_sequence(folder, args.trajectory, args.weather, args.seed, SimConfig(workers=1),
                                faults=faults)
    done.write_text(str(seq))
    return seq


def run_fault(fault: Fault, work: Path, args: argparse.Namespace) -> Row:
    row = Row(fault.name)
    handler = _Count()
    logging.getLogger().addHandler(handler)
    t0 = time.perf_counter()
    try:
        seq = simulate(fault, work, args)
        out = work / "runs" / fault.name
        handler.lines.clear()  # count the run's warnings, not the simulator's
        summary = run_sequence(seq, args.checkpoint, out, "batch", use_gnss=True, progress=False)
        row.metrics = summary.metrics
        row.ok = True
    except Exception as err:  # a crash is a result of this benchmark, recorded per fault
        row.error = f"{type(err).__name__}: {err}"
        traceback.print_exc()
    finally:
        logging.getLogger().removeHandler(handler)
    row.warnings = handler.lines
    row.seconds = time.perf_counter() - t0
    return row


def _get(m: dict, traj: str, key: str) -> float:
    v = m.get(traj, {}).get(key)
    return float("nan") if v is None else float(v)


def table(rows: list[Row]) -> tuple[str, bool]:
    clean = next((r for r in rows if r.fault == "clean" and r.ok), None)
    ref = {k: _get(clean.metrics, t, k2) for k, (t, k2) in {
        "o": ("open_loop", "ate_m"), "s": ("smoothed", "t_err_pct"), "g": ("smoothed_gnss", "t_err_pct"),
        "sa": ("smoothed", "ate_m"), "ga": ("smoothed_gnss", "ate_m")}.items()} if clean else {}
    head = ("| fault | open-loop ATE [m] | ×clean | smoothed t_err [%] | ×clean | smoothed ATE [m] | ×clean | "
            "+GNSS t_err [%] | ×clean | +GNSS ATE [m] | ×clean | GNSS rejected | warnings | targets |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines, all_ok = [head], True
    for r in rows:
        fault = next(f for f in FAULTS if f.name == r.fault)
        if not r.ok:
            lines.append(f"| {r.fault} | crash: {r.error[:80]} | | | | | | | | | | | | **missed** |")
            all_ok = False
            continue
        m = r.metrics
        o = _get(m, "open_loop", "ate_m")
        s, g = _get(m, "smoothed", "t_err_pct"), _get(m, "smoothed_gnss", "t_err_pct")
        sa, ga = _get(m, "smoothed", "ate_m"), _get(m, "smoothed_gnss", "ate_m")
        ro = o / ref["o"] if ref else float("nan")
        rs = s / ref["s"] if ref else float("nan")
        rsa = sa / ref["sa"] if ref else float("nan")
        rg = g / ref["g"] if ref else float("nan")
        rga = ga / ref["ga"] if ref else float("nan")
        # smoothed + GNSS: the t_err ratio (drift) is the target; ATE ratio shown beside it
        ok = (rg <= TARGET_RATIO and (rs <= TARGET_RATIO or not fault.smoothed_target)
              and (rsa <= TARGET_RATIO or not fault.smoothed_ate_target))
        all_ok &= bool(ok)
        rej = m.get("smoothed_gnss", {}).get("gnss_rejected", 0)
        n_fix = m.get("smoothed_gnss", {}).get("gnss_fixes", 0)
        lines.append(f"| {r.fault} | {o:.2f} | {ro:.2f} | {s:.2f} | {rs:.2f} | {sa:.2f} | {rsa:.2f} | "
                     f"{g:.2f} | {rg:.2f} | {ga:.2f} | {rga:.2f} | {rej}/{n_fix} | {len(r.warnings)} | "
                     f"{'met' if ok else '**missed**'} |")
    return "\n".join(lines), all_ok


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", type=Path, default=Path("/work/runs/i17/fault_matrix"))
    p.add_argument("--faults", default=",".join(f.name for f in FAULTS))
    p.add_argument("--trajectory", default="procedural:500")
    p.add_argument("--weather", default="snow")
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    names = args.faults.split(",")
    unknown = set(names) - {f.name for f in FAULTS}
    if unknown:
        p.error(f"unknown faults {sorted(unknown)}; known: {[f.name for f in FAULTS]}")
    args.work.mkdir(parents=True, exist_ok=True)
    rows = []
    for fault in [f for f in FAULTS if f.name in names]:
        row = run_fault(fault, args.work, args)
        rows.append(row)
        print(f"{fault.name}: {'ok' if row.ok else row.error} ({row.seconds:.0f} s, "
              f"{len(row.warnings)} warnings)", flush=True)
        for w in row.warnings:
            print(f"    warning: {w}", flush=True)
    text, ok = table(rows)
    print(text)
    print(f"\nall targets met: {ok}")
    if args.json is not None:
        args.json.write_text(json.dumps([replace(r, metrics=r.metrics).__dict__ for r in rows], indent=2,
                                        default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
