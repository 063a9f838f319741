"""The front-end interface: what turns one radar frame's sensor messages into a relative pose.

A front end is anything with this small interface (:class:`FrontEnd`). The engine
(:class:`hybrid.engine.estimator.Estimator`) hands it each radar scan as it arrives
(:meth:`~FrontEnd.prepare_radar`: what to keep of the scan, e.g. a cartesian image or the polar
scan itself) and, once a frame ``(k-1, k)`` is complete, the two prepared scans, the buffered
IMU and the camera choices of the two stamps (:meth:`~FrontEnd.run`). It answers with the
relative pose ``T_k-1_k`` as ``[x, y, z, roll, pitch, yaw]`` in the frame of
``data.pose_frame`` and its 6x6 covariance in that order, and states once what it measures
(:attr:`~FrontEnd.measures`: ``rotation_measured`` False when its rotation is the integrated
gyro's, ``planar`` True when it sees only the radar's plane). The bridge
(:func:`hybrid.bridge.network_to_measurement`) and the graph read nothing else of it.

Implementations: the RaCI-Net step (:class:`hybrid.engine.network_step.NetworkStep`, the
engine's default), and one file each under ``hybrid/front_ends/`` (radar ICP, KISS-ICP, the
correlation prior), chosen by name through ``hybrid.front_ends.resolve_front_end``.
:class:`RecordedFrontEnd` replays the outputs of an earlier pass (a second graph over the same
drive).
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from hybrid.data.imu import ImuData

# One front end's output for a frame: relative pose (6,) and covariance (6, 6) in network order
# [t, rpy] (frame of data.pose_frame), whether the camera pair was valid, and per-frame vectors
# to show (the network's attention masks {name: (D,)}; empty for a front end without them).
FrontEndOutput = tuple[np.ndarray, np.ndarray, bool, dict[str, np.ndarray]]


@runtime_checkable
class FrontEnd(Protocol):
    """One radar frame's messages -> relative pose + 6x6 covariance (module docstring).

    Attributes:
        name: what ``--front-end`` calls it (a checkpoint's stem for a network).
        uses_camera: the engine buffers camera images and waits for their choice per stamp.
        measures: ``{"rotation_measured": bool, "planar": bool}``, as
            :func:`hybrid.bridge.network_to_measurement` takes them.
    """

    name: str
    uses_camera: bool
    measures: dict[str, bool]

    def prepare_radar(self, t_us: int, scan: Any) -> Any:
        """What the frame assembly keeps of a pushed radar scan (a ``RadarScan`` or a cartesian
        image); raises ``DataError`` for a scan this front end cannot read."""

    def run(self, iv: Any, imu: ImuData, cameras: tuple[Any, Any]) -> FrontEndOutput:
        """The frame ``iv`` (``t0_us``, ``t1_us``, ``radar0``, ``radar1`` as prepared), the IMU
        buffered around it (body frame) and the camera choices of its two stamps (None each
        without camera)."""

    def reset(self) -> None:
        """Forget everything carried between frames (the engine restarts)."""

    def forget_state(self) -> None:
        """A radar gap or a dropped frame: the next frame does not follow the last one."""


class RecordedFrontEnd:
    """The outputs of an earlier pass of ``front_end`` over the same messages, by frame
    ``(t0_us, t1_us)``: a front end depends on the messages alone (never on the graph), so a
    second graph over the same drive reuses them instead of running it again."""

    def __init__(self, front_end: FrontEnd, recorded: dict[tuple[int, int], FrontEndOutput]) -> None:
        self.name = front_end.name
        self.uses_camera = front_end.uses_camera
        self.measures = dict(front_end.measures)
        self.recorded = recorded
        self._prepare = front_end.prepare_radar

    def prepare_radar(self, t_us: int, scan: Any) -> Any:
        return self._prepare(t_us, scan)  # the same checks of the message as the first pass

    def run(self, iv: Any, imu: ImuData, cameras: tuple[Any, Any]) -> FrontEndOutput:
        try:
            return self.recorded[(iv.t0_us, iv.t1_us)]
        except KeyError:  # the recorded pass assembled other frames: a bug, not user input
            raise RuntimeError(f"Estimator: no recorded front-end output for the frame "
                               f"[{iv.t0_us}, {iv.t1_us}] us") from None

    def reset(self) -> None:
        pass

    def forget_state(self) -> None:
        pass


def frame_dt_s(iv: Any) -> float:
    """Duration of frame ``iv`` [s]."""
    return (iv.t1_us - iv.t0_us) * 1e-6


def pose_frame_output(T_r_r1: np.ndarray, cov_t_rpy: np.ndarray, T_b_r: np.ndarray,
                      T_b_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A radar-frame relative pose ``T_r_r1`` (4, 4) as ``[t, rpy]`` (6,) of the pose frame
    (``T_p_p1 = T_p_r T_r_r1 T_r_p``) with ``cov_t_rpy`` (6, 6) stated in that frame."""
    from hybrid.geometry import inverse, pose_to_vec

    T_p_r = inverse(T_b_pose) @ T_b_r
    return pose_to_vec(T_p_r @ T_r_r1 @ inverse(T_p_r)), np.array(cov_t_rpy, dtype=float)

