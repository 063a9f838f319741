"""What the field's tools read from our files; runs in the interop venv (pyboreas, evo, numpy only).

Not a test module and not a project module: it imports nothing of the project, so every value
it reports is the devkit's own reading. The tests in this folder run it with
``$RACI_INTEROP_PYTHON`` and compare against the project's reader in the project's venv.

    python devkit_probe.py sequence ROOT SEQ OUT.npz   # pyboreas.data.sequence.Sequence
    python devkit_probe.py kitti PRED.txt ROOT SEQ DIM  # pyboreas' odometry errors -> JSON
"""
from __future__ import annotations

import contextlib
import io
import json
import sys

import numpy as np


def probe_sequence(root: str, seq_id: str, out_npz: str) -> None:
    """Open the sequence as a devkit user does and load every radar and camera frame."""
    from pyboreas.data.sequence import Sequence

    seq = Sequence(root, [seq_id])
    radar_t, radar_az_t, radar_az, radar_res, radar_shape, radar_sum, radar_peak, radar_T = \
        [], [], [], [], [], [], [], []
    first_polar = None
    for i, frame in enumerate(seq.radar_frames):
        frame.load_data()
        radar_t.append(frame.timestamp_micro)
        radar_az_t.append(np.asarray(frame.timestamps).reshape(-1))
        radar_az.append(np.asarray(frame.azimuths).reshape(-1))
        radar_res.append(frame.resolution)
        radar_shape.append(frame.polar.shape)
        radar_sum.append(float(np.sum(frame.polar, dtype=np.float64)))
        radar_peak.append(np.argmax(frame.polar, axis=1))
        radar_T.append(frame.pose)
        if i == 0:
            first_polar = np.asarray(frame.polar, np.float32).copy()
        frame.unload_data()
    cam_t, cam_shape, cam_T = [], [], []
    first_img = None
    for i, frame in enumerate(seq.camera_frames):
        frame.load_data()
        cam_t.append(frame.timestamp_micro)
        cam_shape.append(frame.img.shape)
        cam_T.append(frame.pose)
        if i == 0:
            first_img = np.asarray(frame.img).copy()
        frame.unload_data()
    c = seq.calib
    np.savez(out_npz, radar_t=np.array(radar_t, np.int64), radar_az_t=np.stack(radar_az_t),
             radar_az=np.stack(radar_az), radar_res=np.array(radar_res),
             radar_shape=np.array(radar_shape), radar_sum=np.array(radar_sum),
             radar_peak=np.stack(radar_peak), radar_T=np.stack(radar_T), first_polar=first_polar,
             cam_t=np.array(cam_t, np.int64), cam_shape=np.array(cam_shape), cam_T=np.stack(cam_T),
             first_img=first_img, T_applanix_lidar=c.T_applanix_lidar, T_radar_lidar=c.T_radar_lidar,
             T_camera_lidar=c.T_camera_lidar, P0=c.P0)


def probe_kitti(pred: str, root: str, seq_id: str, dim: int) -> dict:
    """pyboreas' KITTI drift of ``pred`` under protocol ``dim`` (2: radar SE(2), 3: Applanix).

    pyboreas' ground truth (``get_sequence_poses_gt``, cropped to the camera span for 3D) is
    restricted to the prediction's stamps, then ``calc_sequence_errors`` with the protocol's
    step; the drift is the mean over all segments, as ``get_stats`` averages them
    (``compute_kitti_metrics`` also divides per length, which fails on drives under 800 m).
    """
    from pyboreas.utils.odometry import calc_sequence_errors, get_sequence_poses_gt, read_traj_file

    T_pred, t_pred = read_traj_file(pred)
    with contextlib.redirect_stdout(io.StringIO()):
        T_gt, t_gt, _, _ = get_sequence_poses_gt(root, [seq_id + ".txt"], dim)
    # pyboreas returns the pose-file stamps as read (µs for 16 digits).
    t_gt = np.array([int(t) // 1000 if int(t) > 10**17 else int(t) for t in t_gt])
    index = {int(t): i for i, t in enumerate(t_gt)}
    missing = [int(t) for t in t_pred if int(t) not in index]
    if missing:
        raise SystemExit(f"{pred}: {len(missing)} stamps are not ground-truth stamps, e.g. {missing[0]}")
    T_gt = [T_gt[index[int(t)]] for t in t_pred]
    err, _ = calc_sequence_errors(T_gt, T_pred, 10 if dim == 3 else 4)
    if not err:
        raise SystemExit(f"{pred}: no 100 m segment")
    return {"t_err_pct": 100.0 * float(np.mean([e[2] for e in err])),
            "r_err_deg_per_m": float(np.degrees(np.mean([e[1] for e in err]))),
            "n_segments": len(err), "n_poses": len(T_gt)}


def main(argv: list[str]) -> None:
    if argv[0] == "sequence":
        probe_sequence(argv[1], argv[2], argv[3])
    elif argv[0] == "kitti":
        json.dump(probe_kitti(argv[1], argv[2], argv[3], int(argv[4])), sys.stdout)
    else:
        raise SystemExit(f"unknown probe {argv[0]!r}")


if __name__ == "__main__":
    main(sys.argv[1:])
