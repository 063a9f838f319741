"""ROS messages <-> the project's sensor types (``rosbags`` message classes, ROS 1 or ROS 2).

Stamps: ``header.stamp`` carries the sensor stamp; the project's µs stamps are exact in it
(``sec``, ``nanosec = µs * 1000``), and a bag read back rounds ns to the nearest µs.

* IMU: ``sensor_msgs/Imu`` angular velocity [rad/s] and linear acceleration [m/s^2] in the
  message's frame (specific force, gravity included, as ROS drivers publish it); orientation
  unknown (``orientation_covariance[0] = -1``).
* Camera: ``sensor_msgs/Image`` (rgb8, bgr8, mono8) or ``CompressedImage`` (png, jpeg) -> RGB.
* Radar: ``sensor_msgs/Image`` mono8, ``height`` azimuths x ``width = 11 + bins``, exactly the
  pixel rows of the Boreas polar PNG (:func:`hybrid.data.radar.radar_scan_pixels`).
* GNSS: ``sensor_msgs/NavSatFix`` latitude/longitude/altitude <-> UTM easting/northing/altitude
  (:mod:`hybrid.ros.utm`); ``position_covariance`` is diagonal in ENU, as ROS defines it.
* Estimates: ``nav_msgs/Odometry``; :func:`ros_pose_covariance` turns the smoother's body-frame
  ``[rot, trans]`` covariance into ROS order ``[x y z rx ry rz]`` in the world axes.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from hybrid.data.camera import read_camera_png
from hybrid.data.radar import RadarScan, decode_radar_png, radar_scan_pixels
from hybrid.errors import DataError
from hybrid.ros.utm import from_utm, to_utm

IMU_TYPE = "sensor_msgs/msg/Imu"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
NAVSAT_TYPE = "sensor_msgs/msg/NavSatFix"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
STRING_TYPE = "std_msgs/msg/String"
_COV_DIAGONAL_KNOWN = 2


def stamp_us(msg: Any) -> int:
    """``header.stamp`` -> µs (nearest)."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000 + (int(st.nanosec) + 500) // 1000


def _header(store: Any, t_us: int, frame_id: str) -> Any:
    T = store.types
    stamp = T["builtin_interfaces/msg/Time"](sec=int(t_us) // 1_000_000,
                                              nanosec=(int(t_us) % 1_000_000) * 1000)
    H = T["std_msgs/msg/Header"]
    if "seq" in H.__dataclass_fields__:  # ROS 1
        return H(seq=0, stamp=stamp, frame_id=frame_id)
    return H(stamp=stamp, frame_id=frame_id)


def _vec3(store: Any, v: np.ndarray) -> Any:
    return store.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


# --- IMU ---------------------------------------------------------------------------------------

def imu_message(store: Any, t_us: int, omega: np.ndarray, acc: np.ndarray, frame_id: str) -> Any:
    T = store.types
    return T[IMU_TYPE](
        header=_header(store, t_us, frame_id),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=_vec3(store, omega), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=_vec3(store, acc), linear_acceleration_covariance=np.zeros(9))


def imu_from_message(msg: Any) -> tuple[int, np.ndarray, np.ndarray]:
    """-> (t_us, omega [rad/s] (3,), acc [m/s^2] (3,)) in the message's frame."""
    w, a = msg.angular_velocity, msg.linear_acceleration
    return stamp_us(msg), np.array([w.x, w.y, w.z], float), np.array([a.x, a.y, a.z], float)


# --- camera ------------------------------------------------------------------------------------

def image_message(store: Any, t_us: int, rgb: np.ndarray, frame_id: str) -> Any:
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    return store.types[IMAGE_TYPE](header=_header(store, t_us, frame_id), height=h, width=w,
                                   encoding="rgb8", is_bigendian=0, step=3 * w,
                                   data=rgb.reshape(-1))


def compressed_image_message(store: Any, t_us: int, png_bytes: bytes, frame_id: str) -> Any:
    """A camera PNG file's bytes as ``CompressedImage`` (format ``png``; lossless)."""
    return store.types[COMPRESSED_TYPE](header=_header(store, t_us, frame_id), format="png",
                                        data=np.frombuffer(png_bytes, np.uint8))


def rgb_from_message(msg: Any, msgtype: str, height: int | None = None,
                     width: int | None = None) -> np.ndarray:
    """Image or CompressedImage -> (H, W, 3) uint8 RGB (resized when a size is given).

    Raises:
        DataError: an encoding other than rgb8/bgr8/mono8, a size that does not match the data,
            undecodable compressed bytes.
    """
    t_us = stamp_us(msg)
    if msgtype == COMPRESSED_TYPE:
        data = bytes(np.asarray(msg.data, np.uint8))
        if not data:
            raise DataError(f"camera CompressedImage at {t_us} µs: no data")
        img = read_camera_png(data, *(_decoded_size(data) if height is None else (height, width)))
        return img
    if msgtype != IMAGE_TYPE:
        raise DataError(f"camera topic at {t_us} µs: type {msgtype}, expected {IMAGE_TYPE} or "
                        f"{COMPRESSED_TYPE}")
    enc = str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(enc)
    if channels is None:
        raise DataError(f"camera Image at {t_us} µs: encoding {msg.encoding!r}, expected rgb8, "
                        f"bgr8 or mono8")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    if step < w * channels or data.size != h * step:
        raise DataError(f"camera Image at {t_us} µs: {data.size} bytes do not hold {h}x{w} "
                        f"{enc} with step {step}")
    img = data.reshape(h, step)[:, :w * channels].reshape(h, w, channels)
    if enc == "bgr8":
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    elif enc == "mono8":
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return read_camera_png(np.ascontiguousarray(img), height or h, width or w)


def _decoded_size(data: bytes) -> tuple[int, int]:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"camera CompressedImage: corrupt or truncated ({len(data)} bytes)")
    return int(img.shape[0]), int(img.shape[1])


# --- radar -------------------------------------------------------------------------------------

def radar_message(store: Any, scan: RadarScan, frame_id: str) -> Any:
    px = radar_scan_pixels(scan)
    return store.types[IMAGE_TYPE](header=_header(store, scan.t_us, frame_id), height=px.shape[0],
                                   width=px.shape[1], encoding="mono8", is_bigendian=0,
                                   step=px.shape[1], data=px.reshape(-1))


def radar_pixels_from_message(msg: Any) -> np.ndarray:
    """The ``(A, 11 + R)`` Boreas polar rows of a radar ``sensor_msgs/Image``.

    Raises:
        DataError: not mono8 / 8UC1, or a size that does not match the data.
    """
    t_us = stamp_us(msg)
    if str(msg.encoding).lower() not in ("mono8", "8uc1"):
        raise DataError(f"radar Image at {t_us} µs: encoding {msg.encoding!r}, expected mono8 "
                        f"(the Boreas polar rows)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    if step < w or data.size != h * step:
        raise DataError(f"radar Image at {t_us} µs: {data.size} bytes do not hold {h}x{w} mono8 "
                        f"with step {step}")
    return np.ascontiguousarray(data.reshape(h, step)[:, :w])


def radar_from_message(msg: Any, range_res_m: float, expected_bins: int | None = None) -> RadarScan:
    return decode_radar_png(radar_pixels_from_message(msg), range_res_m, expected_bins)


# --- GNSS --------------------------------------------------------------------------------------

def navsatfix_message(store: Any, t_us: int, pos_utm: np.ndarray, sigma_enu_m: np.ndarray,
                      frame_id: str, zone: int, north: bool = True) -> Any:
    T = store.types
    lat, lon = from_utm(pos_utm[0], pos_utm[1], zone, north)
    status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)  # STATUS_FIX, SERVICE_GPS
    cov = np.diag(np.asarray(sigma_enu_m, float) ** 2).reshape(-1)
    return T[NAVSAT_TYPE](header=_header(store, t_us, frame_id), status=status,
                          latitude=float(lat[0]), longitude=float(lon[0]), altitude=float(pos_utm[2]),
                          position_covariance=cov, position_covariance_type=_COV_DIAGONAL_KNOWN)


def navsatfix_to_utm(msg: Any, zone: int, north: bool = True
                     ) -> tuple[int, np.ndarray, np.ndarray] | None:
    """-> (t_us, [easting, northing, altitude] [m], sigma ENU [m]), or None for a no-fix message.

    Raises:
        DataError: a fix without a usable covariance (the factor graph needs each fix's sigma).
    """
    t_us = stamp_us(msg)
    if int(msg.status.status) < 0 or not np.isfinite([msg.latitude, msg.longitude, msg.altitude]).all():
        return None
    cov = np.asarray(msg.position_covariance, float).reshape(3, 3)
    sigma = np.sqrt(np.diag(cov))
    if int(msg.position_covariance_type) == 0 or not (np.isfinite(sigma).all() and (sigma > 0).all()):
        raise DataError(f"NavSatFix at {t_us} µs: no position covariance (type "
                        f"{int(msg.position_covariance_type)}, diagonal {np.diag(cov).tolist()}); "
                        f"each fix needs its sigma")
    e, n = to_utm(msg.latitude, msg.longitude, zone, north)
    return t_us, np.array([e[0], n[0], float(msg.altitude)]), sigma


# --- estimates ---------------------------------------------------------------------------------

def ros_pose_covariance(T_w_b: np.ndarray, cov_rot_trans_body: np.ndarray) -> np.ndarray:
    """Body-frame ``[rot, trans]`` covariance (GTSAM, ``T_w_b Exp(xi)``) -> 6x6 in ROS order
    ``[x y z rx ry rz]`` about the world axes (``nav_msgs/Odometry`` pose covariance, expressed
    in ``header.frame_id``).

    To first order a body perturbation ``xi = [w, v]`` moves the position by ``R v`` and the
    attitude by ``R w`` in world axes, so ``C_ros = J C J^T`` with ``J = [[0, R], [R, 0]]``.
    """
    R = np.asarray(T_w_b, float)[:3, :3]
    J = np.zeros((6, 6))
    J[:3, 3:] = R
    J[3:, :3] = R
    C = J @ np.asarray(cov_rot_trans_body, float) @ J.T
    return 0.5 * (C + C.T)


def odometry_message(store: Any, t_us: int, T_w_b: np.ndarray, cov_rot_trans_body: np.ndarray,
                     frame_id: str, child_frame_id: str) -> Any:
    T = store.types
    q = Rotation.from_matrix(np.asarray(T_w_b, float)[:3, :3]).as_quat()  # x y z w
    p = np.asarray(T_w_b, float)[:3, 3]
    cov = ros_pose_covariance(T_w_b, cov_rot_trans_body) if np.isfinite(cov_rot_trans_body).all() \
        else np.full((6, 6), -1.0)  # not computed: ROS marks unknown covariances with -1
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                      w=float(q[3])))
    twist = T["geometry_msgs/msg/Twist"](linear=_vec3(store, np.zeros(3)),
                                         angular=_vec3(store, np.zeros(3)))
    return T[ODOMETRY_TYPE](
        header=_header(store, t_us, frame_id), child_frame_id=child_frame_id,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov.reshape(-1)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                         covariance=np.full(36, -1.0)))


def odometry_from_message(msg: Any) -> tuple[int, np.ndarray, np.ndarray]:
    """-> (t_us, T_w_b (4, 4), ROS-order covariance (6, 6))."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [p.x, p.y, p.z]
    return stamp_us(msg), T, np.asarray(msg.pose.covariance, float).reshape(6, 6)


def string_message(store: Any, text: str) -> Any:
    return store.types[STRING_TYPE](data=text)
