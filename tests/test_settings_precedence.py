"""One settings precedence for every section: defaults < checkpoint < --config < --set
(hybrid.checkpoint.effective_config), or one line where a section cannot apply."""
from __future__ import annotations

import pytest
import torch
import yaml

from hybrid.checkpoint import Checkpoint, effective_config
from hybrid.config import load_config
from hybrid.errors import ConfigError
from tiny import tiny_config


def _checkpoint(**sections) -> Checkpoint:
    return Checkpoint(config=tiny_config(**sections), model_state={}, epoch=0,
                      loss_weights=torch.zeros(6), code_version="test")


def _file(tmp_path, **sections):
    path = tmp_path / "extra.yaml"
    path.write_text(yaml.safe_dump(sections))
    return path


def test_the_checkpoint_beats_the_defaults():
    ckpt = _checkpoint(graph={"gnss_gate_chi2": 12.5}, data={"max_gap_radar_s": 0.6})
    cfg = effective_config(ckpt)
    assert load_config().graph.gnss_gate_chi2 != 12.5
    assert cfg.graph.gnss_gate_chi2 == 12.5 and cfg.data.max_gap_radar_s == 0.6
    assert cfg.model == ckpt.config.model


@pytest.mark.parametrize("section, key, value", [("graph", "gnss_gate_chi2", 9.0),
                                                 ("data", "max_gap_radar_s", 0.9),
                                                 ("ros", "radar_topic", "/my/radar"),
                                                 ("train", "epochs", 7)])
def test_the_config_file_beats_the_checkpoint_in_every_section(tmp_path, section, key, value):
    cfg = effective_config(_checkpoint(), _file(tmp_path, **{section: {key: value}}))
    assert getattr(getattr(cfg, section), key) == value  # data: was dropped on a checkpoint


def test_set_beats_the_config_file(tmp_path):
    path = _file(tmp_path, graph={"gnss_gate_chi2": 9.0}, data={"max_gap_radar_s": 0.9})
    cfg = effective_config(_checkpoint(), path, ("graph.gnss_gate_chi2=5", "data.max_gap_radar_s=1.5"))
    assert cfg.graph.gnss_gate_chi2 == 5.0 and cfg.data.max_gap_radar_s == 1.5
    # without a checkpoint (a classical front end): defaults < --config < --set, the same rule
    cfg = effective_config(None, path, ("graph.gnss_gate_chi2=5",))
    assert cfg.graph.gnss_gate_chi2 == 5.0 and cfg.data.max_gap_radar_s == 0.9


def test_a_config_file_cannot_change_a_checkpoints_network(tmp_path):
    ckpt = _checkpoint()
    same = ckpt.config.model.fusion.value
    assert effective_config(ckpt, _file(tmp_path, model={"fusion": same})).model == ckpt.config.model
    other = "soft" if same != "soft" else "two_stage"
    with pytest.raises(ConfigError, match=r"model\.fusion differ\(s\) from the checkpoint's") as err:
        effective_config(ckpt, _file(tmp_path, model={"fusion": other}))
    assert "\n" not in str(err.value)
    # --set changes one on purpose
    cfg = effective_config(ckpt, None, ("model.covariance_sigma_scale=[2, 2, 2, 2, 2, 2]",))
    assert cfg.model.covariance_sigma_scale == (2.0,) * 6


def test_data_sizes_that_do_not_fit_the_network_are_refused(tmp_path):
    ckpt = _checkpoint()
    with pytest.raises(ConfigError, match="radar_cart_px / radar_px"):
        effective_config(ckpt, _file(tmp_path, data={"radar_cart_px": ckpt.config.data.radar_cart_px * 2}))


def test_a_whole_shipped_config_on_a_checkpoint_is_refused_in_one_line():
    """``--config default`` (a shipped name) restates a whole network: refused, not half-applied."""
    with pytest.raises(ConfigError, match="differ") as err:
        effective_config(_checkpoint(), "default")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("with_checkpoint", [True, False])
def test_unknown_config_keys_are_refused_naming_the_file(tmp_path, with_checkpoint):
    """Every section of a --config file is checked, with a checkpoint or without (a classical
    front end), before any applies: a typo is never ignored, and it is named, not taken for a
    change of the network."""
    ckpt = _checkpoint() if with_checkpoint else None
    for sections, key in (({"grpah": {"use_imu": True}}, "grpah"),
                          ({"graph": {"gnss_gate_chi": 9.0}}, r"graph\.gnss_gate_chi"),
                          ({"model": {"fusoin": "soft"}}, r"model\.fusoin")):
        path = _file(tmp_path, **sections)
        with pytest.raises(ConfigError, match=rf"extra\.yaml: unknown config key\(s\) {key}"):
            effective_config(ckpt, path)
