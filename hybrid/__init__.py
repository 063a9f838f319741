"""raci-hybrid: RaCI-Net learned odometry + GTSAM smoothing for radar/camera/IMU in bad weather."""
__version__ = "0.1.0"

# Exported lazily so that ``import hybrid`` stays light (no torch, no gtsam).
_LAZY = {"Estimator": "hybrid.engine.estimator", "EstimatorOptions": "hybrid.engine.estimator",
         "PoseEstimate": "hybrid.engine.estimator"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hybrid' has no attribute {name!r}")
