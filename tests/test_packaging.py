"""The wheel: its package list matches the tree, and an installed wheel runs outside a checkout.

The install test builds the wheel from a copy of the tracked sources, installs it with
``--no-deps`` into a fresh venv that sees this interpreter's site-packages (torch, gtsam ...)
through a ``.pth`` line, and runs the subcommands from an empty folder with no PYTHONPATH, so
only the wheel's files (configs, checkpoint, Boreas demo assets) can be found.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")  # Python >= 3.11


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_package_list_matches_the_tree():
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    on_disk = {".".join(p.parent.relative_to(ROOT).parts)
               for top in ("hybrid", "network", "graphs") for p in (ROOT / top).rglob("__init__.py")}
    assert listed - {"hybrid.configs"} == on_disk
    assert _pyproject()["tool"]["setuptools"]["package-dir"]["hybrid.configs"] == "configs"


def test_metadata_uses_the_pep639_licence_and_lists_the_extras():
    project = _pyproject()["project"]
    assert project["license"] == "BSD-3-Clause"
    assert (ROOT / "LICENSE").is_file()
    assert any(c.startswith("Programming Language :: Python :: 3") for c in project["classifiers"])
    assert project["urls"]
    extras = project["optional-dependencies"]
    assert any(d.startswith("rosbags") for d in extras["ros"])
    assert any(d.startswith("hypothesis") for d in extras["test"])


def _copy_sources(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                           check=True, capture_output=True, text=True).stdout.split()
    for rel in files:
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{res.stdout}\n{res.stderr}"
    return res


@pytest.mark.slow
def test_installed_wheel_runs_every_subcommand_from_an_empty_folder(tmp_path):
    src, dist, env_dir, work = (tmp_path / n for n in ("src", "dist", "venv", "empty"))
    work.mkdir()
    _copy_sources(src)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(OMP_NUM_THREADS="1", PIP_DISABLE_PIP_VERSION_CHECK="1", MPLBACKEND="Agg")
    _run([sys.executable, "-m", "pip", "wheel", str(src), "-w", str(dist), "--no-deps",
          "--no-build-isolation", "-q"], cwd=tmp_path, env=env, timeout=300)
    wheel = next(dist.glob("raci_hybrid-*.whl"))

    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # The dependencies come from this interpreter's site-packages, after the wheel's own files.
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz_raci_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
         cwd=tmp_path, env=env, timeout=300)
    hybrid = str(env_dir / "bin" / "hybrid")

    where = _run([str(py), "-c", "import hybrid, hybrid.config as c; print(hybrid.__file__); "
                                 "print(c.DEFAULT_CONFIG)"], cwd=work, env=env, timeout=60)
    module_file, default_cfg = where.stdout.split()
    assert Path(module_file).is_relative_to(site) and Path(default_cfg).is_relative_to(site)

    _run([hybrid, "simulate", "--out", "sim", "--trajectory", "procedural:30", "--seed", "3"],
         cwd=work, env=env, timeout=300)
    seq = next((work / "sim").iterdir())
    report = json.loads(_run([hybrid, "inspect", str(seq), "--json"], cwd=work, env=env,
                             timeout=120).stdout)
    assert report
    # A shipped config and a shipped recipe by their checkout paths, from outside the checkout.
    _run([hybrid, "inspect", str(seq), "--config", "configs/paper.yaml"], cwd=work, env=env,
         timeout=120)
    assert "--resume" in _run([hybrid, "train", "--help"], cwd=work, env=env, timeout=60).stdout
    # The README's main job: simulate the default drive, shipped checkpoint, graph, metrics.
    _run([hybrid, "run-sequence", "--json"], cwd=work, env=env, timeout=900)
    metrics = json.loads((work / "out" / "run-sequence" / "metrics.json").read_text())
    assert {"open_loop", "smoothed"} <= set(metrics)
