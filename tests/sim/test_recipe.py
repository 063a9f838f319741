"""Recipes: the tiny dataset in parallel processes, and one test per malformed recipe."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from hybrid.data.sequence import BoreasSequence
from hybrid.errors import ConfigError, SimulationError
from hybrid.sim.recipe import load_recipe, simulate_recipe

REPO = Path(__file__).resolve().parents[2]
TINY_RECIPE = REPO / "configs" / "sim" / "tiny.yaml"


def test_tiny_recipe_in_two_processes(tmp_path):
    splits = simulate_recipe(TINY_RECIPE, tmp_path, workers=2, progress=False)
    assert {k: len(v) for k, v in splits.items()} == {"train": 2, "val": 1, "test": 1}
    listing = yaml.safe_load((tmp_path / "dataset.yaml").read_text())
    weathers = {split: [s["weather"] for s in seqs] for split, seqs in listing["splits"].items()}
    assert weathers == {"train": ["sunny", "snow"], "val": ["night"], "test": ["fog"]}
    for split, paths in splits.items():
        for p in paths:
            assert p.parent == tmp_path / split
            seq = BoreasSequence(p)
            assert seq.weather in weathers[split] and len(seq) >= 8
            assert seq.radar_bins == 128 and seq.load_camera(0, 128, 160).shape == (128, 160, 3)
    test_meta = BoreasSequence(splits["test"][0]).metadata
    assert test_meta["strength"] == 1.5 and len(test_meta["faults"]["dropped_radar_scans"]) == 1
    assert BoreasSequence(splits["train"][1]).metadata["seed"] == 2  # seed + index of weather
    with pytest.raises(SimulationError, match="already exists"):
        simulate_recipe(TINY_RECIPE, tmp_path, workers=1, progress=False)


def test_default_recipe_is_valid_and_covers_every_weather():
    from hybrid.constants import WEATHERS
    from hybrid.sim.trajectory_spec import parse_trajectory_spec

    recipe = load_recipe(REPO / "configs" / "sim" / "default.yaml")
    for split in ("train", "val", "test"):
        jobs = [j for j in recipe.jobs if j.split == split]
        assert {j.weather for j in jobs} == set(WEATHERS), split
        if split != "train":
            assert all(parse_trajectory_spec(j.trajectory).length_m >= 1000 for j in jobs)
    train = {j.trajectory for j in recipe.jobs if j.split == "train"}
    held_out = {j.trajectory for j in recipe.jobs if j.split != "train" and "demo" in j.trajectory}
    assert not any("2021-09-02" in t for t in train) and all("2021-09-02" in t for t in held_out)


def test_weather_sweep_drives_one_route_in_every_weather(tmp_path):
    from hybrid.constants import WEATHERS

    sweep = load_recipe(REPO / "configs" / "sim" / "weather_sweep.yaml")
    assert {j.weather for j in sweep.jobs} == set(WEATHERS) and {j.seed for j in sweep.jobs} == {305}
    study_seeds = {j.seed for j in load_recipe(REPO / "configs" / "sim" / "default.yaml").jobs
                   if "procedural" in j.trajectory}
    assert 305 not in study_seeds  # an unseen route
    # same_seed: the same route and ground truth; only the sensor data differs with the weather
    tiny = yaml.safe_load(TINY_RECIPE.read_text())
    recipe = _write(tmp_path, yaml.safe_dump({"sim": tiny.get("sim") or {}, "splits": {"test": [
        {"trajectory": "procedural:40", "weathers": ["sunny", "snow"], "seed": 7, "same_seed": True}]}}))
    paths = simulate_recipe(recipe, tmp_path / "out", workers=1, progress=False)["test"]
    gt = [(p / "applanix" / "gps_post_process.csv").read_text() for p in paths]
    assert gt[0] == gt[1]
    radar = [sorted((p / "radar").iterdir())[3].read_bytes() for p in paths]
    assert radar[0] != radar[1]


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "r.yaml"
    p.write_text(text)
    return p


ENTRY = '{trajectory: "procedural:40", weathers: [sunny], seed: 1}'


@pytest.mark.parametrize("text, error, message", [
    (f"splits: {{train: [{ENTRY}]}}\nextra: 1\n", ConfigError, r"unknown recipe key\(s\) \['extra'\]"),
    ("sim: {}\n", ConfigError, "'splits' must be a non-empty mapping"),
    ("splits: {train: []}\n", ConfigError, r"splits.train: expected a non-empty list"),
    ("splits: {Train!: [" + ENTRY + "]}\n", ConfigError, "split name 'Train!'"),
    ('splits: {train: [{trajectory: "procedural:40", weathers: [sunny], seed: 1, speed: 3}]}\n',
     ConfigError, r"r.yaml:splits.train\[0\].speed"),
    ('splits: {train: [{trajectory: "procedural:40", weathers: [hail], seed: 1}]}\n',
     SimulationError, r"splits.train\[0\]: unknown weather 'hail'"),
    ('splits: {train: [{trajectory: "spiral", weathers: [sunny], seed: 1}]}\n',
     SimulationError, r"splits.train\[0\]: trajectory spec 'spiral'"),
    ('splits: {train: [{trajectory: "procedural:40", weathers: [sunny], seed: 1, faults: [x:1]}]}\n',
     SimulationError, "unknown fault 'x'"),
    (f"splits: {{train: [{ENTRY}], val: [{ENTRY}]}}\n", SimulationError,
     "boreas-sim-sunny-proc40-s1 is already in split 'train'"),
    ("sim: {camera: {width: -3}}\nsplits: {train: [" + ENTRY + "]}\n", ConfigError,
     "CameraSimConfig.width must be > 0"),
])
def test_bad_recipe(tmp_path, text, error, message):
    with pytest.raises(error, match=message):
        load_recipe(_write(tmp_path, text))


def test_bad_worker_count(tmp_path):
    with pytest.raises(SimulationError, match="workers must be >= 1, got 0"):
        simulate_recipe(TINY_RECIPE, tmp_path, workers=0)
