"""The README's streaming example, run as it stands: a generator of messages through the engine
gives the estimates of the replay of the same drive (hybrid.engine.replay)."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _example() -> str:
    text = README.read_text()
    section = text[text.index("## Streaming API"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_streaming_example_runs_and_equals_the_replay(tiny_dataset, tiny_checkpoint, tmp_path,
                                                                 capsys):
    from hybrid.checkpoint import load_model
    from hybrid.data.sequence import BoreasSequence
    from hybrid.engine.replay import replay_sequence
    from hybrid.engine.smoothing import GnssOptions, gnss_fixes
    from hybrid.sources.boreas import BoreasSource

    code = _example()
    assert len(code.strip().splitlines()) <= 20  # a short example
    seq_dir = next((tiny_dataset / "val").iterdir())
    model, cfg, _ = load_model(tiny_checkpoint)
    seq = BoreasSequence(seq_dir, cfg.data)
    fixes = gnss_fixes(seq, GnssOptions())
    # a user's recording: (t_us, kind, payload), from the drive's files
    payload = {"imu": lambda m: (m.omega_b, m.acc_b), "radar": lambda m: m.scan,
               "camera": lambda m: m.rgb, "gnss": lambda m: (m.pos_enu, m.sigma_m)}
    sensor_log = [(m.t_us, m.kind, payload[m.kind](m)) for m in BoreasSource(seq, fixes)]
    (tmp_path / "drive").symlink_to(seq_dir)
    (tmp_path / "raci.pt").symlink_to(tiny_checkpoint)
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        namespace = {"sensor_log": sensor_log}
        exec(compile(code, "README.md", "exec"), namespace)
    finally:
        os.chdir(here)
    printed = capsys.readouterr().out.strip().splitlines()
    replay = replay_sequence(seq, model, cfg, np.eye(4), gnss_fixes=fixes)
    assert len(printed) == len(replay.estimates) > 10
    got, ref = namespace["trajectory"], replay.segments[-1]
    np.testing.assert_array_equal(got.t_us, ref.t_us)
    np.testing.assert_allclose(got.T_w_b, ref.T_w_b, atol=1e-6)
    np.testing.assert_allclose(got.cov_rot_trans, ref.cov_rot_trans, rtol=1e-4, atol=1e-12)
