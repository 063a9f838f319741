"""raci-hybrid: RaCI-Net learned odometry + GTSAM smoothing for radar/camera/IMU in bad weather."""
__version__ = "0.1.0"
