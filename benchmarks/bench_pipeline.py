"""Streaming pipeline latency: RaCI-Net step + ISAM2 update per 4 Hz radar frame, end to end.

Feeds a Boreas-format sequence message by message (IMU 200 Hz, camera 10 Hz, radar 4 Hz, in
time order) into :class:`hybrid.engine.estimator.Estimator` and prints the per-frame latency of the
network step and of the graph update (median, p95), the latency of the push that completed each
frame, end-to-end frames/s and the real-time factor against the 4 Hz radar, and the peak RSS.
File reading (PNG decode) is timed separately: a live system gets decoded messages.

    OMP_NUM_THREADS=1 python benchmarks/bench_pipeline.py [--sequence DIR] [--checkpoint PT]
        [--config configs/default.yaml] [--frames 40] [--device cpu] [--threads 1] [--agreement]
        [--no-cache]

Without ``--sequence`` a procedural drive is simulated (config's ``sim`` section) into a temp
folder; without ``--checkpoint`` an untrained, seeded network of the config's size is used
(latency does not depend on the weights; the output says so). ``--agreement`` also runs the
offline path (``predict_sequence`` + ``smooth(mode="incremental")``) on the same frames and prints
the largest pose difference to the streamed trajectory. ``--no-cache`` encodes both scans and
images of every frame (``EstimatorOptions(cache_encodings=False)``), for the A/B of the stream
cache.
"""
from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from hybrid.config import DEFAULT_CONFIG, load_config
from hybrid.constants import RADAR_HZ
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.estimator import Estimator, EstimatorOptions

BUDGET_MS = 1000.0 / RADAR_HZ


def _stats(name: str, values_s: list[float]) -> str:
    ms = 1e3 * np.asarray(values_s, dtype=float)
    if ms.size == 0:
        return f"{name:<34} (none)"
    return (f"{name:<34} median {np.median(ms):8.2f} ms   p95 {np.percentile(ms, 95):8.2f} ms   "
            f"max {ms.max():8.2f} ms   (n={ms.size})")


def _simulate(cfg, length_m: float, out: Path) -> Path:
    import dataclasses

    from hybrid.sim.writer import simulate_sequence

    sim = dataclasses.replace(cfg.sim, workers=1)
    t0 = time.perf_counter()
    path = simulate_sequence(out, f"procedural:{length_m:g}", "snow", 2026, sim)
    print(f"simulated {path.name} ({length_m:g} m) in {time.perf_counter() - t0:.1f} s")
    return path


def _offline(seq: BoreasSequence, model, cfg, device: str):
    """The batched reference of ``run-sequence --mode incremental``: predict_sequence +
    smooth(incremental), in its own world (the identity start), and that start pose."""
    from hybrid.geometry import inverse
    from hybrid.engine.inference import predict_sequence
    from hybrid.engine.smoothing import move_result
    from hybrid.evaluation import smooth

    pred = predict_sequence(model, seq, cfg.data, device, chunk=cfg.train.val_chunk)
    ref = smooth(seq, pred, cfg.data, cfg.graph, "incremental")
    A = ref.ground_truth.T_world_sensor[0] @ inverse(seq.calib.T_applanix_radar)
    return move_result(ref.smoothed_result, inverse(A)), np.eye(4)


def _print_agreement(res, ref) -> None:
    from hybrid.geometry import so3_log

    if not np.array_equal(res.t_us, ref.t_us):
        print(f"agreement: state stamps differ ({len(res.t_us)} streamed vs {len(ref.t_us)} offline)")
        return
    dp = np.linalg.norm(res.T_w_b[:, :3, 3] - ref.T_w_b[:, :3, 3], axis=1).max()
    dr = max(np.linalg.norm(so3_log(a[:3, :3].T @ b[:3, :3])) for a, b in zip(res.T_w_b, ref.T_w_b))
    print(f"agreement with predict_sequence + smooth(incremental) over {len(res.t_us)} states: "
          f"max |dp| {dp:.2e} m, max |dR| {dr:.2e} rad")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=Path, default=None)
    ap.add_argument("--checkpoint", type=Path, default=None)
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                    help="config of the untrained model (ignored with --checkpoint)")
    ap.add_argument("--frames", type=int, default=40, help="radar frames to process (0: all)")
    ap.add_argument("--length-m", type=float, default=80.0, help="length of the simulated drive")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ap.add_argument("--agreement", action="store_true",
                    help="compare with the offline incremental pipeline (implies --frames 0)")
    ap.add_argument("--no-cache", action="store_true",
                    help="re-encode each frame's first scan/image (no stream cache)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    if args.checkpoint is not None:
        from hybrid.checkpoint import load_model

        model, cfg, _ = load_model(args.checkpoint, args.device)
        what = f"checkpoint {args.checkpoint}"
    else:
        from network.raci_net import RaciNet

        cfg = load_config(args.config)
        torch.manual_seed(0)
        model = RaciNet(cfg.model)
        what = f"UNTRAINED seeded network of {args.config} (no --checkpoint; latency only)"
    tmp = None
    if args.sequence is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_pipeline_")
        args.sequence = _simulate(cfg, args.length_m, Path(tmp.name))
    seq = BoreasSequence(args.sequence, cfg.data)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"model: {what}; {n_params / 1e6:.2f} M parameters; device {args.device}, "
          f"{torch.get_num_threads()} torch thread(s)")
    print(f"inputs: radar {cfg.data.radar_cart_px} px @ {cfg.data.radar_cart_res_m} m/px, camera "
          f"{cfg.data.camera_width}x{cfg.data.camera_height}, {cfg.data.imu_samples} IMU samples/frame; "
          f"graph: ISAM2 (fixed lag {cfg.graph.fixed_lag_s} s), covariances "
          f"{cfg.graph.compute_covariances}")

    # Messages in time order; stop after the radar scan that ends frame --frames.
    if args.agreement:
        args.frames = 0
    imu = seq.imu_body()
    r_us = seq.radar_stamps_us
    n_scans = len(r_us) if args.frames <= 0 else min(len(r_us), args.frames + 1)
    t_end = int(r_us[n_scans - 1]) + 150_000  # IMU/camera a bit past the last scan
    msgs = [(int(t), 0, "imu", k) for k, t in enumerate(imu.t_us) if t <= t_end]
    msgs += [(int(t), 1, "radar", k) for k, t in enumerate(r_us[:n_scans])]
    msgs += [(int(t), 2, "camera", k) for k, t in enumerate(seq.camera_stamps_us) if t <= t_end]
    msgs.sort()

    ref, T_w_b0 = None, None
    if args.agreement:
        ref, T_w_b0 = _offline(seq, model, cfg, args.device)
    est = Estimator(None, seq.calib, T_w_b0, model=model, config=cfg, device=args.device,
                    options=EstimatorOptions(cache_encodings=not args.no_cache))
    print(f"stream cache of scan/image encodings: {'off' if args.no_cache else 'on'}")
    push_s = {"imu": [], "radar": [], "camera": []}
    frame_push_s: list[float] = []
    read_s = 0.0
    estimates = []
    t_wall = time.perf_counter()
    for t_us, _, sensor, k in msgs:
        t_read = time.perf_counter()
        if sensor == "radar":
            payload = seq.load_radar(k)
        elif sensor == "camera":
            payload = cv2.imread(str(seq.camera_path(k)), cv2.IMREAD_COLOR)[..., ::-1]
        read_s += time.perf_counter() - t_read
        t0 = time.perf_counter()
        if sensor == "imu":
            out = est.push_imu(t_us, imu.omega[k], imu.acc[k])
        elif sensor == "radar":
            out = est.push_radar(t_us, payload)
        else:
            out = est.push_camera(t_us, payload)
        dt = time.perf_counter() - t0
        push_s[sensor].append(dt)
        if any(o.used_radar for o in out):
            frame_push_s.append(dt)
        estimates += out
    t0 = time.perf_counter()
    estimates += est.flush()
    push_s["imu"].append(time.perf_counter() - t0)
    wall = time.perf_counter() - t_wall
    processing = sum(sum(v) for v in push_s.values())
    frames = [e for e in estimates if e.used_radar]
    n = len(frames)
    warm = frames[1:] if n > 1 else frames  # the first step pays one-off allocations

    print(f"\nsequence {seq.name}: {n} radar frames ({len(msgs)} messages), "
          f"{(int(r_us[n_scans - 1]) - int(r_us[0])) * 1e-6:.1f} s of data")
    print(_stats("network step (RaciNet.step)", [e.network_s for e in warm]))
    print(_stats("graph update (ISAM2 add_state)", [e.graph_s for e in warm]))
    print(_stats("push completing a frame", frame_push_s[1:] or frame_push_s))
    print(_stats("push_radar (polar->cart; +frames)", push_s["radar"]))
    print(_stats("push_camera (resize; +frames)", push_s["camera"]))
    print(_stats("push_imu (+frames it completes)", push_s["imu"]))
    fps = n / processing if processing > 0 else float("nan")
    print(f"\nend to end (all pushes): {processing:.2f} s for {n} frames = {fps:.2f} frames/s; "
          f"real-time factor vs {RADAR_HZ:g} Hz radar: {fps / RADAR_HZ:.2f}x "
          f"({'faster' if fps > RADAR_HZ else 'slower'} than real time; budget {BUDGET_MS:.0f} ms/frame)")
    print(f"file reading (PNG decode, not part of the estimator): {read_s:.2f} s; wall {wall:.2f} s")
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB; "
          f"buffers at the end: {est.buffer_sizes}")
    print("(timings on a shared machine are indicative only)")
    if ref is not None:
        _print_agreement(est.result(), ref)
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
