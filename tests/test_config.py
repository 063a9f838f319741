"""Config loading: sections, unknown keys, types, overrides."""
import pytest

from hybrid.config import Config, config_from_dict, config_to_dict, load_config
from hybrid.configio import parse_overrides
from hybrid.errors import ConfigError


def test_default_config_loads():
    cfg = load_config()
    assert isinstance(cfg, Config)


def test_unknown_keys_are_listed(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("train:\n  lr: 0.1\n  bogus: 1\n  other: 2\nnope: {}\n")
    with pytest.raises(ConfigError, match="nope"):
        load_config(p)
    p.write_text("train:\n  bogus: 1\n  other: 2\n")
    with pytest.raises(ConfigError, match=r"train\.bogus, train\.other"):
        load_config(p)


def test_wrong_type_names_key(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("train:\n  epochs: many\n")
    with pytest.raises(ConfigError, match=r"train\.epochs: expected an integer"):
        load_config(p)


def test_override_exponent_without_dot_is_a_number():
    assert load_config(None, ["train.lr=5e-4"]).train.lr == 5e-4


def test_override_and_round_trip():
    cfg = load_config(None, ["train.epochs=3", "train.lr=0.5"])
    assert cfg.train.epochs == 3 and cfg.train.lr == 0.5
    assert config_from_dict(config_to_dict(cfg)) == cfg


@pytest.mark.parametrize("bad", ["train.epochs", "=3", "train..lr=1"])
def test_bad_override(bad):
    with pytest.raises(ConfigError):
        parse_overrides([bad])


def test_missing_and_invalid_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "none.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("train: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(p)
