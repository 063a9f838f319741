"""Hostile and implausible inputs, made from valid ones: the tests of tests/test_hostile_inputs.py
and benchmarks/bad_inputs.py build their cases with these.

Each edit takes a copy of a valid file or folder and changes one thing.
"""
from __future__ import annotations

import dataclasses
import pickle
import shutil
from pathlib import Path

import numpy as np
import torch

from hybrid.checkpoint import FORMAT, state_digest
from hybrid.constants import GRAVITY_MPS2
from hybrid.data.imu import read_imu_csv, write_imu_csv
from hybrid.data.radar import decode_radar_png, encode_radar_png

IMU_FILES = ("imu_raw.csv", "imu.csv")


class Payload:
    """Unpickling this creates ``marker`` (builtins.open, no shell): proof that code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def evil_pickle(path: Path, marker: Path) -> Path:
    """A plain pickle that looks like a checkpoint."""
    path.write_bytes(pickle.dumps({"format": FORMAT, "config": Payload(marker)}))
    return path


def evil_torch(path: Path, marker: Path, **entries) -> Path:
    """A torch.save zip whose pickle holds the payload (as a checkpoint or a cache would)."""
    torch.save({"format": FORMAT, "config": Payload(marker), **entries}, path)
    return path


def evil_npz(path: Path, marker: Path) -> Path:
    """An .npz whose ``pose`` array is a pickled object array holding the payload."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arr = np.empty(1, dtype=object)
    arr[0] = Payload(marker)
    with open(path, "wb") as fh:
        np.savez(fh, format=np.array(1), pose=arr)
    return path


def copy_sequence(seq: Path, root: Path) -> Path:
    dst = root / seq.name
    shutil.copytree(seq, dst)
    return dst


def _edit_imu(seq: Path, edit) -> None:
    for name in IMU_FILES:
        path = seq / "applanix" / name
        if path.is_file():
            imu = read_imu_csv(path)
            t, omega, acc = edit(imu.t_us.copy(), imu.omega.copy(), imu.acc.copy())
            write_imu_csv(path, dataclasses.replace(imu, t_us=t, omega=omega, acc=acc))


def gyro_in_deg_per_s(seq: Path) -> None:
    _edit_imu(seq, lambda t, w, a: (t, np.degrees(w), a))


def acc_in_g(seq: Path) -> None:
    _edit_imu(seq, lambda t, w, a: (t, w, a / GRAVITY_MPS2))


def gravity_flipped(seq: Path) -> None:
    _edit_imu(seq, lambda t, w, a: (t, w, -a))


def gyro_saturated(seq: Path, start_s: float = 1.0, length_s: float = 1.0, rps: float = 8.7) -> None:
    """The gyro pinned at a MEMS full scale (500 deg/s) on every axis for ``length_s``."""
    def edit(t, w, a):
        rel = (t - t[0]) * 1e-6
        w[(rel >= start_s) & (rel < start_s + length_s)] = rps
        return t, w, a
    _edit_imu(seq, edit)


def imu_cut_short(seq: Path, seconds: float = 2.0) -> None:
    def edit(t, w, a):
        keep = t <= t[-1] - int(seconds * 1e6)
        return t[keep], w[keep], a[keep]
    _edit_imu(seq, edit)


def radar_scans(seq: Path) -> list[Path]:
    return sorted((seq / "radar").glob("*.png"))


def blank_scans(seq: Path, which: slice = slice(5, 6)) -> None:
    """Zero the power of the scans ``which`` (file order); stamps and flags stay."""
    for path in radar_scans(seq)[which]:
        scan = decode_radar_png(path, 1.0)
        encode_radar_png(path, dataclasses.replace(scan, power=np.zeros_like(scan.power)))


def duplicated_scan(seq: Path, index: int = 5) -> tuple[Path, Path]:
    """Scan ``index`` copied to a file stamped 1 µs later."""
    src = radar_scans(seq)[index]
    dst = src.with_name(f"{int(src.stem) + 1}.png")
    shutil.copyfile(src, dst)
    return src, dst


def empty_gnss(seq: Path) -> None:
    path = seq / "applanix" / "gnss.csv"
    path.write_text(path.read_text().splitlines()[0] + "\n")


def _rewrite_checkpoint(src: Path, dst: Path, edit, keep_digest: bool) -> Path:
    payload = torch.load(src, weights_only=True)
    digest = payload.get("model_sha256")
    edit(payload["model"])
    payload["model_sha256"] = digest if keep_digest else state_digest(payload["model"])
    torch.save(payload, dst)
    return dst


def checkpoint_bytes_flipped(src: Path, dst: Path, n_bytes: int = 2000, seed: int = 0) -> Path:
    """``n_bytes`` random bytes of the largest weight tensor inverted; the stored digest kept."""
    def edit(state):
        name = max((k for k, v in state.items() if v.is_floating_point()), key=lambda k: state[k].numel())
        raw = state[name].contiguous().view(-1).view(torch.uint8)
        idx = torch.from_numpy(np.random.default_rng(seed).choice(raw.numel(), min(n_bytes, raw.numel()),
                                                                  replace=False))
        raw[idx] = 255 - raw[idx]
    return _rewrite_checkpoint(src, dst, edit, keep_digest=True)


def checkpoint_nan(src: Path, dst: Path) -> Path:
    """One NaN weight, digest recomputed (as a diverged run's checkpoint would be saved)."""
    def edit(state):
        name = next(k for k, v in state.items() if v.is_floating_point() and v.numel() > 1)
        state[name].view(-1)[0] = float("nan")
    return _rewrite_checkpoint(src, dst, edit, keep_digest=False)


def config_with_typo(path: Path) -> Path:
    path.write_text("grpah:\n  use_imu: true\n")
    return path


def bag_with_corrupt_radar(src: Path, dst: Path, index: int = 3) -> int:
    """A copy of bag ``src`` whose radar message ``index`` lost half its bytes; returns the
    message's stamp [µs]."""
    from hybrid.ros import messages as m
    from hybrid.ros.bag import BagReader as _BagReader, BagWriter as _BagWriter
    from hybrid.ros.config import RosConfig

    radar_topic, stamp, k = RosConfig().radar_topic, -1, 0
    reader = _BagReader(src)
    try:
        with _BagWriter(dst, None) as out:
            for conn, t_ns, raw in reader.reader.messages():
                msg = reader.reader.deserialize(raw, conn.msgtype)
                if conn.topic == radar_topic:
                    if k == index:
                        msg = dataclasses.replace(msg, data=msg.data[: len(msg.data) // 2])
                        stamp = m.stamp_us(msg)
                    k += 1
                out.write(conn.topic, conn.msgtype, t_ns // 1000, msg)
    finally:
        reader.close()
    return stamp
