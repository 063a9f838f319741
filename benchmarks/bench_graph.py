"""Factor-graph timing: incremental update latency per 4 Hz frame and batch solve time.

Prints, for IMU (200 Hz) + learned between factors (+ 1 Hz GNSS), the per-frame latency of
``IncrementalSmoother.add_state`` (full ISAM2 and fixed-lag), and the batch LM solve time (plus
marginals) for ``--batch-states`` states, against the 250 ms real-time budget of 4 Hz radar.

    OMP_NUM_THREADS=1 python benchmarks/bench_graph.py [--frames 400] [--batch-states 1000] \
        [--error-correlation 0.8 --error-time-constant-s 2]   # correlated learned errors

The trajectory generator is the graph tests' perturbed-ground-truth helper (tests/graphs/).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "graphs"))
from graph_truth import gnss_fixes, make_truth, perturbed_init, pose_errors  # noqa: E402

from graphs.config import GnssAttach, GraphConfig, SolverKind  # noqa: E402
from graphs.batch import BatchSmoother, build_graph, marginal_pose_covariances, solve_batch  # noqa: E402
from graphs.incremental import IncrementalSmoother  # noqa: E402
from graphs.initial_state import InitialState  # noqa: E402
from hybrid.constants import GRAVITY_MPS2, RADAR_HZ  # noqa: E402
from hybrid.geometry import compose_relative  # noqa: E402
from hybrid.kitti import kitti_metrics  # noqa: E402
from hybrid.nees import nees  # noqa: E402
from hybrid.trajectory import Trajectory  # noqa: E402

BUDGET_MS = 1000.0 / RADAR_HZ


def _incremental(truth, fixes, cfg: GraphConfig, init) -> np.ndarray:
    fix_t = np.array([f.t_us for f in fixes])
    sm = IncrementalSmoother(cfg, GRAVITY_MPS2, init)
    lat = []
    for k in range(1, truth.t_us.size):
        lo = np.searchsorted(fix_t, truth.t_us[k - 1], side="left" if k == 1 else "right")
        hi = np.searchsorted(fix_t, truth.t_us[k], side="right")
        t0 = time.perf_counter()
        sm.add_state(int(truth.t_us[k]), truth.rel[k - 1], truth.imu, fixes[lo:hi])
        lat.append(time.perf_counter() - t0)
    return 1e3 * np.array(lat)


def accuracy() -> None:
    """The perturbed-ground-truth numbers the tests assert bounds on (same seeds)."""
    cfg = GraphConfig(solver=SolverKind.BATCH)
    truth = make_truth(60.0, cfg, seed=8)
    init = perturbed_init(truth, cfg, seed=9)
    res = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, truth.imu, [], init)
    open_loop = compose_relative(init.T_w_b, np.array([m.T_i_j for m in truth.rel]))
    gt = Trajectory(truth.t_us, truth.T_w_b)
    print(f"600 m drive, KITTI t_err: open loop {kitti_metrics(gt, Trajectory(truth.t_us, open_loop)).t_err_pct:.3f} %, "
          f"smoothed (relative + IMU) {kitti_metrics(gt, Trajectory(res.t_us, res.T_w_b)).t_err_pct:.3f} %")
    values = []
    for seed in range(6):
        truth = make_truth(10.0, cfg, seed=10 + seed)
        init = perturbed_init(truth, cfg, seed=100 + seed)
        res = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, truth.imu, [], init)
        values.append(nees(pose_errors(res.T_w_b, truth.T_w_b), res.cov_rot_trans))
    print(f"mean NEES of marginal pose covariances (6 dof, 6 runs): {np.mean(values):.2f}")
    arm = np.array([0.0, 1.0, 1.5])
    for attach in GnssAttach:
        gcfg = GraphConfig(solver=SolverKind.BATCH, gnss_attach=attach, gnss_lever_arm_m=tuple(arm),
                           prior_pos_sigma_m=10.0, prior_rot_sigma_rad=0.05)
        truth = make_truth(60.0, gcfg, seed=5, rel_cov_scale=4.0)
        offset = 0.0 if attach is GnssAttach.NEAREST_STATE else 0.1
        fixes = gnss_fixes(truth, 1.0, 1.5, seed=6, offset_s=offset, lever_arm_b=arm)
        init = InitialState.make(0, truth.T_w_b[0])
        res = BatchSmoother(gcfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, None, fixes, init)
        open_loop = compose_relative(init.T_w_b, np.array([m.T_i_j for m in truth.rel]))
        rmse = [np.sqrt(np.mean(np.sum((T[:, :3, 3] - truth.T_w_b[:, :3, 3]) ** 2, axis=1)))
                for T in (open_loop, res.T_w_b)]
        print(f"GNSS 1 Hz sigma 1.5 m ({attach.value}): position RMSE open loop {rmse[0]:.2f} m, "
              f"smoothed {rmse[1]:.2f} m")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=400, help="4 Hz frames for the incremental run")
    ap.add_argument("--batch-states", type=int, default=1000)
    ap.add_argument("--lag-s", type=float, default=10.0, help="fixed-lag window [s]")
    ap.add_argument("--no-gnss", action="store_true")
    ap.add_argument("--accuracy", action="store_true", help="also print the accuracy numbers")
    ap.add_argument("--error-correlation", type=float, default=0.0,
                    help="graph.learned_error_correlation (0: independent learned factors)")
    ap.add_argument("--error-time-constant-s", type=float, default=2.0,
                    help="graph.learned_error_time_constant_s")
    args = ap.parse_args()
    if args.accuracy:
        accuracy()

    cfg = GraphConfig(learned_error_correlation=args.error_correlation,
                      learned_error_time_constant_s=args.error_time_constant_s)
    if args.error_correlation > 0:
        print(f"learned errors: share {args.error_correlation:g} correlated, "
              f"time constant {args.error_time_constant_s:g} s")
    print(f"budget per 4 Hz frame: {BUDGET_MS:.0f} ms; IMU 200 Hz, between factors"
          f"{'' if args.no_gnss else ', GNSS 1 Hz'}")
    truth = make_truth(args.frames / RADAR_HZ, cfg, seed=1)
    fixes = [] if args.no_gnss else gnss_fixes(truth, 1.0, 1.5, seed=2)
    init = perturbed_init(truth, cfg, seed=3)
    print(f"{'run':<40}{'median ms':>10}{'p95 ms':>10}{'max ms':>10}{'real-time':>11}")
    for name, run_cfg in (("incremental ISAM2 (full)", cfg),
                          (f"incremental fixed-lag {args.lag_s:g} s", dataclasses.replace(cfg, fixed_lag_s=args.lag_s))):
        lat = _incremental(truth, fixes, run_cfg, init)
        p50, p95, mx = np.median(lat), np.percentile(lat, 95), lat.max()
        print(f"{name + f' ({lat.size} frames)':<40}{p50:>10.2f}{p95:>10.2f}{mx:>10.2f}"
              f"{'yes' if p95 < BUDGET_MS else 'NO':>11}")

    truth = make_truth((args.batch_states - 1) / RADAR_HZ, cfg, seed=4)
    fixes = [] if args.no_gnss else gnss_fixes(truth, 1.0, 1.5, seed=5)
    init = perturbed_init(truth, cfg, seed=6)
    bcfg = dataclasses.replace(cfg, solver=SolverKind.BATCH)
    t0 = time.perf_counter()
    graph, values = build_graph(truth.t_us, truth.rel, truth.imu, fixes, init, bcfg, GRAVITY_MPS2)
    t1 = time.perf_counter()
    result = solve_batch(graph, values, bcfg)
    t2 = time.perf_counter()
    marginal_pose_covariances(graph, result, truth.t_us.size)
    t3 = time.perf_counter()
    print(f"batch {truth.t_us.size} states ({graph.size()} factors): build {1e3 * (t1 - t0):.0f} ms, "
          f"LM solve {1e3 * (t2 - t1):.0f} ms, marginals {1e3 * (t3 - t2):.0f} ms "
          f"(sequence length {truth.t_us.size / RADAR_HZ:.0f} s; LM from the composed relative poses)")
    # The whole batch smoother with each start (graph.batch_init, batch_init_lag_s), marginals
    # included.
    for start, lag_s in (("composed", 0.0), ("incremental", 0.0), ("incremental", args.lag_s)):
        t0 = time.perf_counter()
        BatchSmoother(dataclasses.replace(bcfg, batch_init=start, batch_init_lag_s=lag_s),
                      GRAVITY_MPS2).solve(truth.t_us, truth.rel, truth.imu, fixes, init)
        print(f"BatchSmoother.solve, batch_init={start}, batch_init_lag_s={lag_s:g}: "
              f"{1e3 * (time.perf_counter() - t0):.0f} ms")


if __name__ == "__main__":
    main()
