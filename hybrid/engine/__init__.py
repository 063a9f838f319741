"""The estimation engine: sensor messages -> network relative poses -> factor graph -> poses.

``Estimator`` (streaming, :mod:`hybrid.engine.estimator`) is the one engine; :mod:`replay`
pushes a recorded sequence through it, :mod:`smoothing` holds the graph pieces it shares with
the batch solve. Exported lazily so that ``import hybrid.engine`` stays light.
"""
_LAZY = {"Estimator": "hybrid.engine.estimator", "EstimatorOptions": "hybrid.engine.estimator",
         "PoseEstimate": "hybrid.engine.estimator"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hybrid.engine' has no attribute {name!r}")
