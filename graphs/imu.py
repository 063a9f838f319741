"""IMU preintegration: the one builder of GTSAM's IMU parameters and the integration loop."""
from __future__ import annotations

import gtsam
import numpy as np

from graphs.config import GraphConfig
from graphs.types import ImuSamples

US_PER_S = 1_000_000


def make_preintegration_params(cfg: GraphConfig, gravity_mps2: float) -> gtsam.PreintegrationCombinedParams:
    """GTSAM combined-IMU parameters from the datasheet sigmas of ``cfg``.

    Args:
        gravity_mps2: magnitude [m/s^2] of gravity along world -z (``MakeSharedU``: a level,
            stationary IMU reads ``+g`` on z). Pass 0 for data with gravity removed.

    GTSAM takes continuous-time covariances: density^2 [(m/s^2)^2/Hz] for the white noise and
    random-walk^2 for the biases; it discretises them with the actual sample intervals.
    """
    if not np.isfinite(gravity_mps2) or gravity_mps2 < 0.0:
        raise ValueError(f"gravity_mps2: expected a finite magnitude >= 0 [m/s^2], got {gravity_mps2}")
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(float(gravity_mps2))
    I3 = np.eye(3)
    params.setAccelerometerCovariance(cfg.accel_noise_density**2 * I3)
    params.setGyroscopeCovariance(cfg.gyro_noise_density**2 * I3)
    params.setIntegrationCovariance(cfg.integration_sigma**2 * I3)
    params.setBiasAccCovariance(cfg.accel_bias_random_walk**2 * I3)
    params.setBiasOmegaCovariance(cfg.gyro_bias_random_walk**2 * I3)
    return params


def make_bias(bias: np.ndarray) -> gtsam.imuBias.ConstantBias:
    """``[acc (3) m/s^2, gyro (3) rad/s]`` (6,) -> GTSAM bias."""
    bias = np.asarray(bias, dtype=float)
    if bias.shape != (6,) or not np.all(np.isfinite(bias)):
        raise ValueError(f"IMU bias: expected 6 finite numbers [acc m/s^2, gyro rad/s], got {bias}")
    return gtsam.imuBias.ConstantBias(bias[:3], bias[3:])


def preintegrate(samples: ImuSamples, t0_us: int, t1_us: int, bias: np.ndarray | gtsam.imuBias.ConstantBias,
                 params: gtsam.PreintegrationCombinedParams,
                 max_gap_us: int = 50_000) -> gtsam.PreintegratedCombinedMeasurements:
    """Preintegrate ``samples`` over exactly ``[t0_us, t1_us]`` (midpoint rule).

    The interval is cut at ``t0_us``, ``t1_us`` and every sample stamp in between, so the
    integrated time is exactly ``(t1_us - t0_us) * 1e-6`` s. Each piece integrates the reading
    linearly interpolated at its middle: holding sample k over ``[t_k, t_k+1)`` instead lags
    the motion by half a sample period (2.5 ms at 200 Hz), which made the factor ~1.8x
    overconfident on real motion. A first sample up to ``max_gap_us`` after ``t0_us`` is held
    backwards, a last one up to ``max_gap_us`` before ``t1_us`` forwards.

    Raises:
        ValueError: ``t1_us <= t0_us``, samples that do not cover the interval, or a gap between
            samples longer than ``max_gap_us``.
    """
    t0_us, t1_us = int(t0_us), int(t1_us)
    if t1_us <= t0_us:
        raise ValueError(f"preintegrate: expected t1_us > t0_us, got t0_us={t0_us}, t1_us={t1_us}")
    t = samples.t_us
    if t[0] - t0_us > max_gap_us or t1_us - t[-1] > max_gap_us:
        raise ValueError(f"IMU samples span [{int(t[0])}, {int(t[-1])}] us but the interval "
                         f"[{t0_us}, {t1_us}] us needs them within {max_gap_us} us of both ends")
    # Indices of the sample holding at t0 and of samples strictly inside (t0, t1).
    first = max(int(np.searchsorted(t, t0_us, side="right")) - 1, 0)
    last = int(np.searchsorted(t, t1_us, side="left"))  # exclusive
    edges = np.concatenate([[t0_us], t[first + 1:last], [t1_us]]).astype(np.int64)
    gaps = np.diff(edges)
    if np.any(gaps > max_gap_us):
        k = int(np.argmax(gaps))
        raise ValueError(f"IMU gap of {int(gaps[k])} us after t={int(edges[k])} us exceeds "
                         f"max {max_gap_us} us")
    if not isinstance(bias, gtsam.imuBias.ConstantBias):
        bias = make_bias(bias)
    pim = gtsam.PreintegratedCombinedMeasurements(params, bias)
    mid_us = 0.5 * (edges[:-1] + edges[1:])
    t_s = t.astype(np.float64)
    acc = np.stack([np.interp(mid_us, t_s, samples.acc_b[:, c]) for c in range(3)], axis=1)
    omega = np.stack([np.interp(mid_us, t_s, samples.omega_b[:, c]) for c in range(3)], axis=1)
    for n, dt_us in enumerate(gaps):
        if dt_us == 0:
            continue
        pim.integrateMeasurement(acc[n], omega[n], dt_us / US_PER_S)
    return pim
