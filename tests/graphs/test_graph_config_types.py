"""graphs/config.py and graphs/types.py: defaults, YAML loading, validation messages."""
from __future__ import annotations

import numpy as np
import pytest

from graphs.config import GnssAttach, GraphConfig, RobustKernel, SolverKind
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement
from hybrid.config import load_config
from hybrid.errors import ConfigError


def test_default_yaml_graph_section_loads():
    cfg = load_config(overrides=["graph.solver=batch", "graph.robust_kernel=huber",
                                 "graph.gnss_lever_arm_m=[0, 1.2, 1.5]"]).graph
    assert cfg.solver is SolverKind.BATCH and cfg.robust_kernel is RobustKernel.HUBER
    assert cfg.gnss_lever_arm_m == (0.0, 1.2, 1.5)
    assert cfg.gnss_attach is GnssAttach.INTERPOLATED


def test_unknown_graph_key_is_named():
    with pytest.raises(ConfigError, match="graph.gyro_sigma"):
        load_config(overrides=["graph.gyro_sigma=1"])


def test_bad_enum_value_lists_choices():
    with pytest.raises(ConfigError, match="cauchy"):
        load_config(overrides=["graph.robust_kernel=tukey"])
    with pytest.raises(ConfigError, match=r"batch_init.*composed"):
        load_config(overrides=["graph.batch_init=gnss"])
    with pytest.raises(ConfigError, match=r"graph.batch_init_lag_s: expected a finite number >= 0"):
        load_config(overrides=["graph.batch_init_lag_s=-1"])


def test_negative_sigma_is_a_config_error():
    with pytest.raises(ConfigError, match="graph.gyro_noise_density: expected a finite number > 0"):
        load_config(overrides=["graph.gyro_noise_density=-0.0001"])


def test_direct_construction_accepts_strings_and_rejects_bad_ones():
    assert GraphConfig(gnss_attach="interpolated").gnss_attach is GnssAttach.INTERPOLATED
    with pytest.raises(ValueError, match="graph.solver"):
        GraphConfig(solver="gauss")


def _rel(**kw):
    args = dict(t0_us=0, t1_us=250_000, T_i_j=np.eye(4), cov_rot_trans=np.eye(6) * 1e-4)
    args.update(kw)
    return RelativePoseMeasurement(**args)


def test_relative_pose_nan_raises():
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(ValueError, match="T_i_j: expected finite values, found 1 NaN"):
        _rel(T_i_j=T)


def test_relative_pose_not_rigid_raises():
    T = np.eye(4)
    T[0, 0] = 1.1
    with pytest.raises(ValueError, match="rigid transform"):
        _rel(T_i_j=T)


def test_relative_pose_non_pd_raises():
    cov = np.eye(6)
    cov[5, 5] = 0.0
    with pytest.raises(ValueError, match="positive-definite covariance, found smallest eigenvalue"):
        _rel(cov_rot_trans=cov)


def test_relative_pose_asymmetric_raises():
    cov = np.eye(6)
    cov[0, 1] = 0.5
    with pytest.raises(ValueError, match="symmetric"):
        _rel(cov_rot_trans=cov)


def test_relative_pose_stamp_order_raises():
    with pytest.raises(ValueError, match="t1_us > t0_us"):
        _rel(t0_us=10, t1_us=10)


def test_relative_pose_half_indices_raise():
    with pytest.raises(ValueError, match="both state indices"):
        _rel(i=1)


def test_imu_non_increasing_stamps_raise():
    with pytest.raises(ValueError, match=r"strictly increasing.*t\[1\] = 5000 followed by t\[2\] = 5000"):
        ImuSamples(np.array([0, 5000, 5000]), np.zeros((3, 3)), np.zeros((3, 3)))


def test_imu_shape_mismatch_raises():
    with pytest.raises(ValueError, match=r"acc_b \[m/s\^2\]: expected shape \(3, 3\), got \(2, 3\)"):
        ImuSamples(np.array([0, 1, 2]), np.zeros((2, 3)), np.zeros((3, 3)))


def test_imu_nan_raises():
    omega = np.zeros((2, 3))
    omega[1, 2] = np.inf
    with pytest.raises(ValueError, match=r"omega_b \[rad/s\]: expected finite"):
        ImuSamples(np.array([0, 1]), np.zeros((2, 3)), omega)


def test_gnss_sigma_must_be_positive():
    with pytest.raises(ValueError, match="sigma_m > 0"):
        GnssFix(0, np.zeros(3), np.array([1.0, 0.0, 1.0]))


def test_graphs_imports_neither_torch_nor_hybrid():
    import subprocess
    import sys

    code = ("import sys, graphs.smoother, graphs.batch, graphs.incremental, graphs.factors, graphs.imu; "
            "bad = [m for m in ('torch', 'hybrid') if m in sys.modules]; sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
