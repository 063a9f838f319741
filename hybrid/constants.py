"""Physical and dataset constants, each defined once, so that no two modules can disagree on one."""
from __future__ import annotations

# Standard gravity [m/s^2] (CGPM 1901). The only gravity constant in the project.
GRAVITY_MPS2 = 9.80665
US_PER_S = 1_000_000  # stamps are int64 microseconds

# --- Boreas sensor rates (DESIGN §4) ---
RADAR_HZ = 4.0
CAMERA_HZ = 10.0
IMU_HZ = 200.0
GT_HZ = 200.0  # gps_post_process.csv

# --- Boreas Navtech radar polar PNG layout (DESIGN §4) ---
RADAR_AZIMUTHS = 400
RADAR_ENCODER_SIZE = 5600  # azimuth [rad] = count * 2*pi / 5600 = count * pi / 2800
RADAR_META_COLS = 11  # 0-7 int64 us stamp, 8-9 uint16 encoder count, 10 valid flag
RADAR_VALID_FLAG = 255
RADAR_RANGE_BINS = 3360
RADAR_RANGE_RES_M = 0.0596  # before 2021-09-21
RADAR_RANGE_RES_NEW_M = 0.04381  # from 2021-09-21
RADAR_RANGE_OFFSET_M = -0.31  # range = bin * res + offset
RADAR_MIN_RANGE_M = 2.5  # first round(2.5 / res) bins are zeroed by convention
RADAR_RES_CHANGE_DATE = "2021-09-21"

# Boreas precomputed cartesian radar defaults
RADAR_CART_RES_M = 0.2384
RADAR_CART_PX = 640

# Camera native size (Boreas Blackfly S): width x height
CAMERA_NATIVE_WH = (2448, 2048)

# Segment lengths of the KITTI odometry metric [m]
KITTI_LENGTHS_M = (100, 200, 300, 400, 500, 600, 700, 800)

# Weather of named Boreas sequences (from the RaCI-Net paper; DESIGN §4)
KNOWN_WEATHER = {
    "boreas-2020-11-26-13-58": "overcast",
    "boreas-2021-01-19-15-08": "cloudy",
    "boreas-2021-01-26-11-22": "snow",
    "boreas-2021-04-29-15-55": "rain",
    "boreas-2021-06-03-16-00": "sunny",
}

# Weathers the simulator and the evaluation know
WEATHERS = ("sunny", "overcast", "cloudy", "snow", "rain", "night", "glare", "fog")

# --- simulator limits checked at the command line ---
SIM_MAX_STRENGTH = 2.0  # weather strength: 0 none .. 1 default .. 2 extreme
SIM_MAX_PROCEDURAL_LENGTH_M = 100_000.0  # a procedural drive of 100 km is ~2.5 h of sensor data

# --- physically plausible input ranges (readers and the streaming estimator reject the rest) ---
# Stamps: microseconds, since the Unix epoch (Boreas) or since the start of a recording, so
# from 0 up to 2100-01-01 in epoch time. A larger stamp is a unit mistake (ns read as us) or
# garbage; past ~2**53 us it no longer survives a float64 round trip in the graph.
MIN_STAMP_US = 0
MAX_STAMP_US = 4_102_444_800_000_000  # 2100-01-01T00:00:00Z
# IMU: a road vehicle's specific force stays within a few g (potholes ~5 g) and its rates within
# a few rad/s; MEMS full scales are 16 g and 2000 deg/s (35 rad/s). Beyond these the value is a
# unit mistake (deg/s for rad/s is within range only below 57 deg/s) or a corrupt row.
MAX_IMU_ACC_MPS2 = 16.0 * GRAVITY_MPS2
MAX_IMU_GYRO_RPS = 35.0
# What a road vehicle sustains over a quarter second (hybrid/data/plausibility.py): yaw rates
# stay below ~1.5 rad/s even in a skid, roll/pitch rates far below; the specific force stays
# within ~1.5 g of gravity (hard braking ~1 g, cornering ~1 g). Potholes exceed these only for
# milliseconds, which the quarter-second mean removes.
SUSTAINED_WINDOW_S = 0.25
MAX_SUSTAINED_GYRO_RPS = 3.0
MAX_SUSTAINED_ACC_MPS2 = 3.0 * GRAVITY_MPS2
# Gravity seen by the accelerometer over the first seconds: |mean specific force| within 25 %
# of g, pointing up within 35 degrees (a parked car on a steep ramp) in the body frame (z up).
GRAVITY_CHECK_S = 2.0
GRAVITY_NORM_TOL = 0.25
GRAVITY_MAX_TILT_DEG = 35.0
# Radar: spinning automotive radars turn at 4 Hz (Boreas' Navtech, the simulator) and none
# faster than 20 Hz, so two scans closer than 50 ms are one scan written twice.
MIN_RADAR_INTERVAL_S = 0.05
# A scan whose power is non-zero in under 1 % of its cells, or nearly constant (std below one
# 8-bit level), carries no returns: a dead sensor or a zeroed message, not weather (the heaviest
# simulated fog keeps ~80 % of cells non-zero).
MIN_RADAR_NONZERO_FRACTION = 0.01
MIN_RADAR_POWER_STD = 1.0
# Positions (poses, GNSS): |ENU/UTM coordinate| within 1e7 m (UTM northings reach ~1e7 m).
MAX_ABS_POSITION_M = 1.0e7
# Velocities of ground truth: a car below 100 m/s (360 km/h).
MAX_SPEED_MPS = 100.0
# GNSS sigma: above 1 km a fix carries no position information.
MAX_GNSS_SIGMA_M = 1000.0
