"""Contact sheet of simulated (or real) sequences: cartesian radar + camera, one row per sequence.

Everything is read back through the reader (:class:`hybrid.data.sequence.BoreasSequence`), so the
sheet shows what training will see: the radar projected with
:func:`hybrid.data.radar.polar_to_cartesian` at the configured size and resolution, and the camera
image closest in time to that scan at the configured size.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from hybrid.data.config import DataConfig
from hybrid.data.fileio import write_bytes_atomic
from hybrid.data.radar import polar_to_cartesian
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError, SimulationError

_LABEL_PX = 18  # height of the caption strip above each row


def _row(seq: BoreasSequence, cfg: DataConfig, fraction: float) -> np.ndarray:
    """(H + label, W_radar + W_camera, 3) uint8 RGB row of one sequence."""
    i = int(round(fraction * (len(seq.radar_stamps_us) - 1)))
    scan = seq.load_radar(i)
    cart = polar_to_cartesian(scan, cfg.radar_cart_px, cfg.radar_cart_res_m)
    h = cfg.camera_height
    radar = cv2.resize((np.clip(cart, 0, 1) * 255).astype(np.uint8), (h, h),
                       interpolation=cv2.INTER_AREA)
    radar = np.repeat(radar[..., None], 3, axis=2)
    if len(seq.camera_stamps_us):
        j = int(np.argmin(np.abs(seq.camera_stamps_us - scan.t_us)))
        camera = seq.load_camera(j)
    else:
        camera = np.zeros((h, cfg.camera_width, 3), np.uint8)
        cv2.putText(camera, "no camera", (10, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (200, 200, 200), 1, cv2.LINE_AA)
    body = np.concatenate([radar, camera], axis=1)
    label = np.full((_LABEL_PX, body.shape[1], 3), 32, np.uint8)
    try:
        weather = seq.weather
    except DataError:
        weather = "unknown weather"
    text = f"{seq.name}  |  {weather}  |  radar {scan.t_us}"
    cv2.putText(label, text, (4, _LABEL_PX - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (235, 235, 235),
                1, cv2.LINE_AA)
    return np.concatenate([label, body], axis=0)


def write_contact_sheet(sequence_dirs: Sequence[str | Path], out_png: str | Path,
                        data_cfg: DataConfig | None = None, fraction: float = 0.5) -> Path:
    """Write a PNG with one row per sequence (radar left, camera right), atomically.

    Args:
        sequence_dirs: Boreas-layout sequence folders.
        out_png: output file (its folder must exist).
        data_cfg: reader settings (cartesian radar size/resolution, camera size).
        fraction: which scan of each sequence, as a fraction of its length (0 = first).
    Returns:
        The path written.
    Raises:
        SimulationError: no sequence given, ``fraction`` outside [0, 1], or the output folder
            does not exist.
        DataError: a sequence cannot be read (from the reader).
    """
    cfg = DataConfig() if data_cfg is None else data_cfg
    dirs = [Path(d) for d in sequence_dirs]
    if not dirs:
        raise SimulationError("write_contact_sheet: no sequence folders given")
    if not 0.0 <= fraction <= 1.0:
        raise SimulationError(f"write_contact_sheet: fraction must be in [0, 1], got {fraction}")
    out = Path(out_png)
    if not out.parent.is_dir():
        raise SimulationError(f"write_contact_sheet: output folder {out.parent} does not exist")
    rows = [_row(BoreasSequence(d, cfg), cfg, fraction) for d in dirs]
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 2), (0, width - r.shape[1]), (0, 0))) for r in rows]
    sheet = np.concatenate(rows, axis=0)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV cannot fail on a valid uint8 image
        raise SimulationError(f"{out}: OpenCV could not encode the contact sheet")
    write_bytes_atomic(out, buf.tobytes())
    return out
