"""Write ``reference.npz`` / ``reference.json`` (see ``reference_run.py``).

    PYTHONPATH=.:tests OMP_NUM_THREADS=1 python tests/engine/make_reference.py
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference_run import REFERENCE_JSON, REFERENCE_NPZ, compute, strip_volatile  # noqa: E402


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        arrays, metrics = compute(Path(tmp))
    np.savez_compressed(REFERENCE_NPZ, **arrays)
    REFERENCE_JSON.write_text(json.dumps(strip_volatile(metrics), indent=1, sort_keys=True) + "\n")
    print(f"{REFERENCE_NPZ}: {REFERENCE_NPZ.stat().st_size} bytes, {len(arrays)} arrays; "
          f"{REFERENCE_JSON}: {REFERENCE_JSON.stat().st_size} bytes")


if __name__ == "__main__":
    main()
