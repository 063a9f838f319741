"""Contact sheet: rows of cartesian radar + camera read back through the reader."""
from __future__ import annotations

import cv2
import pytest

from hybrid.data.config import DataConfig
from hybrid.errors import SimulationError
from hybrid.sim.preview import write_contact_sheet


def test_contact_sheet_of_two_sequences(tiny_seq, noiseless_seq, tmp_path):
    cfg = DataConfig(radar_cart_px=128, radar_cart_res_m=0.5, camera_height=96, camera_width=120)
    out = write_contact_sheet([tiny_seq, noiseless_seq], tmp_path / "sheet.png", cfg)
    img = cv2.imread(str(out))
    # two rows of (18 px caption + 96 px images + 2 px gap); radar 96 px + camera 120 px wide
    assert img.shape == (2 * (18 + 96 + 2), 96 + 120, 3)
    body = img[18:18 + 96]
    assert body[:, :96].std() > 3  # radar returns and noise, not a blank panel
    assert body[:, 96:].std() > 10  # a rendered camera image
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temp file


def test_no_sequences(tmp_path):
    with pytest.raises(SimulationError, match="no sequence folders given"):
        write_contact_sheet([], tmp_path / "sheet.png")


def test_missing_output_folder(tiny_seq, tmp_path):
    with pytest.raises(SimulationError, match="output folder .*nowhere does not exist"):
        write_contact_sheet([tiny_seq], tmp_path / "nowhere" / "sheet.png")


def test_fraction_out_of_range(tiny_seq, tmp_path):
    with pytest.raises(SimulationError, match=r"fraction must be in \[0, 1\], got 1.5"):
        write_contact_sheet([tiny_seq], tmp_path / "sheet.png", fraction=1.5)
