"""Interop fixtures: the field's tools (asrl-pyboreas, evo) in their own venv, one simulated drive.

The devkit pulls ``opencv-python``, which must not share an environment with the project's
``opencv-python-headless``; so the tools live in a second venv whose python is
``$RACI_INTEROP_PYTHON`` (``.ci/run`` creates it and sets the variable). Without the variable the
tests skip, except under CI (``$CI`` set), where a missing tool venv is a failure.

One drive serves every test: 120 m of real Boreas motion in snow with the ``navtech`` radar
preset (400 azimuths x 3360 bins of 0.0596 m), long enough for 100 m KITTI segments, and one
``hybrid run-sequence`` on it with the shipped checkpoint.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parent / "devkit_probe.py"
INTEROP_ENV = "RACI_INTEROP_PYTHON"
DRIVE = "boreas-demo:boreas-2021-08-05-13-34:500:120"


@dataclass(frozen=True)
class Tools:
    python: Path

    def bin(self, name: str) -> str:
        return str(self.python.parent / name)

    def run(self, args: list[str], timeout: float = 300) -> subprocess.CompletedProcess:
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        res = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
        assert res.returncode == 0, f"{' '.join(map(str, args))}:\n{res.stdout}\n{res.stderr}"
        return res

    def probe(self, *args: str, timeout: float = 300) -> str:
        return self.run([str(self.python), str(PROBE), *args], timeout=timeout).stdout


@pytest.fixture(scope="session")
def tools() -> Tools:
    value = os.environ.get(INTEROP_ENV)
    if not value:
        if os.environ.get("CI"):
            pytest.fail(f"${INTEROP_ENV} is not set: .ci/run must create the interop venv")
        pytest.skip(f"${INTEROP_ENV} not set (the python of a venv with asrl-pyboreas and evo)")
    python = Path(value)
    if not python.is_file():
        pytest.fail(f"${INTEROP_ENV}={value}: no such interpreter")
    return Tools(python)


@pytest.fixture(scope="session")
def navtech_sequence(tmp_path_factory) -> Path:
    from hybrid.sim.config import SimConfig
    from hybrid.sim.sensor_config import RADAR_PRESETS
    from hybrid.sim.writer import simulate_sequence

    cfg = replace(SimConfig(), radar=RADAR_PRESETS["navtech"], workers=1)
    return simulate_sequence(tmp_path_factory.mktemp("interop"), DRIVE, "snow", 5, cfg)


@dataclass(frozen=True)
class RunOutput:
    out: Path
    metrics: dict

    @property
    def trajectories(self) -> Path:
        return self.out / "trajectories"


@pytest.fixture(scope="session")
def run_output(navtech_sequence, tmp_path_factory) -> RunOutput:
    """``hybrid run-sequence SEQ`` as a user runs it (shipped checkpoint, batch smoothing)."""
    out = tmp_path_factory.mktemp("interop-run") / "run"
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"), MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    res = subprocess.run([sys.executable, "-m", "hybrid.cli", "-q", "run-sequence", str(navtech_sequence),
                          "--out", str(out), "--device", "cpu"], capture_output=True, text=True,
                         timeout=900, env=env)
    assert res.returncode == 0, res.stderr
    return RunOutput(out, json.loads((out / "metrics.json").read_text()))
