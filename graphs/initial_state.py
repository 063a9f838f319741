"""The first state of a graph: its pose, velocity and IMU bias, and how sure the velocity is."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from graphs.types import check_finite, check_pose, check_shape


@dataclass(frozen=True)
class InitialState:
    """The first state: ``T_w_b`` (4, 4), ``vel_w`` (3,) [m/s], ``bias`` (6,) ``[acc, gyro]``.

    ``vel_sigma_mps``: the sigma of the velocity prior when the caller knows how good ``vel_w``
    is (e.g. derived from a relative pose); None: ``graph.prior_vel_sigma_mps``.
    """

    t_us: int
    T_w_b: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    vel_sigma_mps: Optional[float] = None

    @staticmethod
    def make(t_us: int, T_w_b: np.ndarray, vel_w: Optional[np.ndarray] = None,
             bias: Optional[np.ndarray] = None, vel_sigma_mps: Optional[float] = None) -> "InitialState":
        T = check_pose("initial pose T_w_b", T_w_b)
        v = np.zeros(3) if vel_w is None else np.asarray(vel_w, dtype=float)
        b = np.zeros(6) if bias is None else np.asarray(bias, dtype=float)
        check_shape("initial vel_w [m/s]", v, (3,))
        check_shape("initial bias [acc m/s^2, gyro rad/s]", b, (6,))
        check_finite("initial vel_w [m/s]", v)
        check_finite("initial bias", b)
        if vel_sigma_mps is not None and not (np.isfinite(vel_sigma_mps) and vel_sigma_mps > 0):
            raise ValueError(f"initial velocity sigma: expected a finite number > 0 m/s, got {vel_sigma_mps}")
        return InitialState(int(t_us), T, v, b, None if vel_sigma_mps is None else float(vel_sigma_mps))
