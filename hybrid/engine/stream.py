"""Any time-ordered iterable of sensor messages through the engine.

The sources (:mod:`hybrid.messages`: a Boreas folder, a ROS bag, a user's generator) only
yield messages; this is the one place that hands each to the :class:`~hybrid.engine.estimator.
Estimator` method of its ``kind``. A new sensor adds its message type, its entry in
:data:`PUSH` and its ``push_*`` method.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable, Iterator, Optional

from hybrid.engine.estimate import PoseEstimate
from hybrid.errors import DataError

# message kind -> how the estimator takes it
PUSH: dict[str, Callable[[Any, Any], list[PoseEstimate]]] = {
    "imu": lambda est, m: est.push_imu(m.t_us, m.omega_b, m.acc_b),
    "gnss": lambda est, m: est.push_gnss(m.t_us, m.pos_enu, m.sigma_m),
    "radar": lambda est, m: est.push_radar(m.t_us, m.scan),
    "camera": lambda est, m: est.push_camera(m.t_us, m.rgb),
}


def push_message(est: Any, msg: Any) -> list[PoseEstimate]:
    """``msg`` into ``est``; the estimates that became available.

    Raises:
        DataError: a message of no known kind (and whatever the push raises).
    """
    push = PUSH.get(getattr(msg, "kind", None))
    if push is None:
        raise DataError(f"message {type(msg).__name__} at t={getattr(msg, 't_us', '?')} us: kind "
                        f"{getattr(msg, 'kind', None)!r}, expected one of {', '.join(PUSH)}")
    return push(est, msg)


def estimates(est: Any, messages: Iterable[Any]) -> Iterator[PoseEstimate]:
    """The estimates of ``messages`` pushed into ``est`` in order, each as soon as it is
    available, then those of ``est.flush()`` (the end of the stream)."""
    for msg in messages:
        yield from push_message(est, msg)
    yield from est.flush()


def run_messages(est: Any, messages: Iterable[Any],
                 on_estimates: Optional[Callable[[list[PoseEstimate]], None]] = None
                 ) -> list[PoseEstimate]:
    """Every message of ``messages`` into ``est`` in order, then ``est.flush()``; returns every
    estimate. ``on_estimates`` sees each push's estimates (a progress bar)."""
    out: list[PoseEstimate] = []
    for msg in messages:
        got = push_message(est, msg)
        out += got
        if on_estimates is not None:
            on_estimates(got)
    return out + est.flush()
