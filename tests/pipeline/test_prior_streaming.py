"""A pose-prior model (model.pose_prior=imu_radar) gives the same relative poses through the
streaming estimator (one frame at a time, dt from the stamps, R_pose_body from the calibration)
as through predict_sequence (windows, dt and R_pose_body from the dataset), and its untrained
rotation is the integrated gyro's."""
from __future__ import annotations

import cv2
import numpy as np
import torch

from hybrid.data.sequence import BoreasSequence, find_sequences
from hybrid.engine.estimator import Estimator
from hybrid.checkpoint import load_model, save_checkpoint
from hybrid.engine.inference import predict_sequence
from network.raci_net import RaciNet
from tiny import tiny_config


def test_streaming_prior_model_matches_predict_sequence(tiny_dataset, tmp_path):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = tiny_config(model={"pose_prior": "imu_radar", "radar_max_range_m": 30.0})
    model = RaciNet(cfg.model)
    path = save_checkpoint(tmp_path / "prior.pt", config=cfg, model_state=model.state_dict(), epoch=0,
                           loss_weights=torch.ones(6))
    model, cfg, _ = load_model(path)
    seq = BoreasSequence(find_sequences(tiny_dataset / "val")[0], cfg.data)
    pred = predict_sequence(model, seq, cfg.data, "cpu", chunk=cfg.train.val_chunk)
    # untrained residual: the rotation is the gyro's, close to the true relative rotation
    targets = np.stack([f.target for f in pred.frames])
    assert np.abs(pred.pose[:, 3:] - targets[:, 3:]).max() < np.radians(0.1)

    est = Estimator(None, seq.calib, model=model, config=cfg)
    imu = seq.imu_body()
    msgs = [(int(t), 0, "imu", k) for k, t in enumerate(imu.t_us)]
    msgs += [(int(t), 1, "radar", k) for k, t in enumerate(seq.radar_stamps_us)]
    msgs += [(int(t), 2, "camera", k) for k, t in enumerate(seq.camera_stamps_us)]
    out = []
    for t, _, sensor, k in sorted(msgs):
        if sensor == "imu":
            out += est.push_imu(t, imu.omega[k], imu.acc[k])
        elif sensor == "radar":
            out += est.push_radar(t, seq.load_radar(k))
        else:
            out += est.push_camera(t, cv2.imread(str(seq.camera_path(k)), cv2.IMREAD_COLOR)[..., ::-1])
    out += est.flush()
    net = [o for o in out if o.used_radar]
    assert len(net) == len(pred.frames)
    np.testing.assert_allclose(np.stack([o.rel_pose_radar for o in net]), pred.pose, rtol=1e-5, atol=1e-5)
