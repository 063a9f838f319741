"""Fuzzed input to every reader: a clean project error or a valid result, never a traceback.

hypothesis draws CSV tables (valid rows mixed with broken fields, huge values, bad stamps),
PNG bytes (valid images, truncated, bit-flipped or random), YAML text and checkpoint payload
dicts; each reader must either return or raise :class:`hybrid.errors.HybridError`. Examples are
kept few (CI time); the strategies start from valid input so most examples get deep.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid.config import config_from_dict, config_to_dict, Config
from hybrid.configio import load_yaml_text
from hybrid.data.camera import read_camera_png
from hybrid.data.gnss import GNSS_CSV_HEADER, read_gnss_csv
from hybrid.data.imu import IMU_CSV_HEADER, read_imu_csv
from hybrid.data.poses import POSE_CSV_HEADER, read_pose_csv
from hybrid.data.radar import decode_radar_png
from hybrid.errors import HybridError
from hybrid.checkpoint import FORMAT, load_checkpoint

FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
T0_US = 1_630_000_000_000_000

_fields = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-10.0, 10.0).map(repr),
    st.sampled_from(["", " ", "abc", "1e300", "-1e300", "nan", "inf", "0x10", "1,2", "--1", "1e", "٣"]),
    st.integers(-2**70, 2**70).map(str),
)


@st.composite
def csv_text(draw, header: tuple[str, ...]) -> str:
    """A table: mostly valid rows (increasing stamps, small values), some fields replaced."""
    n = draw(st.integers(0, 8))
    rows = []
    for k in range(n):
        row = [str(T0_US + 5000 * k)] + [repr(float(v)) for v in
                                         draw(st.lists(st.floats(0.01, 2.0), min_size=len(header) - 1,
                                                       max_size=len(header) - 1))]
        if draw(st.booleans()):
            row[draw(st.integers(0, len(row) - 1))] = draw(_fields)
        if draw(st.integers(0, 9)) == 0:
            row = row[: draw(st.integers(0, len(row)))]
        rows.append(",".join(row))
    head = ",".join(header) if draw(st.integers(0, 9)) else draw(st.text(max_size=30))
    return "\n".join([head] + rows) + draw(st.sampled_from(["\n", "", "\n\n"]))


def _check(call, *args):
    try:
        return call(*args)
    except HybridError as err:
        assert "\n" not in str(err), str(err)
        return None


def _in_tmp(name: str, data: bytes) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="fuzz-"))
    path = folder / name
    path.write_bytes(data)
    return path


@FUZZ
@given(text=csv_text(IMU_CSV_HEADER))
def test_imu_csv(text):
    _check(read_imu_csv, _in_tmp("imu.csv", text.encode("utf-8", "surrogatepass")))


@FUZZ
@given(text=csv_text(GNSS_CSV_HEADER))
def test_gnss_csv(text):
    _check(read_gnss_csv, _in_tmp("gnss.csv", text.encode("utf-8", "surrogatepass")))


@FUZZ
@given(text=csv_text(tuple(POSE_CSV_HEADER.split(","))))
def test_pose_csv(text):
    res = _check(read_pose_csv, _in_tmp("poses.csv", text.encode("utf-8", "surrogatepass")))
    if res is not None:
        assert np.all(np.isfinite(res.T_enu_sensor))


def _valid_radar_png(az: int = 8, bins: int = 32) -> bytes:
    img = np.zeros((az, 11 + bins), np.uint8)
    for a in range(az):
        img[a, :8] = np.frombuffer(np.int64(T0_US + 600 * a).tobytes(), np.uint8)
        img[a, 8:10] = np.frombuffer(np.uint16(a * 700).tobytes(), np.uint8)
        img[a, 10] = 255
        img[a, 11:] = (a * 7) % 256
    return cv2.imencode(".png", img)[1].tobytes()


def _mutate(draw, data: bytes) -> bytes:
    kind = draw(st.sampled_from(["as-is", "truncate", "flip", "random"]))
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "flip":
        b = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(b) - 1))
            b[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(b)
    if kind == "random":
        return draw(st.binary(max_size=256))
    return data


@FUZZ
@given(data=st.data())
def test_radar_png(data):
    raw = _mutate(data.draw, _valid_radar_png())
    _check(decode_radar_png, _in_tmp("1630000000000000.png", raw), 0.0596,
           data.draw(st.sampled_from([None, 32, 31])))


@FUZZ
@given(data=st.data())
def test_camera_png(data):
    shape = data.draw(st.sampled_from([(6, 5, 3), (6, 5), (6, 5, 4), (1, 1, 3)]))
    img = (np.arange(np.prod(shape)) % 256).astype(np.uint8).reshape(shape)
    raw = _mutate(data.draw, cv2.imencode(".png", img)[1].tobytes())
    res = _check(read_camera_png, _in_tmp("1630000000000000.png", raw), 4, 4)
    if res is not None:
        assert res.shape == (4, 4, 3) and res.dtype == np.uint8


_VALID_YAML = "data:\n  window: 4\n  camera_height: 32\ngraph:\n  robust_k: 2.0\ntrain:\n  epochs: 3\n"


@FUZZ
@given(data=st.data())
def test_yaml_config(data):
    text = data.draw(st.one_of(
        st.text(max_size=80),
        st.integers(0, len(_VALID_YAML)).map(lambda n: _VALID_YAML[:n]),
        st.sampled_from(["[" * 5000, "{a: 1, a: 2}", "a: &x [*x]", "!!python/object:os.system {}",
                         "data: {window: -3}", "data: {window: 1e400}", "graph: {solver: bogus}"]),
    ))
    tree = _check(load_yaml_text, text, "fuzz.yaml")
    if isinstance(tree, dict):
        cfg = _check(config_from_dict, tree)
        assert cfg is None or isinstance(cfg, Config)


_ENTRIES = st.one_of(st.none(), st.integers(-3, 3), st.text(max_size=5), st.floats(allow_nan=True),
                     st.just({}), st.just({"x": torch.zeros(1)}), st.just([1, 2]), st.just(torch.ones(6)))


@pytest.fixture(scope="module")
def valid_payload(tiny_checkpoint) -> dict:
    return torch.load(tiny_checkpoint, weights_only=True)


@FUZZ
@given(data=st.data())
def test_checkpoint_dicts(data, valid_payload):
    payload = dict(valid_payload)
    for key in data.draw(st.lists(st.sampled_from(sorted(payload) + ["extra"]), max_size=3, unique=True)):
        if data.draw(st.booleans()):
            payload.pop(key, None)
        else:
            payload[key] = data.draw(_ENTRIES)
    if data.draw(st.booleans()) and isinstance(payload.get("config"), dict):
        cfg = config_to_dict(config_from_dict(valid_payload["config"]))
        section = data.draw(st.sampled_from(sorted(cfg)))
        cfg[section] = data.draw(st.one_of(_ENTRIES, st.just({"bogus_key": 1})))
        payload["config"] = cfg
    path = _in_tmp("fuzz.pt", b"")
    torch.save(payload, path)
    ckpt = _check(load_checkpoint, path)
    if ckpt is not None:
        assert payload["format"] == FORMAT and isinstance(ckpt.epoch, int)
