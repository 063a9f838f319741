"""The engine's code moves keep behaviour: run-sequence's paths (batch and incremental, with
GNSS) and evaluate's network path give the stored poses, covariances and metrics to 1e-9
(``reference_run.py``; the reference was written before the moves by ``make_reference.py``)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from reference_run import REFERENCE_JSON, REFERENCE_NPZ, compute, strip_volatile

TOL = 1e-9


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
            got, want = np.asarray(arrays[key]), ref[key]
            assert got.shape == want.shape, key
            if want.dtype.kind in "iu":
                np.testing.assert_array_equal(got, want, err_msg=key)
            else:
                np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL, err_msg=key)


def test_metrics_equal_the_reference(recomputed):
    _, metrics = recomputed
    _assert_close(strip_volatile(metrics), json.loads(REFERENCE_JSON.read_text()))
