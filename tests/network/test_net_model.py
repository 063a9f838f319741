"""RaciNet wiring: shapes, masks, gradients, fusion modes, ablations, blackout, streaming, overfit."""
from __future__ import annotations

import pytest
import torch

from network.losses import weighted_mse
from network.raci_net import RaciNet


@pytest.mark.parametrize("batch", [1, 3])
def test_output_shapes(tiny_cfg, make_inputs, batch):
    cfg = tiny_cfg()
    net = RaciNet(cfg)
    out = net(**make_inputs(cfg, batch=batch, frames=2))
    assert out.pose.shape == (batch, 2, 6)
    assert out.log_var.shape == (batch, 2, 6)
    assert out.cov.shape == (batch, 2, 6, 6)
    assert out.radar_pose_aux.shape == (batch, 2, 3)
    assert out.flags.shape == (batch, 2, 2)
    h, c = out.state
    assert h.shape == c.shape == (cfg.temporal_layers, batch, cfg.temporal_hidden_dim)
    assert set(out.masks) == {f"{s}_{m}" for s in ("self", "cross") for m in ("imu", "radar", "camera")}
    for name, mask in out.masks.items():
        assert mask.shape[:2] == (batch, 2), name


def test_masks_in_unit_interval(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    out = RaciNet(cfg)(**make_inputs(cfg, batch=2, frames=3))
    for name, mask in out.masks.items():
        assert mask.min() >= 0.0 and mask.max() <= 1.0, name


def test_log_var_within_clamp(tiny_cfg, make_inputs):
    cfg = tiny_cfg(log_var_min=-2.0, log_var_max=-1.0)
    net = RaciNet(cfg)
    torch.nn.init.constant_(net.covariance_head.mlp[-1].bias, 50.0)
    out = net(**make_inputs(cfg))
    assert torch.allclose(out.log_var, torch.full_like(out.log_var, -1.0))


def test_gradients_reach_every_encoder(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    net = RaciNet(cfg)
    out = net(**make_inputs(cfg, batch=2, frames=2))
    # the score decoder only shapes the match weights, i.e. it learns through the auxiliary SVD pose
    (out.pose.square().sum() + out.log_var.sum() + out.radar_pose_aux.square().sum()).backward()
    probes = {
        "radar unet first conv": net.radar_encoder.unet.encoder[0][0].weight,
        "radar detector decoder": net.radar_encoder.unet.detector_decoder.head.weight,
        "radar score decoder": net.radar_encoder.unet.score_decoder.head.weight,
        "radar desc projection": net.radar_encoder.desc_proj.weight,
        "radar post FC": net.radar_encoder.post_fc.weight,
        "camera feature encoder": net.camera_encoder.feature_encoder.stem[0].weight,
        "camera context encoder": net.camera_encoder.context_encoder.stem[0].weight,
        "camera GRU": net.camera_encoder.update.gru.conv_q.weight,
        "imu LSTM": net.imu_encoder.lstm.weight_ih_l0,
        "fusion": net.fusion.cross_attention["radar"][0].weight,
        "temporal": net.temporal.lstm.weight_ih_l0,
        "covariance head": net.covariance_head.mlp[0].weight,
    }
    for name, param in probes.items():
        assert param.grad is not None and param.grad.abs().sum() > 0, name


@pytest.mark.parametrize("fusion", ["two_stage", "soft", "concat"])
@pytest.mark.parametrize("covariance", ["diag", "full"])
def test_fusion_modes_and_covariance_spd(tiny_cfg, make_inputs, fusion, covariance):
    cfg = tiny_cfg(fusion=fusion, covariance=covariance)
    out = RaciNet(cfg)(**make_inputs(cfg, batch=2, frames=2))
    assert torch.isfinite(out.pose).all()
    cov = out.cov
    assert torch.allclose(cov, cov.transpose(-1, -2), atol=1e-6)
    assert (torch.linalg.eigvalsh(cov) > 0).all()
    assert torch.allclose(out.log_var, torch.log(torch.diagonal(cov, dim1=-2, dim2=-1)), atol=1e-5)
    if fusion == "concat":
        assert out.masks == {}
    if fusion == "soft":
        assert set(out.masks) == {"soft"}


@pytest.mark.parametrize(
    "switches",
    [(True, False, False), (False, True, False), (False, False, True),
     (False, True, True), (True, False, True), (True, True, False)],
    ids=["radar", "camera", "imu", "no-radar", "no-camera", "no-imu"],
)
def test_ablations_run_with_disabled_inputs_none(tiny_cfg, make_inputs, switches):
    use_radar, use_camera, use_imu = switches
    cfg = tiny_cfg(use_radar=use_radar, use_camera=use_camera, use_imu=use_imu)
    inputs = make_inputs(cfg, batch=2, frames=2)
    for name, used in (("radar", use_radar), ("camera", use_camera), ("imu", use_imu)):
        if not used:
            inputs[name] = None
    net = RaciNet(cfg)
    out = net(**inputs)
    assert out.pose.shape == (2, 2, 6) and torch.isfinite(out.pose).all()
    assert (out.radar_pose_aux is None) == (not use_radar)
    assert not hasattr(net, "camera_encoder") or use_camera


def test_camera_blackout_is_finite_and_ignores_the_image(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    net = RaciNet(cfg).eval()
    inputs = make_inputs(cfg, batch=2, frames=3)
    inputs["camera_valid"][0, 2] = False  # frames 1 and 2 of sample 0 lose the camera
    inputs["camera"][0, 2] = float("nan")
    out = net(**inputs)
    assert torch.isfinite(out.pose).all() and torch.isfinite(out.cov).all()
    assert out.flags[0, :, 0].tolist() == [1.0, 0.0, 0.0]
    other = dict(inputs, camera=inputs["camera"].clone())
    other["camera"][0, 2] = 0.3
    assert torch.equal(net(**other).pose, out.pose)
    # gradients stay finite too
    net.train()
    net(**inputs).pose.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)


def test_radar_blackout_gives_finite_gradients(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    net = RaciNet(cfg)
    inputs = make_inputs(cfg, batch=1, frames=2)
    inputs["radar_valid"][:] = False
    out = net(**inputs)
    assert out.flags[0, :, 1].tolist() == [0.0, 0.0]
    (out.pose.sum() + out.radar_pose_aux.square().sum()).backward()
    assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)


def test_degenerate_kabsch_input_has_finite_gradient():
    from network.kabsch import weighted_kabsch_2d

    pts = torch.zeros(1, 4, 2, requires_grad=True)
    weighted_kabsch_2d(pts, pts, torch.ones(1, 4)).sum().backward()
    assert torch.isfinite(pts.grad).all()


def test_zeros_missing_camera_is_not_learned(tiny_cfg):
    net = RaciNet(tiny_cfg(missing_camera="zeros"))
    assert not net.missing_camera.requires_grad and torch.count_nonzero(net.missing_camera) == 0


def test_window_equals_streaming_steps(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    net = RaciNet(cfg).eval()
    x = make_inputs(cfg, batch=2, frames=3, seed=3)
    with torch.no_grad():
        window = net(**x)
        state, poses, covs = None, [], []
        for k in range(3):
            out = net.step(
                x["radar"][:, k:k + 2], x["camera"][:, k:k + 2], x["imu"][:, k],
                x["camera_valid"][:, k:k + 2], x["radar_valid"][:, k:k + 2], state,
            )
            state = out.state
            poses.append(out.pose[:, 0])
            covs.append(out.cov[:, 0])
    torch.testing.assert_close(torch.stack(poses, 1), window.pose, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(torch.stack(covs, 1), window.cov, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(state[0], window.state[0], atol=1e-5, rtol=1e-4)


def _count_encoder_calls(net) -> dict[str, int]:
    calls = {"unet": 0, "fmap": 0}

    def hook(name):
        return lambda module, inputs, output: calls.__setitem__(name, calls[name] + inputs[0].shape[0])

    net.radar_encoder.unet.register_forward_hook(hook("unet"))
    net.camera_encoder.feature_encoder.register_forward_hook(hook("fmap"))
    return calls


def _stream(net, x, flags, use_cache):
    state, cache, poses, covs = None, None, [], []
    for k in range(len(flags)):
        out = net.step(x["radar"][:, k:k + 2], x["camera"][:, k:k + 2], x["imu"][:, k],
                       flags[k], x["radar_valid"][:, k:k + 2], state, cache if use_cache else None)
        state, cache = out.state, out.cache
        poses.append(out.pose[:, 0])
        covs.append(out.cov[:, 0])
    return torch.stack(poses, 1), torch.stack(covs, 1)


def test_streaming_with_the_encoding_cache_equals_the_window(tiny_cfg, make_inputs):
    """Passing each step's cache to the next gives the window's outputs while every scan goes
    through the radar UNet and every image through the camera feature encoder once."""
    cfg = tiny_cfg()
    net = RaciNet(cfg).eval()
    x = make_inputs(cfg, batch=2, frames=4, seed=5)
    x["camera_valid"][0, 2] = False  # an invalid image is cached as invalid, and reused as such
    calls = _count_encoder_calls(net)
    with torch.no_grad():
        window = net(**x)
        calls.update(unet=0, fmap=0)
        pose, cov = _stream(net, x, [x["camera_valid"][:, k:k + 2] for k in range(4)], use_cache=True)
    torch.testing.assert_close(pose, window.pose, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(cov, window.cov, atol=1e-5, rtol=1e-4)
    assert calls == {"unet": 2 * (2 + 3), "fmap": 2 * (2 + 3)}  # batch 2 x (2, then 1 per frame)


def test_stream_cache_is_not_used_when_the_validity_changed(tiny_cfg, make_inputs):
    """Image 2 is valid as frame 1's second image but invalid as frame 2's first (a camera gap
    found later): its cached map came from other input, so it is encoded again."""
    cfg = tiny_cfg()
    net = RaciNet(cfg).eval()
    x = make_inputs(cfg, batch=2, frames=4, seed=6)
    flags = [x["camera_valid"][:, k:k + 2].clone() for k in range(4)]
    flags[2][0, 0] = False
    calls = _count_encoder_calls(net)
    with torch.no_grad():
        reference = _stream(net, x, flags, use_cache=False)
        calls.update(unet=0, fmap=0)
        cached = _stream(net, x, flags, use_cache=True)
    torch.testing.assert_close(cached[0], reference[0], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(cached[1], reference[1], atol=1e-5, rtol=1e-4)
    assert calls == {"unet": 2 * (2 + 3), "fmap": 2 * (2 + 3) + 2}


def test_overfits_a_tiny_batch(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    net = RaciNet(cfg)
    x = make_inputs(cfg, batch=2, frames=2, seed=1)
    target = torch.randn(2, 2, 6, generator=torch.Generator().manual_seed(2)) * 0.5
    weights = torch.ones(6)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):
        opt.zero_grad()
        loss = weighted_mse(net(**x).pose, target, weights)
        loss.backward()
        opt.step()
        losses.append(loss.item())
        if losses[-1] < losses[0] / 10:
            break
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1], len(losses))


def test_imu_normalisation_is_in_the_state_dict(tiny_cfg):
    state = RaciNet(tiny_cfg()).state_dict()
    assert "imu_encoder.imu_mean" in state and "imu_encoder.imu_std" in state


# ---------------------------------------------------------------- bad inputs
def test_wrong_radar_shape_names_it(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg)
    x["radar"] = x["radar"][..., :-1]
    with pytest.raises(ValueError, match=r"radar: expected shape \(B, W\+1, 1, P, P\) = \(\*, \*, 1, 32, 32\), got"):
        RaciNet(cfg)(**x)


def test_wrong_camera_size_names_it(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg)
    x["camera"] = torch.rand(2, 3, 3, 16, 40)
    with pytest.raises(ValueError, match=r"camera: expected shape .*32, 40\), got \(2, 3, 3, 16, 40\)"):
        RaciNet(cfg)(**x)


def test_window_mismatch_between_modalities(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg, frames=2)
    x["imu"] = torch.randn(2, 3, cfg.imu_samples, 6)
    with pytest.raises(ValueError, match="inputs disagree on batch/window"):
        RaciNet(cfg)(**x)


def test_non_bool_valid_flags(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg)
    x["camera_valid"] = x["camera_valid"].float()
    with pytest.raises(TypeError, match="camera_valid: expected a bool tensor"):
        RaciNet(cfg)(**x)


def test_required_modality_missing(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg)
    x["imu"] = None
    with pytest.raises(ValueError, match=r"imu: required by the config \(use_imu=true\) but got None"):
        RaciNet(cfg)(**x)


def test_integer_images_rejected(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg)
    x["camera"] = (x["camera"] * 255).to(torch.uint8)
    with pytest.raises(TypeError, match="camera: expected a floating-point tensor"):
        RaciNet(cfg)(**x)


def test_step_rejects_a_window(tiny_cfg, make_inputs):
    cfg = tiny_cfg()
    x = make_inputs(cfg, frames=2)
    with pytest.raises(ValueError, match=r"radar_pair: expected shape \(B, 2, 1, P, P\)"):
        RaciNet(cfg).step(x["radar"], x["camera"][:, :2], x["imu"][:, 0])
