"""Merge the ``results.json`` of several ``hybrid evaluate`` runs into one report.

Evaluations of different models can run side by side (one process per core); this writes the
same ``results.md`` / CSV files / ``results.json`` that one ``hybrid evaluate`` over all of them
would have written, models in the order given.

    python benchmarks/merge_evaluations.py OUT EVAL_DIR [EVAL_DIR ...] [--order raci soft ...]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hybrid.data.fileio import write_text_atomic
from hybrid.pipeline.evaluate_tables import format_results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="output folder")
    ap.add_argument("parts", type=Path, nargs="+", help="folders holding results.json")
    ap.add_argument("--order", nargs="*", default=[], help="model names first, in this order")
    args = ap.parse_args()
    results: dict = {}
    for part in args.parts:
        path = part / "results.json"
        if not path.is_file():
            print(f"error: {path} does not exist (not a finished hybrid evaluate output)", file=sys.stderr)
            return 2
        for name, res in json.loads(path.read_text()).items():
            if name in results:
                print(f"error: model {name!r} is in more than one part ({path})", file=sys.stderr)
                return 2
            results[name] = res
    unknown = [n for n in args.order if n not in results]
    if unknown:
        print(f"error: --order names {unknown}, not in the parts ({sorted(results)})", file=sys.stderr)
        return 2
    ordered = {n: results[n] for n in args.order}
    ordered.update({n: r for n, r in results.items() if n not in ordered})
    md, csvs = format_results(ordered)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "results.json", json.dumps(ordered, indent=2))
    for name, text in csvs.items():
        write_text_atomic(args.out / name, text)
    write_text_atomic(args.out / "results.md", md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
