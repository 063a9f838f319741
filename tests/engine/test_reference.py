"""Moving code keeps behaviour: run-sequence's paths (batch and incremental, with GNSS) and
evaluate's network path give the stored poses, covariances and metrics to 1e-9
(``reference_run.py``; the stored reference is ``make_reference.py``'s).

evaluate and run-sequence smooth through one batch path, and evaluate's GNSS run is
run-sequence's (the first pose and the GNSS start priors from every fix, also the one 0.12 s
before the first radar state of this drive). So evaluate's GNSS run is held to the stored
run-sequence batch GNSS run (poses, covariances, drift, ATE, NEES), not to stored numbers of its
own.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from reference_run import REFERENCE_JSON, REFERENCE_NPZ, compute, strip_volatile

TOL = 1e-9
# evaluate's GNSS run is run-sequence's (see the module docstring)
FOLLOWS = {"evaluate/smoothed_gnss/": "run_batch/smoothed_gnss/"}
# metrics of evaluate's GNSS run held to run-sequence's; of the ones only evaluate reports, the
# number of fixes inside the span stays its own, the coverage changes with the poses
FOLLOWED_METRICS = ("kitti_2d", "kitti_3d", "t_err_pct", "r_err_deg_per_m", "r_err_deg_per_100m", "ate_m",
                    "ate_anchored_m", "per_length", "nees", "gnss_rejected")


def _assert_close(got, ref, where: str = "") -> None:
    if isinstance(ref, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(ref), where
        for k in ref:
            _assert_close(got[k], ref[k], f"{where}/{k}")
    elif isinstance(ref, list):
        assert isinstance(got, list) and len(got) == len(ref), where
        for i, (g, r) in enumerate(zip(got, ref)):
            _assert_close(g, r, f"{where}[{i}]")
    elif isinstance(ref, float) and not isinstance(got, bool):
        assert isinstance(got, (int, float)), where
        assert (math.isnan(ref) and math.isnan(got)) or math.isclose(got, ref, rel_tol=TOL, abs_tol=TOL), \
            (where, got, ref)
    else:
        assert got == ref, (where, got, ref)


@pytest.fixture(scope="module")
def recomputed(tmp_path_factory):
    return compute(tmp_path_factory.mktemp("reference"))


def test_poses_and_covariances_equal_the_reference(recomputed):
    arrays, _ = recomputed
    with np.load(REFERENCE_NPZ) as ref:
        assert sorted(arrays) == sorted(ref.files)
        for key in ref.files:
            ref_key = key
            for old, new in FOLLOWS.items():
                ref_key = ref_key.replace(old, new)
            got, want = np.asarray(arrays[key]), ref[ref_key]
            assert got.shape == want.shape, key
            if want.dtype.kind in "iu":
                np.testing.assert_array_equal(got, want, err_msg=key)
            else:
                np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL, err_msg=key)


def test_metrics_equal_the_reference(recomputed):
    _, metrics = recomputed
    ref = json.loads(REFERENCE_JSON.read_text())
    got = strip_volatile(metrics)
    gnss, ref_gnss = got["evaluate"].pop("smoothed_gnss"), ref["evaluate"].pop("smoothed_gnss")
    _assert_close(got, ref)
    assert sorted(gnss) == sorted(ref_gnss)
    run = ref["run_sequence_batch"]["smoothed_gnss"]
    for key in ref_gnss:
        if key in ("cov_1sigma", "cov_2sigma"):
            assert 0.0 <= gnss[key] <= 1.0
            continue
        _assert_close(gnss[key], run[key] if key in FOLLOWED_METRICS else ref_gnss[key], key)
