"""The field's tools read our trajectory output and score it as metrics.json does.

* ``evo_traj`` / ``evo_ape`` (evo) read the TUM files of ``hybrid run-sequence``; with the ground
  truth written beside each prediction, evo's APE (``-a``: SE(3) Umeyama, no scale) is
  metrics.json's ``ate_m``.
* The devkit's odometry errors (``pyboreas.utils.odometry``) on the files each protocol scored
  (``trajectories/kitti_2d/``, ``trajectories/kitti_3d/``) are metrics.json's ``kitti_2d`` /
  ``kitti_3d`` entries.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from interop_support import ground_truth_beside_predictions

RUNS = ("open_loop", "smoothed")
PROTOCOLS = (("kitti_2d", 2, "radar"), ("kitti_3d", 3, "applanix"))

needs_ground_truth_files = pytest.mark.skipif(
    not ground_truth_beside_predictions(),
    reason="run-sequence of this tree writes no ground truth beside its predictions")


def _tum_rows(path):
    return np.loadtxt(path, comments="#", ndmin=2)


def _evo_infos(stdout: str) -> list[tuple[int, float]]:
    """``infos: N poses, L m path length, ...`` lines of evo_traj -> [(N, L)]."""
    return [(int(n), float(length)) for n, length in
            re.findall(r"infos:\s+(\d+) poses, ([0-9.]+)m path length", stdout)]


def _prediction_tum(run_output, name):
    """``<name>_radar.tum`` (frame in the name) or, from an older tree, ``<name>.tum``."""
    for candidate in (run_output.trajectories / f"{name}_radar.tum",
                      run_output.trajectories / f"{name}.tum"):
        if candidate.is_file():
            return candidate
    raise AssertionError(f"no TUM file for {name} in {run_output.trajectories}")


@pytest.mark.parametrize("name", RUNS)
def test_evo_traj_reads_our_tum(tools, run_output, name):
    tum = _prediction_tum(run_output, name)
    rows = _tum_rows(tum)
    infos = _evo_infos(tools.run([tools.bin("evo_traj"), "tum", str(tum)]).stdout)
    path_m = float(np.linalg.norm(np.diff(rows[:, 1:4], axis=0), axis=1).sum())
    assert infos == [(len(rows), pytest.approx(path_m, abs=1e-3))]
    assert len(rows) == run_output.metrics["frames"] + 1


@needs_ground_truth_files
@pytest.mark.parametrize("name", RUNS)
def test_evo_ape_equals_metrics_ate(tools, run_output, name):
    est = run_output.trajectories / f"{name}_radar.tum"
    gt = run_output.trajectories / "gt" / f"{name}_radar.tum"
    both = _evo_infos(tools.run([tools.bin("evo_traj"), "tum", str(est), "--ref", str(gt)]).stdout)
    assert [n for n, _ in both] == [len(_tum_rows(gt)), len(_tum_rows(est))]
    out = tools.run([tools.bin("evo_ape"), "tum", str(gt), str(est), "-a"]).stdout
    rmse = float(re.search(r"rmse\s+([0-9.eE+-]+)", out).group(1))
    assert rmse == pytest.approx(run_output.metrics[name]["ate_m"], rel=1e-5, abs=1e-6)


@needs_ground_truth_files
@pytest.mark.parametrize("key, dim, frame", PROTOCOLS)
@pytest.mark.parametrize("name", RUNS)
def test_devkit_odometry_errors_equal_metrics(tools, run_output, navtech_sequence, name, key, dim,
                                              frame):
    entry = run_output.metrics[name][key]
    assert entry is not None and entry["t_err_pct"] is not None, f"{name}.{key}: no drift"
    pred = run_output.trajectories / key / f"{name}_{frame}.txt"
    devkit = json.loads(tools.probe("kitti", str(pred), str(navtech_sequence.parent),
                                    navtech_sequence.name, str(dim)))
    assert devkit["n_segments"] > 0
    assert devkit["t_err_pct"] == pytest.approx(entry["t_err_pct"], rel=1e-6)
    assert devkit["r_err_deg_per_m"] == pytest.approx(entry["r_err_deg_per_m"], rel=1e-6, abs=1e-9)
