"""Factor-graph settings (owned by graphs/).

All sigmas are in datasheet units and are turned into GTSAM noise models in one place each
(``graphs/imu.py`` for the IMU, ``graphs/factors.py`` for the rest). Gravity is *not* a setting:
the caller passes ``gravity_mps2`` (``hybrid.constants.GRAVITY_MPS2`` when the IMU data includes
gravity, 0 when it was removed), because only the reader knows which one the data is.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional


class GnssAttach(str, enum.Enum):
    """How a GNSS fix between two states becomes a factor."""

    NEAREST_STATE = "nearest_state"  # on the closest state, if within gnss_max_offset_s
    INTERPOLATED = "interpolated"  # on the two bracketing states, position interpolated in time


class RobustKernel(str, enum.Enum):
    """M-estimator wrapped around the learned (relative-pose) factors."""

    NONE = "none"
    HUBER = "huber"
    CAUCHY = "cauchy"


class SolverKind(str, enum.Enum):
    BATCH = "batch"  # Levenberg-Marquardt over the whole sequence
    INCREMENTAL = "incremental"  # ISAM2 (or fixed-lag ISAM2 when fixed_lag_s > 0)


class BatchInit(str, enum.Enum):
    """Where batch Levenberg-Marquardt starts from."""

    COMPOSED = "composed"  # the relative poses composed from the first state (the open loop)
    # An ISAM2 pass over the same factors first: each state starts from the previous *estimate*
    # (already pulled by the IMU and GNSS) composed with its relative pose. A poor network drifts
    # tens of metres and degrees open loop; LM from there can stop in a wrong minimum.
    INCREMENTAL = "incremental"


@dataclass(frozen=True)
class GraphConfig:
    """Settings of the GTSAM smoother.

    IMU noise defaults: automotive-grade MEMS. White-noise densities from the Bosch BMI088
    datasheet (accel 175 ug/sqrt(Hz) = 1.7e-3 m/s^2/sqrt(Hz); gyro 0.014 deg/s/sqrt(Hz) =
    2.4e-4 rad/s/sqrt(Hz)), rounded up. Bias random walks are not on datasheets: the values are
    the Allan-deviation order of magnitude usually configured for such parts in VIO systems, and
    not below the simulator's (``sim.imu`` in configs/default.yaml: 5e-4 m/s^3/sqrt(Hz),
    0.001 deg/s/sqrt(s) = 1.7e-5 rad/s^2/sqrt(Hz)) so the graph is not overconfident there.
    """

    # --- IMU (continuous-time densities) ---
    accel_noise_density: float = 2.0e-3  # [m/s^2/sqrt(Hz)]  BMI088: 1.7e-3
    gyro_noise_density: float = 2.5e-4  # [rad/s/sqrt(Hz)]  BMI088: 2.4e-4
    accel_bias_random_walk: float = 5.0e-4  # [m/s^3/sqrt(Hz)]
    gyro_bias_random_walk: float = 2.0e-5  # [rad/s^2/sqrt(Hz)]
    integration_sigma: float = 1.0e-4  # [m/sqrt(Hz)] position integration error (GTSAM habit)
    imu_max_gap_s: float = 0.05  # [s] longest IMU sample gap (or missing head/tail) accepted
    # Without IMU over one interval, velocity and bias are bridged by a weak random walk:
    imu_gap_velocity_sigma_mps: float = 5.0  # [m/s/sqrt(s)] velocity change per sqrt(interval)

    # --- priors on the first state ---
    prior_rot_sigma_rad: float = 1.0e-3  # [rad] per axis
    # [rad] roll and pitch of the first state with the IMU (gravity observes them); None: as
    # prior_rot_sigma_rad (a surveyed start whose tilt is known)
    prior_tilt_sigma_rad: Optional[float] = 0.1
    prior_pos_sigma_m: float = 1.0e-2  # [m] per axis
    prior_vel_sigma_mps: float = 0.1  # [m/s] per axis
    prior_acc_bias_sigma_mps2: float = 0.1  # [m/s^2] MEMS turn-on bias, BMI088 +-20 mg class
    prior_gyro_bias_sigma_rps: float = 5.0e-3  # [rad/s] ~1 deg/s turn-on bias

    # --- GNSS ---
    gnss_sigma_m: Optional[float] = None  # [m] per axis; None: use each fix's own sigma_m
    gnss_lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # antenna in body frame [m]
    gnss_attach: GnssAttach = GnssAttach.INTERPOLATED  # fixes rarely coincide with radar stamps
    gnss_max_offset_s: float = 0.05  # [s] nearest_state: farther fixes are skipped (logged)
    # Innovation gate (graphs/gnss_gate.py): a fix whose squared Mahalanobis distance from the
    # predicted antenna position exceeds this is rejected; 0 disables the gate. 21.1 is the
    # 99.99 % point of chi-square with 3 degrees of freedom: generous, since the predicted
    # covariance comes from learned odometry covariances that are never exact (a drive with a
    # 1 deg/frame yaw bias the covariance does not know gave one good fix at d2 = 19.6), yet a
    # 50 m outlier of a 1.5 m receiver is at d2 ~ 1000 and a 10 m one at ~ 40.
    gnss_gate_chi2: float = 21.1
    # A drifted estimate is re-acquired when this many rejected fixes in a row agree with each
    # other and with the odometry's motion, within 5 predicted sigmas (graphs/gnss_gate.py);
    # 0: never. Rejections alone never re-acquire.
    gnss_gate_max_consecutive: int = 3

    # --- learned (relative-pose) factors ---
    # A scan matcher's errors have heavy tails (a 15 m error against a 3 cm sigma on one rain
    # frame stalls Levenberg-Marquardt and poisons the GNSS gate): configs/default.yaml sets
    # huber, beyond robust_k sigmas a residual's pull stops growing. The library default is
    # the plain Gaussian, exact for a front end whose errors are Gaussian.
    robust_kernel: RobustKernel = RobustKernel.NONE
    robust_k: float = 1.345  # kernel width in sigmas (Huber 95 % efficiency)
    learned_cov_scale: float = 1.0  # multiplies each predicted covariance
    learned_sigma_floor_rot_rad: float = 0.0  # [rad] added in quadrature per rotation axis
    learned_sigma_floor_trans_m: float = 0.0  # [m] added in quadrature per translation axis
    # A spinning radar scans a plane: it sees x, y and yaw, not z, roll or pitch, whatever
    # sigma a network predicts there (its z errors run +3 cm per frame for seconds, and a
    # centimetre sigma made the graph tilt the vehicle and bend the accelerometer bias to fit
    # them). With the IMU in the graph, these axes of each planar relative pose
    # (``RelativePoseMeasurement.planar``) are decoupled from the rest and get these sigmas, so
    # that gravity and the IMU decide them; None keeps the front end's own. Per relative pose
    # (one 0.25 s frame).
    between_sigma_z_m: Optional[float] = 0.3  # [m]
    between_sigma_tilt_rad: Optional[float] = 0.05  # [rad] roll and pitch
    # A network's frame errors are correlated in time (it misjudges the speed or the turn rate
    # for seconds in a row), which independent between factors cannot say: the smoother then
    # trusts the sum of many frames far too much. learned_error_correlation = c > 0 splits each
    # learned covariance S into a white part (1 - c) S and a correlated part c S, a first-order
    # Gauss-Markov error state E(k) per relative pose with time constant
    # learned_error_time_constant_s (autocorrelation exp(-dt / tau)). 0 = independent factors.
    # Cost: full ISAM2 is ~5x slower with the error states (benchmarks/bench_graph.py), so a
    # batch run should start from a windowed ISAM2 pass (batch_init_lag_s ~10 s); starting LM
    # from the white-factor solution instead needed 62 LM iterations on a 1 km test drive.
    learned_error_correlation: float = 0.0  # in [0, 1)
    learned_error_time_constant_s: float = 2.0  # [s]

    # --- solver ---
    solver: SolverKind = SolverKind.INCREMENTAL
    batch_init: BatchInit = BatchInit.INCREMENTAL  # composed when relative poses skip states
    # [s] window of the ISAM2 pass that starts batch LM; 0 = full ISAM2. Full ISAM2 costs more
    # as the sequence grows (1000 states: ~37 s, against ~5 s with a 10 s window;
    # benchmarks/bench_graph.py), but the window's estimates drift without GNSS and started LM
    # in a wrong minimum on one test drive of eight (docs/RESULTS.md); use a window
    # for long sequences only.
    batch_init_lag_s: float = 0.0
    lm_max_iterations: int = 100
    lm_relative_error_tol: float = 1.0e-6
    lm_absolute_error_tol: float = 1.0e-6
    isam2_relinearize_threshold: float = 0.01  # [tangent units] relinearize beyond this delta
    isam2_relinearize_skip: int = 1  # check for relinearization every n updates
    isam2_extra_updates: int = 0  # extra Gauss-Newton steps per new state (0: GTSAM's one)
    fixed_lag_s: float = 0.0  # [s] fixed-lag window; 0 = full ISAM2 (no marginalisation)
    compute_covariances: bool = True  # marginal pose covariances in results

    def __post_init__(self) -> None:
        positive = {
            "accel_noise_density": self.accel_noise_density,
            "gyro_noise_density": self.gyro_noise_density,
            "accel_bias_random_walk": self.accel_bias_random_walk,
            "gyro_bias_random_walk": self.gyro_bias_random_walk,
            "integration_sigma": self.integration_sigma,
            "imu_max_gap_s": self.imu_max_gap_s,
            "imu_gap_velocity_sigma_mps": self.imu_gap_velocity_sigma_mps,
            "prior_rot_sigma_rad": self.prior_rot_sigma_rad,
            "prior_pos_sigma_m": self.prior_pos_sigma_m,
            "prior_vel_sigma_mps": self.prior_vel_sigma_mps,
            "prior_acc_bias_sigma_mps2": self.prior_acc_bias_sigma_mps2,
            "prior_gyro_bias_sigma_rps": self.prior_gyro_bias_sigma_rps,
            "robust_k": self.robust_k,
            "learned_cov_scale": self.learned_cov_scale,
            "learned_error_time_constant_s": self.learned_error_time_constant_s,
        }
        if self.gnss_sigma_m is not None:
            positive["gnss_sigma_m"] = self.gnss_sigma_m
        if self.prior_tilt_sigma_rad is not None:
            positive["prior_tilt_sigma_rad"] = self.prior_tilt_sigma_rad
        if self.between_sigma_z_m is not None:
            positive["between_sigma_z_m"] = self.between_sigma_z_m
        if self.between_sigma_tilt_rad is not None:
            positive["between_sigma_tilt_rad"] = self.between_sigma_tilt_rad
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"graph.{name}: expected a finite number > 0, got {value}")
        non_negative = {
            "gnss_max_offset_s": self.gnss_max_offset_s,
            "learned_sigma_floor_rot_rad": self.learned_sigma_floor_rot_rad,
            "learned_sigma_floor_trans_m": self.learned_sigma_floor_trans_m,
            "isam2_relinearize_threshold": self.isam2_relinearize_threshold,
            "fixed_lag_s": self.fixed_lag_s,
            "batch_init_lag_s": self.batch_init_lag_s,
            "gnss_gate_chi2": self.gnss_gate_chi2,
        }
        for name, value in non_negative.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"graph.{name}: expected a finite number >= 0, got {value}")
        if not (math.isfinite(self.learned_error_correlation) and 0.0 <= self.learned_error_correlation < 1.0):
            raise ValueError(f"graph.learned_error_correlation: expected a number in [0, 1), "
                             f"got {self.learned_error_correlation}")
        if len(self.gnss_lever_arm_m) != 3 or not all(math.isfinite(v) for v in self.gnss_lever_arm_m):
            raise ValueError(f"graph.gnss_lever_arm_m: expected 3 finite numbers [m], "
                             f"got {self.gnss_lever_arm_m}")
        for name in ("lm_max_iterations", "isam2_relinearize_skip"):
            if getattr(self, name) < 1:
                raise ValueError(f"graph.{name}: expected an integer >= 1, got {getattr(self, name)}")
        if self.gnss_gate_max_consecutive < 0 or self.gnss_gate_max_consecutive == 1:
            raise ValueError(f"graph.gnss_gate_max_consecutive: expected 0 (never re-acquire) or an "
                             f"integer >= 2 (fixes that agree), got {self.gnss_gate_max_consecutive}")
        if self.isam2_extra_updates < 0:
            raise ValueError(f"graph.isam2_extra_updates: expected an integer >= 0, "
                             f"got {self.isam2_extra_updates}")
        # Enums may arrive as plain strings when built directly (not through the YAML loader).
        for name, kind in (("gnss_attach", GnssAttach), ("robust_kernel", RobustKernel),
                           ("solver", SolverKind), ("batch_init", BatchInit)):
            value = getattr(self, name)
            if not isinstance(value, kind):
                try:
                    object.__setattr__(self, name, kind(value))
                except ValueError:
                    raise ValueError(f"graph.{name}: {value!r} is not one of "
                                     f"{[m.value for m in kind]}") from None
