"""Regenerate ``tests/fixtures/pyboreas_values.json``: the Boreas devkit's own numbers on the
project's trajectory files.

    PYTHONPATH=. python benchmarks/pyboreas_values.py [--interop-python /work/venv-interop/bin/python]

1. A drifted radar-frame prediction of the small simulated sequence in
   ``tests/fixtures/pyboreas_sim/`` (its pose files and calibration only; ``--simulate``
   recreates them with ``hybrid simulate``) is evaluated by :func:`hybrid.metrics.evaluate_trajectory`
   and written by :meth:`~hybrid.metrics.OdometryResult.write_trajectories`.
2. ``benchmarks/pyboreas_eval.py`` runs in the interop venv (asrl-pyboreas, evo) on those
   files — ``kitti_2d/drifted_radar.txt`` (dim 2), ``kitti_3d/drifted_applanix.txt`` (dim 3),
   ``evo_ape tum gt/drifted_radar.tum drifted_radar.tum -a`` — and on the real devkit fixture
   ``boreas-demo/pred/3d/boreas-2021-08-05-13-34.txt`` (dim 3); the same drift applied to
   the real drive's radar poses (7.9 km: pyboreas' ``compute_kitti_metrics`` itself runs).
3. The devkit's values and the project's are printed side by side; the devkit's are written
   to the JSON, which ``tests/test_metrics.py`` compares the project's numbers with (1e-3 relative).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from hybrid.data.calib import read_calibration  # noqa: E402
from hybrid.data.poses import read_pose_csv  # noqa: E402
from hybrid.geometry import compose_relative, make_pose, relative, so3_exp  # noqa: E402
from hybrid.metrics import OdometryResult, evaluate_prediction_file, evaluate_trajectory  # noqa: E402
from hybrid.trajectory import Trajectory  # noqa: E402

FIXTURES = REPO / "tests" / "fixtures"
SIM_ROOT = FIXTURES / "pyboreas_sim"
SIM_TRAJECTORY = "boreas-demo:boreas-2021-08-05-13-34:300:260"  # real Boreas motion: true roll and pitch
SIM_SEED = 5
SIM_WEATHER = "sunny"
DEMO = Path("/work/shared/boreas-demo")
DEMO_SEQ = "boreas-2021-08-05-13-34"
VALUES_JSON = FIXTURES / "pyboreas_values.json"
POSE_FILES = ("applanix/radar_poses.csv", "applanix/lidar_poses.csv", "applanix/camera_poses.csv")


def sim_sequence() -> Path:
    """The committed simulated sequence folder (pose files and calibration)."""
    dirs = sorted(p for p in SIM_ROOT.iterdir() if p.is_dir())
    if len(dirs) != 1:
        raise SystemExit(f"{SIM_ROOT}: expected one sequence folder, found {len(dirs)}")
    return dirs[0]


def simulate_fixture_sequence() -> Path:
    """Simulate the sequence and keep its pose files and calibration under ``SIM_ROOT``."""
    from hybrid.sim.config import SimConfig
    from hybrid.sim.writer import simulate_sequence

    with tempfile.TemporaryDirectory() as tmp:
        seq = simulate_sequence(Path(tmp), SIM_TRAJECTORY, SIM_WEATHER, SIM_SEED, SimConfig())
        shutil.rmtree(SIM_ROOT, ignore_errors=True)
        dst = SIM_ROOT / seq.name
        for rel in POSE_FILES:
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(seq / rel, dst / rel)
        shutil.copytree(seq / "calib", dst / "calib")
    return dst


def drifted_prediction(seq: Path, seed: int = 0) -> tuple[Trajectory, Trajectory, np.ndarray]:
    """``(prediction, ground_truth, T_applanix_radar)``: the radar-frame ground truth at the radar
    stamps, and a prediction that composes its relative poses with seeded errors (1 % scale,
    2 cm translation, 0.03 / 0.11 deg roll-pitch / yaw per frame) from the identity, so in
    another world frame than the ground truth."""
    table = read_pose_csv(seq / "applanix/radar_poses.csv")
    gt = Trajectory(table.t_us, table.T_enu_sensor)
    rel = relative(gt.T_world_sensor[:-1], gt.T_world_sensor[1:])
    rng = np.random.default_rng(seed)
    n = rel.shape[0]
    noise_R = so3_exp(rng.normal(0.0, [5e-4, 5e-4, 2e-3], (n, 3)))
    noise_t = rng.normal(0.0, 0.02, (n, 3))
    rel_pred = make_pose(rel[:, :3, :3] @ noise_R, 1.01 * rel[:, :3, 3] + noise_t)
    pred = Trajectory(gt.t_us, compose_relative(np.eye(4), rel_pred))
    return pred, gt, read_calibration(seq / "calib").T_applanix_radar


def evaluate_drifted(seq: Path, out: Path) -> OdometryResult:
    """The project's evaluation of the drifted prediction; writes its files under ``out``."""
    pred, gt, T_applanix_radar = drifted_prediction(seq)
    result = evaluate_trajectory("drifted", pred, seq, T_applanix_radar, ground_truth=gt)
    result.write_trajectories(out)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--interop-python", default="/work/venv-interop/bin/python",
                    help="python of a venv with asrl-pyboreas and evo")
    ap.add_argument("--simulate", action="store_true", help="re-simulate the fixture sequence")
    ap.add_argument("--out", type=Path, default=VALUES_JSON)
    args = ap.parse_args()
    seq = simulate_fixture_sequence() if args.simulate else sim_sequence()
    with tempfile.TemporaryDirectory() as tmp:
        traj, traj_demo = Path(tmp) / "trajectories", Path(tmp) / "demo_trajectories"
        ours = evaluate_drifted(seq, traj)
        ours_demo = evaluate_drifted(DEMO / "gt" / DEMO_SEQ, traj_demo)
        cases = [
            {"name": "sim_kitti_2d", "kind": "kitti", "dim": 2, "sequence_root": str(seq.parent),
             "sequence": seq.name, "pred": str(traj / "kitti_2d/drifted_radar.txt"),
             "gt_file": str(traj / "kitti_2d/gt/drifted_radar.txt")},
            {"name": "sim_kitti_3d", "kind": "kitti", "dim": 3, "sequence_root": str(seq.parent),
             "sequence": seq.name, "pred": str(traj / "kitti_3d/drifted_applanix.txt"),
             "gt_file": str(traj / "kitti_3d/gt/drifted_applanix.txt")},
            {"name": "sim_ape", "kind": "ape", "ref": str(traj / "gt/drifted_radar.tum"),
             "est": str(traj / "drifted_radar.tum")},
            {"name": "demo_radar_kitti_2d", "kind": "kitti", "dim": 2, "sequence_root": str(DEMO / "gt"),
             "sequence": DEMO_SEQ, "pred": str(traj_demo / "kitti_2d/drifted_radar.txt"),
             "gt_file": str(traj_demo / "kitti_2d/gt/drifted_radar.txt")},
            {"name": "demo_radar_kitti_3d", "kind": "kitti", "dim": 3, "sequence_root": str(DEMO / "gt"),
             "sequence": DEMO_SEQ, "pred": str(traj_demo / "kitti_3d/drifted_applanix.txt"),
             "gt_file": str(traj_demo / "kitti_3d/gt/drifted_applanix.txt")},
            {"name": "demo_kitti_3d", "kind": "kitti", "dim": 3, "sequence_root": str(DEMO / "gt"),
             "sequence": DEMO_SEQ, "pred": str(DEMO / f"pred/3d/{DEMO_SEQ}.txt")},
        ]
        spec = Path(tmp) / "spec.json"
        spec.write_text(json.dumps({"cases": cases}))
        run = subprocess.run([args.interop_python, str(REPO / "benchmarks/pyboreas_eval.py"), str(spec)],
                             capture_output=True, text=True, check=False)
        if run.returncode:
            raise SystemExit(f"pyboreas_eval failed:\n{run.stderr}")
        devkit = json.loads(run.stdout)
    demo = evaluate_prediction_file(DEMO / f"pred/3d/{DEMO_SEQ}.txt", DEMO / f"gt/{DEMO_SEQ}", "3d")
    project = {"sim_kitti_2d": ours.kitti("2d"), "sim_kitti_3d": ours.kitti("3d"),
               "demo_radar_kitti_2d": ours_demo.kitti("2d"), "demo_radar_kitti_3d": ours_demo.kitti("3d"),
               "demo_kitti_3d": demo.kitti}
    print(f"{'case':<20} {'devkit t_err %':>15} {'project':>12} {'devkit r deg/m':>15} {'project':>12}")
    for name, k in project.items():
        d = devkit[name]
        print(f"{name:<20} {d['t_err_pct']:15.6f} {k.t_err_pct:12.6f} {d['r_err_deg_per_m']:15.7f} "
              f"{k.r_err_deg_per_m:12.7f}")
    print(f"{'sim_ape':<20} evo {devkit['sim_ape']['ape_rmse_m']:.6f} m, project {ours.ate.rmse_m:.6f} m")
    versions = subprocess.run([args.interop_python, "-c", "import importlib.metadata as m;"
                               "print(m.version('asrl-pyboreas'), m.version('evo'))"],
                              capture_output=True, text=True, check=True).stdout.split()
    record = {"generated_by": "PYTHONPATH=. python benchmarks/pyboreas_values.py",
              "asrl_pyboreas": versions[0], "evo": versions[1],
              "sim_sequence": f"tests/fixtures/pyboreas_sim/{seq.name}", "sim_prediction":
              "benchmarks/pyboreas_values.py:drifted_prediction(seed=0)", **devkit}
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
