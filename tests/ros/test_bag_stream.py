"""The bag source drives the streaming estimator to the same result as the folder's messages."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
pytest.importorskip("rosbags")

import hybrid  # noqa: E402
from hybrid.data.sequence import BoreasSequence  # noqa: E402
from hybrid.engine.estimator import Estimator  # noqa: E402
from hybrid.engine.stream import estimates  # noqa: E402
from hybrid.ros.bag import BagSource, OdometryBagWriter, export_bag, read_odometry_bag  # noqa: E402
from tiny import tiny_sim_config  # noqa: E402

SHIPPED = Path(hybrid.__file__).resolve().parent / "assets" / "raci_default.pt"


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from hybrid.sim.writer import simulate_sequence

    root = tmp_path_factory.mktemp("bagstream")
    seq_dir = simulate_sequence(root, "procedural:15", "night", 6, tiny_sim_config())
    return BoreasSequence(seq_dir), SHIPPED, export_bag(seq_dir, root / "drive.bag")


def test_estimator_from_bag_equals_estimator_from_folder(setup, tmp_path):
    seq, ckpt, bag = setup
    T0 = seq.poses("applanix").T_enu_sensor[0]
    src = BagSource(bag)
    est_bag = Estimator(ckpt, src.calibration, T0)
    online = list(estimates(est_bag, src))  # the bag's messages straight into the engine

    est_dir = Estimator(ckpt, seq.calib, T0)
    imu = seq.imu_body()
    msgs = [(int(t), 0, k) for k, t in enumerate(imu.t_us)]
    msgs += [(int(t), 1, k) for k, t in enumerate(seq.radar_stamps_us)]
    msgs += [(int(t), 2, k) for k, t in enumerate(seq.camera_stamps_us)]
    for t, kind, k in sorted(msgs):
        if kind == 0:
            est_dir.push_imu(t, imu.omega[k], imu.acc[k])
        elif kind == 1:
            est_dir.push_radar(t, seq.load_radar(k))
        else:
            est_dir.push_camera(t, cv2.imread(str(seq.camera_path(k)), cv2.IMREAD_COLOR)[..., ::-1])
    est_dir.flush()

    a, b = est_bag.result(), est_dir.result()
    np.testing.assert_array_equal(a.t_us, b.t_us)
    assert len(a.t_us) == len(seq.radar_stamps_us)
    np.testing.assert_allclose(a.T_w_b, b.T_w_b, atol=1e-9)
    np.testing.assert_allclose(a.cov_rot_trans, b.cov_rot_trans, rtol=1e-6, atol=1e-12)

    # The online estimates, as a mapping pipeline would record them.
    with OdometryBagWriter(tmp_path / "odom_db3") as out:
        for p in online:
            out.write(p.t_us, p.T_w_b, p.cov_rot_trans)
    t, T, _ = read_odometry_bag(tmp_path / "odom_db3")
    np.testing.assert_array_equal(t, [p.t_us for p in online])
    np.testing.assert_allclose(T, np.stack([p.T_w_b for p in online]), atol=1e-9)
