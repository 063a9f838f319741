"""Bad, hostile and implausible inputs through the real CLI, one subprocess each, and what came of
them: the counts of code executed, files touched outside ``--out``, silent wrong results,
tracebacks and multi-line errors (all should be 0).

Every case starts from a tiny simulated dataset (``configs/sim/tiny.yaml``) and a tiny network
trained on it by ``hybrid train``; it changes one thing (a pickle payload, a bag's name, an IMU
in the wrong units, a user's file in ``--out`` ...), runs ``hybrid -q ...`` and is classified:

* ``one-line error``: exit 2, one error line (the last on stderr), no traceback;
* ``warning + correct result``: exit 0, the expected warning, the result checked;
* ``correct result``: exit 0 where nothing is wrong with the input, the result checked;
* ``silent``: exit 0 on an input that should have been refused or warned about;
* ``silent wrong result``: exit 0 and a result that fails its check (or a user's file lost);
* ``traceback`` / ``multi-line error``.

The existing cases of ``tests/test_cli_errors.py`` run too (``--quick`` skips them), and a few
of ``tests/test_fuzz_readers.py``'s malformed files as fixed examples.

    OMP_NUM_THREADS=1 python benchmarks/bad_inputs.py [--quick] [--work DIR] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the shared case builders (tests/hostile.py, tests/tiny.py)

from bad_input_cases import CASES, Case, Ctx  # noqa: E402

OUTCOMES = ("one-line error", "warning + correct result", "correct result", "silent",
            "silent wrong result", "traceback", "multi-line error")


def hybrid(*args: str | Path, timeout: int = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join(
        [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    return subprocess.run([sys.executable, "-m", "hybrid.cli", "-q", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


def _snapshot(root: Path, skip: tuple[Path, ...]) -> dict[str, tuple[int, int]]:
    """Size and mtime of every file under ``root`` except under ``skip`` (the case's outputs)."""
    seen = {}
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if any(here == s or s in here.parents for s in skip):
            dirnames[:] = []
            continue
        for name in filenames:
            p = here / name
            try:
                st = p.lstat()
            except FileNotFoundError:
                continue
            seen[str(p)] = (st.st_size, st.st_mtime_ns)
    return seen


_BAR = re.compile(r"^.*?\d+%\|[^|]*\|[^\]]*\]")  # a tqdm bar (its own line, or before a log line)


def _lines(err: str) -> list[str]:
    """stderr's lines without progress bars (a log line may follow a bar on the same line)."""
    out = []
    for raw in err.replace("\r", "\n").splitlines():
        line = raw.strip()
        while _BAR.match(line):
            line = _BAR.sub("", line, count=1).strip()
        if line:
            out.append(line)
    return out


def classify(case: Case, rc: int, err: str) -> tuple[str, str]:
    """(outcome, the line that decided it)."""
    lines = _lines(err)
    if "Traceback (most recent call last)" in err:
        return "traceback", next((ln for ln in reversed(lines) if ln), "")
    errors = [ln for ln in lines if ": error: " in ln]
    other = [ln for ln in lines if ": error: " not in ln
             and not ln.startswith(("WARNING ", "INFO ", "DEBUG "))]
    if rc != 0:
        if len(errors) == 1 and not other and lines[-1] == errors[0]:
            return "one-line error", errors[0]
        return "multi-line error", " | ".join(lines[-3:])
    warned = [ln for ln in lines if ln.startswith("WARNING ")]
    hit = next((ln for ln in warned if all(w in ln for w in case.words)), None)
    if case.expect == "error":
        return ("warning + correct result", hit) if hit and case.words else ("silent", "exit 0")
    if case.expect == "warn" and hit is None:
        return "silent", "exit 0 without the expected warning"
    return ("warning + correct result" if case.expect == "warn" else "correct result"), hit or ""


@dataclass
class Result:
    name: str
    expect: str
    outcome: str
    line: str
    rc: int
    seconds: float
    code_ran: bool = False
    touched: list[str] = field(default_factory=list)
    problem: str = ""


def run_case(case: Case, ctx: Ctx) -> Result:
    case_dir = ctx.work / "cases" / case.name
    case_dir.mkdir(parents=True)
    marker = case_dir / "PAYLOAD-RAN"
    argv, out = case.build(ctx, case_dir, marker)
    # the folders a run may write: --out, and the --cache a user names for evaluate
    outputs = tuple(Path(argv[i + 1]) for i, a in enumerate(argv) if str(a) in ("--out", "--cache"))
    before = _snapshot(ctx.work, outputs)
    t0 = time.perf_counter()
    try:
        proc = hybrid(*argv)
        rc, err = proc.returncode, proc.stderr
    except subprocess.TimeoutExpired:
        rc, err = 124, "timed out"
    finally:
        ctx.release()
    seconds = time.perf_counter() - t0
    after = _snapshot(ctx.work, outputs)
    touched = sorted(p for p in set(before) | set(after) if before.get(p) != after.get(p)
                     and not p.startswith(str(marker)))
    outcome, line = classify(case, rc, err)
    if case.words and outcome == "one-line error" and not all(w in line for w in case.words):
        line = f"[words {case.words} missing] {line}"
    problem = case.check(ctx, case_dir, out) if case.check is not None else ""
    if problem and outcome in ("warning + correct result", "correct result", "one-line error"):
        outcome = "silent wrong result"
    ran = marker.exists() or Path("/tmp/raci-hybrid-pwned").exists()
    return Result(case.name, case.expect, outcome, line[:300], rc, seconds, ran, touched, problem or "")


def setup(work: Path) -> Ctx:
    """The tiny dataset and network every case starts from (made through the CLI as well)."""
    from tiny import write_tiny_config

    data, run = work / "base" / "data", work / "base" / "run"
    (work / "base").mkdir()
    for argv in (["simulate", "--recipe", "tiny", "--out", data, "--workers", "1"],
                 ["train", "--data", data, "--out", run,
                  "--config", write_tiny_config(work / "base" / "tiny.yaml")]):
        proc = hybrid(*argv)
        if proc.returncode != 0:
            sys.exit(f"setup failed: hybrid {' '.join(map(str, argv))}\n{proc.stderr[-2000:]}")
    victim = work / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("a file no run may touch\n")
    ctx = Ctx(work=work, data=data, seq=next((data / "val").iterdir()), ckpt=run / "last.pt",
              config=work / "base" / "tiny.yaml", victim=victim)
    clean = hybrid("run-sequence", ctx.seq, "--checkpoint", ctx.ckpt, "--out", work / "base" / "clean")
    if clean.returncode != 0:
        sys.exit(f"setup failed: the clean run-sequence\n{clean.stderr[-2000:]}")
    ctx.clean_ate_m = json.loads((work / "base" / "clean" / "metrics.json").read_text())["smoothed"]["ate_m"]
    return ctx


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the issue's cases only (no test_cli_errors rows)")
    ap.add_argument("--work", type=Path, default=None, help="work folder (default: a temp folder, removed)")
    ap.add_argument("--only", default="", help="comma-separated case names")
    ap.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bad-inputs-"))
    if work.exists() and any(work.iterdir()):
        sys.exit(f"{work}: not empty; give a new --work folder")
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        ctx = setup(work)
        cases = [c for c in CASES(ctx) if (c.quick or not args.quick)
                 and (not args.only or c.name in args.only.split(","))]
        print(f"{len(cases)} cases (setup {time.perf_counter() - t0:.0f} s; clean smoothed ATE "
              f"{ctx.clean_ate_m:.2f} m)")
        results = []
        for case in cases:
            r = run_case(case, ctx)
            results.append(r)
            flag = "" if r.outcome in ("one-line error", "warning + correct result", "correct result") \
                and not r.touched and not r.code_ran else "  <-- "
            print(f"{flag}{r.name:38s} {r.outcome:25s} rc={r.rc:<3d} {r.seconds:5.1f} s  "
                  f"{r.problem or r.line}"[:240])
            for p in r.touched[:3]:
                print(f"      touched outside --out: {p}")
        _report(results, time.perf_counter() - t0)
        if args.json:
            args.json.write_text(json.dumps([r.__dict__ for r in results], indent=1))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def _report(results: list[Result], seconds: float) -> None:
    counts = {o: sum(r.outcome == o for r in results) for o in OUTCOMES}
    print(f"\n{len(results)} cases in {seconds:.0f} s: "
          + ", ".join(f"{n} {o}" for o, n in counts.items() if n))
    print(f"code executed:                {sum(r.code_ran for r in results)}")
    print(f"files outside --out touched:  {sum(bool(r.touched) for r in results)}")
    print(f"silent wrong results:         {counts['silent'] + counts['silent wrong result']}")
    print(f"tracebacks:                   {counts['traceback']}")
    print(f"multi-line errors:            {counts['multi-line error']}")


if __name__ == "__main__":
    sys.exit(main())
