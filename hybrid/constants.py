"""Physical and dataset constants, each defined once (house rule 9)."""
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
