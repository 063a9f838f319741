"""Streaming Estimator: agreement with the offline incremental pipeline, bad messages, reset,
degraded input (dropped radar scans, camera blackout, IMU gap), bounded buffers.

Everything is real and tiny: simulated Boreas-format sequences (tests/tiny.py sensors), an
untrained but seeded RaCI-Net saved as a checkpoint, GTSAM ISAM2.
"""
from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from hybrid.checkpoint import load_model, save_checkpoint
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError, GraphError, SyncError
from hybrid.engine.estimator import Estimator, EstimatorOptions
from hybrid.geometry import inverse, so3_log
from hybrid.engine.inference import predict_sequence
from hybrid.engine.initial_pose import gnss_start_graph, initial_pose
from hybrid.engine.smoothing import GnssOptions, gnss_fixes, move_result
from hybrid.evaluation import smooth
from hybrid.sim.faults import parse_fault_specs
from hybrid.sim.writer import simulate_sequence
from network.raci_net import RaciNet
from tiny import tiny_config, tiny_sim_config

TRAJ = "procedural:60"  # ~56 m, 39 radar scans
POS_TOL_M = 1e-4  # reached: ~4e-7 m (float32 network, chunked vs per-frame)
ROT_TOL_RAD = 1e-5  # reached: ~1e-9 rad


# ---------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def sim_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("est_sim")


def _simulate(root: Path, name: str, faults: list[str]) -> Path:
    return simulate_sequence(root, TRAJ, "sunny", 5, tiny_sim_config(),
                             faults=parse_fault_specs(faults), name=name)


@pytest.fixture(scope="module")
def clean_seq(sim_root) -> Path:
    return _simulate(sim_root, "clean", [])


@pytest.fixture(scope="module")
def drop_seq(sim_root) -> Path:
    return _simulate(sim_root, "drop", ["radar_drop:2"])


@pytest.fixture(scope="module")
def blackout_seq(sim_root) -> Path:
    return _simulate(sim_root, "blackout", ["camera_blackout:3.0:5.0:missing"])


@pytest.fixture(scope="module")
def imu_gap_seq(sim_root) -> Path:
    return _simulate(sim_root, "imugap", ["imu_gap:3.0:3.6"])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """An untrained, seeded tiny RaCI-Net saved by the real checkpoint writer."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = tiny_config()
    model = RaciNet(cfg.model)
    return save_checkpoint(tmp_path_factory.mktemp("est_ckpt") / "tiny.pt", config=cfg,
                           model_state=model.state_dict(), epoch=0, loss_weights=torch.zeros(6))


@pytest.fixture(scope="module")
def loaded(checkpoint):
    model, cfg, _ = load_model(checkpoint)
    return model, cfg


# ---------------------------------------------------------------------------------- helpers


def messages(seq: BoreasSequence, until_us: int | None = None) -> list[tuple[int, str, int]]:
    """All messages of a sequence in time order: (t_us, sensor, index)."""
    imu = seq.imu_body()
    msgs = [(int(t), 0, "imu", k) for k, t in enumerate(imu.t_us)]
    msgs += [(int(t), 1, "radar", k) for k, t in enumerate(seq.radar_stamps_us)]
    msgs += [(int(t), 2, "camera", k) for k, t in enumerate(seq.camera_stamps_us)]
    msgs.sort()
    return [(t, s, k) for t, _, s, k in msgs if until_us is None or t <= until_us]


def push(est: Estimator, seq: BoreasSequence, msg: tuple[int, str, int]) -> list:
    """Push one message as a live system would: native-size camera image, polar radar scan."""
    t_us, sensor, k = msg
    if sensor == "imu":
        imu = seq.imu_body()
        return est.push_imu(t_us, imu.omega[k], imu.acc[k])
    if sensor == "radar":
        return est.push_radar(t_us, seq.load_radar(k))
    rgb = cv2.imread(str(seq.camera_path(k)), cv2.IMREAD_COLOR)[..., ::-1]
    return est.push_camera(t_us, rgb)


def stream(est: Estimator, seq: BoreasSequence, flush: bool = True) -> list:
    out = []
    for msg in messages(seq):
        out += push(est, seq, msg)
    if flush:
        out += est.flush()
    return out


def offline(seq: BoreasSequence, model, cfg, gnss: GnssOptions | None = None):
    """A reference from the batched network path: predict_sequence + smooth(mode="incremental")
    (as evaluate smooths cached network outputs), its states in the estimate's own world (smooth
    moves a run without GNSS into the ground truth's world for evaluation; undone here)."""
    pred = predict_sequence(model, seq, cfg.data, "cpu", chunk=cfg.train.val_chunk)
    rel = pred
    ref = smooth(seq, rel, cfg.data, cfg.graph, "incremental", gnss=gnss)
    if not ref.gnss_fixes:
        A = ref.ground_truth.T_world_sensor[0] @ inverse(seq.calib.T_applanix_radar)
        ref = dataclasses.replace(ref, smoothed_result=move_result(ref.smoothed_result, inverse(A)))
    return pred, ref


def start_pose(seq: BoreasSequence, ref) -> np.ndarray:
    """The first pose smooth() starts from: the identity, or the first GNSS fix of the sequence
    (as run-sequence starts: from every fix, also one before the first radar state)."""
    if not ref.gnss_fixes:
        return np.eye(4)
    arm = tuple(seq.metadata["gnss"]["lever_arm_b_m"])
    return initial_pose("gnss", gnss_fixes(seq, GnssOptions()), arm)


def n_warnings(caplog, text: str) -> int:
    """Warnings of the estimator itself containing ``text``."""
    return sum(r.name.startswith("hybrid.engine.") and r.name != "hybrid.engine.replay"
               and r.levelno == logging.WARNING and text in r.getMessage() for r in caplog.records)


def pose_errors(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    dp = float(np.max(np.linalg.norm(T_a[:, :3, 3] - T_b[:, :3, 3], axis=1)))
    dr = max(float(np.linalg.norm(so3_log(a[:3, :3].T @ b[:3, :3]))) for a, b in zip(T_a, T_b))
    return dp, dr


# ------------------------------------------------------------------------------ agreement


def test_streaming_matches_offline_incremental(clean_seq, checkpoint, loaded):
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    pred, ref = offline(seq, model, cfg)
    est = Estimator(checkpoint, seq.calib, start_pose(seq, ref))
    out = stream(est, seq)

    res, r = est.result(), ref.smoothed_result
    np.testing.assert_array_equal(res.t_us, r.t_us)
    dp, dr = pose_errors(res.T_w_b, r.T_w_b)
    assert dp < POS_TOL_M and dr < ROT_TOL_RAD, (dp, dr)
    np.testing.assert_allclose(res.cov_rot_trans, r.cov_rot_trans, rtol=1e-3, atol=1e-8)
    # one online estimate per state, in order; the network outputs are the offline ones
    assert [o.t_us for o in out] == [int(t) for t in r.t_us]
    assert out[0].initial and not out[0].used_radar
    net = [o for o in out if o.used_radar]
    assert len(net) == len(pred.frames)
    np.testing.assert_allclose(np.stack([o.rel_pose_radar for o in net]), pred.pose, atol=1e-5)
    np.testing.assert_array_equal([o.used_camera for o in net], pred.flags[:, 0] > 0.5)
    assert all(o.used_imu for o in net)
    # the latest online estimate of full ISAM2 is the smoothed last state
    np.testing.assert_allclose(out[-1].T_w_b, res.T_w_b[-1], atol=1e-9)
    assert est.latest is out[-1]
    last = out[-1]
    np.testing.assert_allclose(last.T_w_radar, last.T_w_b @ seq.calib.T_applanix_radar)
    for c in (last.cov_rot_trans, last.cov_t_rpy_radar):
        assert np.all(np.isfinite(c)) and np.allclose(c, c.T)
        assert np.all(np.linalg.eigvalsh(c) > 0)


def test_gnss_matches_offline(clean_seq, checkpoint, loaded):
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    _, ref = offline(seq, model, cfg, gnss=GnssOptions())
    arm = tuple(seq.metadata["gnss"]["lever_arm_b_m"])
    # the GNSS start's looser first-state priors, as smooth() uses them
    cfg = dataclasses.replace(cfg, graph=gnss_start_graph(cfg.graph, gnss_fixes(seq, GnssOptions())))
    est = Estimator(None, seq.calib, start_pose(seq, ref), model=model, config=cfg,
                    options=EstimatorOptions(use_gnss=True, gnss_lever_arm_m=arm))
    fixes = seq.gnss()
    msgs = [(t, s, k) for t, s, k in messages(seq)]
    msgs += [(int(t), "gnss", k) for k, t in enumerate(fixes.t_us)]
    msgs.sort(key=lambda m: (m[0], m[1] != "imu"))
    out = []
    for t, s, k in msgs:
        if s == "gnss":
            out += est.push_gnss(t, fixes.pos_enu[k], fixes.sigma_enu_m[k])
        else:
            out += push(est, seq, (t, s, k))
    out += est.flush()
    dp, dr = pose_errors(est.result().T_w_b, ref.smoothed_result.T_w_b)
    assert dp < POS_TOL_M and dr < ROT_TOL_RAD, (dp, dr)
    t = ref.smoothed_result.t_us
    inside = [f for f in ref.gnss_fixes if t[0] <= f.t_us <= t[-1]]  # the graph attaches these
    assert sum(o.n_gnss for o in out) == len(inside) > 0


# ------------------------------------------------------------------------------- bad input


def _bad_messages(t_imu: int, t_radar: int, t_cam: int, px: int) -> list[tuple]:
    """(method, args, exception, words the message must contain)."""
    return [
        ("push_imu", (t_imu, np.zeros(3), np.zeros(3)), SyncError, ["IMU", "duplicate", str(t_imu)]),
        ("push_imu", (t_imu - 10, np.zeros(3), np.zeros(3)), SyncError, ["IMU", "out-of-order"]),
        ("push_imu", (t_imu + 1, [0.0, np.nan, 0.0], np.zeros(3)), DataError, ["IMU", "omega_b", "NaN"]),
        ("push_imu", (t_imu + 1, np.zeros(3), np.full(3, np.inf)), DataError, ["acc_b", "NaN/inf"]),
        ("push_imu", (t_imu + 1, np.zeros(4), np.zeros(3)), DataError, ["omega_b", "(3,)", "(4,)"]),
        ("push_imu", (float(t_imu + 1), np.zeros(3), np.zeros(3)), DataError, ["integer", "stamp"]),
        ("push_radar", (t_radar, np.zeros((px, px), np.float32)), SyncError, ["radar", "duplicate"]),
        ("push_radar", (t_radar + 1, np.zeros((px, px + 1), np.float32)), DataError,
         ["radar", f"({px}, {px})", f"({px}, {px + 1})"]),
        ("push_radar", (t_radar + 1, np.full((px, px), np.nan, np.float32)), DataError,
         ["radar", "NaN"]),
        ("push_camera", (t_cam - 1, np.zeros((8, 8, 3), np.uint8)), SyncError, ["camera", "out-of-order"]),
        ("push_camera", (t_cam + 1, np.zeros((8, 8, 3), np.float32)), DataError, ["camera", "uint8"]),
        ("push_camera", (t_cam + 1, np.zeros((8, 8), np.uint8)), DataError, ["camera", "(8, 8)"]),
        ("push_gnss", (t_imu, np.zeros(3), 0.0), DataError, ["GNSS", "sigma_m", "> 0"]),
        ("push_gnss", (t_imu, np.zeros(2), 1.0), DataError, ["GNSS", "pos_enu", "(3,)"]),
        # physically implausible values and stamps (hybrid/constants.py ranges)
        ("push_imu", (2**70, np.zeros(3), np.zeros(3)), DataError, ["IMU", "stamp", "rejected"]),
        ("push_imu", (t_imu + 1, np.zeros(3), np.array([0.0, 0.0, 1e300])), DataError,
         ["IMU", "acc_b", "plausible range"]),
        ("push_imu", (t_imu + 1, np.array([100.0, 0.0, 0.0]), np.zeros(3)), DataError,
         ["IMU", "omega_b", "plausible range"]),
        ("push_radar", (2**63, np.zeros((px, px), np.float32)), DataError, ["radar", "stamp", "rejected"]),
        ("push_camera", (-1, np.zeros((8, 8, 3), np.uint8)), DataError, ["camera", "stamp"]),
        ("push_gnss", (t_imu, np.full(3, 1e300), 1.0), DataError, ["GNSS", "pos_enu", "plausible"]),
    ]


def test_bad_messages_raise_and_leave_estimator_usable(clean_seq, loaded):
    """Every bad message raises its specific error; interleaved with a clean stream, the final
    result is identical to the clean stream's."""
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    est_ref = Estimator(None, seq.calib, model=model, config=cfg)
    stream(est_ref, seq)
    est = Estimator(None, seq.calib, model=model, config=cfg)
    last = {"imu": None, "radar": None, "camera": None}
    raised = 0
    msgs = messages(seq)
    inject_at = {len(msgs) // 3, len(msgs) // 2}
    for n, msg in enumerate(msgs):
        push(est, seq, msg)
        last[msg[1]] = msg[0]
        if n in inject_at and all(v is not None for v in last.values()):
            for method, args, exc, words in _bad_messages(last["imu"], last["radar"], last["camera"],
                                                          cfg.data.radar_cart_px):
                with pytest.raises(exc) as info:
                    getattr(est, method)(*args)
                text = str(info.value)
                assert "\n" not in text
                for w in words:
                    assert w in text, (w, text)
                raised += 1
    est.flush()
    assert raised == 2 * len(_bad_messages(0, 0, 0, 1))
    a, b = est.result(), est_ref.result()
    np.testing.assert_array_equal(a.t_us, b.t_us)
    np.testing.assert_array_equal(a.T_w_b, b.T_w_b)


def test_constructor_needs_checkpoint_or_model(clean_seq, loaded):
    from hybrid.errors import ConfigError

    seq = BoreasSequence(clean_seq, loaded[1].data)
    with pytest.raises(ConfigError, match="checkpoint path, or config= with model= or front_end="):
        Estimator(None, seq.calib, model=loaded[0])
    with pytest.raises(DataError, match=r"T_w_b0 must be a finite \(4, 4\) pose"):
        Estimator(None, seq.calib, np.eye(3), model=loaded[0], config=loaded[1])


def test_result_before_any_state_is_graph_error(clean_seq, loaded):
    est = Estimator(None, BoreasSequence(clean_seq, loaded[1].data).calib, model=loaded[0],
                    config=loaded[1])
    with pytest.raises(GraphError, match="no state yet"):
        est.result()
    assert est.latest is None and est.flush() == []


def test_radar_without_imu_is_bounded(clean_seq, loaded):
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    est = Estimator(None, seq.calib, model=model, config=cfg,
                    options=EstimatorOptions(max_pending_s=1.0))
    radar = [m for m in messages(seq) if m[1] == "radar"]
    with pytest.raises(SyncError, match=r"wait for IMU .* max_pending_s 1.0 s"):
        for msg in radar:
            push(est, seq, msg)
    assert est.pending_frames <= 6  # 1 s of 4 Hz radar frames, never more


# ------------------------------------------------------------------------ reset and flush


def test_reset_restarts_from_scratch(clean_seq, loaded):
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    T0 = np.eye(4)
    T0[:3, 3] = (10.0, -5.0, 1.0)
    fresh = Estimator(None, seq.calib, T0, model=model, config=cfg)
    stream(fresh, seq)
    est = Estimator(None, seq.calib, T0, model=model, config=cfg)
    msgs = messages(seq)
    for msg in msgs[: len(msgs) // 2]:
        push(est, seq, msg)
    assert est.num_states > 3
    est.reset(T0)
    assert est.latest is None and est.num_states == 0 and est.pending_frames == 0
    assert all(v == 0 for v in est.buffer_sizes.values())
    stream(est, seq)  # stamps may start again from the beginning
    np.testing.assert_array_equal(est.result().T_w_b, fresh.result().T_w_b)
    # reset() without a pose continues from the latest estimate
    latest = est.latest.T_w_b
    est.reset()
    assert np.array_equal(est.T_w_b0, latest)


def test_flush_processes_frame_waiting_for_camera(clean_seq, loaded):
    """Stop the stream exactly at a radar stamp: the last frame waits for the closest camera
    image (the IMU has not passed t_k + max_camera_offset_s); flush() processes it."""
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    t_stop = int(seq.radar_stamps_us[20])
    imu_t = seq.imu_body().t_us
    t_imu = int(imu_t[np.searchsorted(imu_t, t_stop)])  # first IMU sample at/after the scan
    assert t_imu - t_stop < cfg.data.max_camera_offset_s * 1e6
    est = Estimator(None, seq.calib, model=model, config=cfg)
    out = []
    for msg in messages(seq, until_us=t_imu):
        if msg[1] == "camera" and msg[0] >= t_stop:
            continue
        out += push(est, seq, msg)
    assert est.pending_frames == 1 and out[-1].t_us == int(seq.radar_stamps_us[19])
    tail = est.flush()
    assert [o.t_us for o in tail] == [t_stop] and tail[0].used_camera
    assert est.pending_frames == 0 and est.flush() == []


# ------------------------------------------------------------------------- degraded input


def test_dropped_radar_scan_imu_only_then_network(drop_seq, loaded, caplog):
    model, cfg = loaded
    seq = BoreasSequence(drop_seq, cfg.data)
    pred, ref = offline(seq, model, cfg)
    est = Estimator(None, seq.calib, start_pose(seq, ref), model=model, config=cfg)
    with caplog.at_level(logging.WARNING, logger="hybrid"):
        out = stream(est, seq)
    gaps = [i for i, o in enumerate(out) if o.imu_only]
    assert len(gaps) == 1  # two adjacent scans dropped: one 0.75 s gap
    g = out[gaps[0]]
    assert g.rel_pose_radar is None and g.used_imu and np.all(np.isfinite(g.T_w_b))
    nxt = out[gaps[0] + 1]  # the next scan's pose comes from the network again
    assert nxt.used_radar and np.all(np.isfinite(nxt.T_w_b))
    assert n_warnings(caplog, "radar gap") == 1
    # same as the offline reader (frame dropped) + smoother (IMU-only interval), incl. the
    # network state reset after the gap
    dp, dr = pose_errors(est.result().T_w_b, ref.smoothed_result.T_w_b)
    assert dp < POS_TOL_M and dr < ROT_TOL_RAD, (dp, dr)
    np.testing.assert_allclose(np.stack([o.rel_pose_radar for o in out if o.used_radar]),
                               pred.pose, atol=1e-5)


def test_camera_blackout_flags_and_warns_once(blackout_seq, loaded, caplog):
    model, cfg = loaded
    seq = BoreasSequence(blackout_seq, cfg.data)
    est = Estimator(None, seq.calib, model=model, config=cfg)
    with caplog.at_level(logging.WARNING, logger="hybrid"):
        out = stream(est, seq)
    net = [o for o in out if o.used_radar]
    assert len(net) == len(seq.radar_stamps_us) - 1
    assert all(np.all(np.isfinite(o.T_w_b)) and np.all(np.isfinite(o.cov_rot_trans)) for o in net)
    t_rel_s = (np.array([o.t_us for o in net]) - int(seq.metadata["t0_us"])) * 1e-6
    missing = ~np.array([o.used_camera for o in net])
    # frames ending inside the 2 s blackout have no camera; frames well outside it do
    assert np.all(missing[(t_rel_s > 3.2) & (t_rel_s < 5.0)])
    assert not np.any(missing[(t_rel_s < 2.5) | (t_rel_s > 5.6)])
    assert n_warnings(caplog, "camera missing") == 1


def test_imu_gap_bridged_by_graph(imu_gap_seq, loaded, caplog):
    model, cfg = loaded
    seq = BoreasSequence(imu_gap_seq, cfg.data)
    est = Estimator(None, seq.calib, model=model, config=cfg)
    with caplog.at_level(logging.WARNING, logger="hybrid"):
        out = stream(est, seq)
    assert len(out) == len(seq.radar_stamps_us)  # every scan gives a pose
    assert all(np.all(np.isfinite(o.T_w_b)) for o in out)
    no_imu = [o for o in out[1:] if not o.used_imu]
    assert 1 <= len(no_imu) <= 4 and all(o.used_radar for o in no_imu)
    assert n_warnings(caplog, "IMU gap") == 1


def test_buffers_stay_bounded(clean_seq, loaded):
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    est = Estimator(None, seq.calib, model=model, config=cfg)
    peak = {"imu": 0, "camera": 0, "pending": 0}
    for msg in messages(seq):
        push(est, seq, msg)
        for k in peak:
            peak[k] = max(peak[k], est.buffer_sizes[k])
    # one radar period (0.25 s) + the camera wait (0.1 s) of 200 Hz IMU / 10 Hz camera
    assert peak["imu"] <= 80 and peak["camera"] <= 6 and peak["pending"] <= 1, peak


def test_import_hybrid_is_light_and_exports_estimator():
    code = ("import sys, hybrid; assert 'torch' not in sys.modules and 'gtsam' not in sys.modules; "
            "from hybrid import Estimator, PoseEstimate, EstimatorOptions; print(Estimator.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Estimator"


def test_radar_and_imu_both_missing_restarts_graph(clean_seq, loaded, caplog):
    """Scan 10 dropped and no IMU between scans 9 and 11: nothing measures that interval, so the
    graph restarts at scan 11 from the latest estimate at constant velocity; poses stay finite."""
    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    r = seq.radar_stamps_us
    t9, t11 = int(r[9]), int(r[11])
    keep = [m for m in messages(seq) if not (m[1] == "radar" and m[2] == 10)
            and not (m[1] == "imu" and t9 + 10_000 < m[0] < t11 - 10_000)]
    est = Estimator(None, seq.calib, model=model, config=cfg)
    out = []
    with caplog.at_level(logging.WARNING, logger="hybrid"):
        for msg in keep:
            out += push(est, seq, msg)
        out += est.flush()
    assert n_warnings(caplog, "graph restarts") == 1
    stamps = [o.t_us for o in out]
    assert t9 in stamps and stamps.count(t11) == 1  # t11 is the new segment's first state
    restart = out[stamps.index(t11)]
    assert restart.initial and len(out) == len(r) - 1
    assert all(np.all(np.isfinite(o.T_w_b)) for o in out)
    res = est.result()
    assert res.t_us[0] == t11 and res.t_us[-1] == int(r[-1])
    # the restart pose is the pose at t9 moved by the velocity at t9 over the gap
    before = out[stamps.index(t9)]
    expect = before.T_w_b[:3, 3] + before.vel_w * (t11 - t9) * 1e-6
    np.testing.assert_allclose(restart.T_w_b[:3, 3], expect, atol=1e-6)


@pytest.mark.parametrize("seq_name", ["blackout_seq", "drop_seq"])
def test_encoding_cache_changes_nothing_but_the_work(seq_name, loaded, request):
    """The stream cache (default) gives the same poses and covariances as encoding both scans and
    images of every frame, through a camera blackout and a dropped radar scan, and runs the radar
    UNet about once per scan instead of twice."""
    model, cfg = loaded
    seq = BoreasSequence(request.getfixturevalue(seq_name), cfg.data)
    scans = {"n": 0}
    handle = model.radar_encoder.unet.register_forward_hook(
        lambda m, i, o: scans.__setitem__("n", scans["n"] + i[0].shape[0]))
    try:
        runs = {}
        for use_cache in (False, True):
            scans["n"] = 0
            est = Estimator(None, seq.calib, model=model, config=cfg,
                            options=EstimatorOptions(cache_encodings=use_cache))
            runs[use_cache] = (stream(est, seq), scans["n"])
    finally:
        handle.remove()
    (plain, n_plain), (cached, n_cached) = runs[False], runs[True]
    assert [o.t_us for o in plain] == [o.t_us for o in cached]
    for a, b in zip(plain, cached):
        np.testing.assert_allclose(b.T_w_b, a.T_w_b, atol=1e-6)
        np.testing.assert_allclose(b.cov_rot_trans, a.cov_rot_trans, rtol=1e-4, atol=1e-12)
    n_net = sum(o.used_radar for o in plain[1:])
    assert n_plain == 2 * n_net
    assert n_cached <= n_net + 3  # one new scan per frame, plus one after each break


# --- misuse of the streaming API: refused at the call, in one line, the estimator usable ----------

def test_streaming_misuse_is_refused_at_the_call(loaded, clean_seq):
    import dataclasses as _dc

    from hybrid.errors import DataError, SyncError

    model, cfg = loaded
    seq = BoreasSequence(clean_seq, cfg.data)
    calib = seq.calib
    scans = [seq.load_radar(0)]
    sheared = np.eye(4)
    sheared[0, 1] = 0.2
    with pytest.raises(DataError, match="rigid transform"):
        Estimator(None, calib, sheared, model=model, config=cfg)
    est = Estimator(None, calib, np.eye(4), model=model, config=cfg)
    scan = scans[0]
    t_scan = int(seq.radar_stamps_us[0])
    with pytest.raises(DataError, match="its own stamp"):
        est.push_radar(t_scan + 10_000_000, scan)
    reversed_scan = _dc.replace(scan, azimuth_t_us=scan.azimuth_t_us[::-1].copy())
    with pytest.raises(DataError, match="must increase"):
        est.push_radar(t_scan, reversed_scan)
    px = cfg.data.radar_cart_px
    with pytest.raises(DataError, match=r"expected \[0, 1\]"):
        est.push_radar(t_scan, np.full((px, px), 1e6, dtype=np.float32))
    est.flush()
    with pytest.raises(SyncError, match="ended by flush"):
        est.push_imu(t_scan, np.zeros(3), np.array([0.0, 0.0, 9.81]))
    est.reset()  # and usable again
    assert est.push_imu(t_scan, np.zeros(3), np.array([0.0, 0.0, 9.81])) == []
