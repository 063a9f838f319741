"""Paper loss weights, weighted MSE, Gaussian NLL (diag and full), the combined objective."""
from __future__ import annotations

import pytest
import torch

from network.losses import (
    format_loss_weights, gaussian_nll_diag, gaussian_nll_full, loss_weights, raci_loss, weighted_mse,
)


def test_loss_weights_known_input():
    # component i: values {a_i, b_i}: mean and population std known
    targets = torch.tensor([[1.0, -3.0, 0.0, 2.0, 10.0, 0.5], [3.0, -1.0, 4.0, 2.0, 20.0, -0.5]])
    mean_abs = torch.tensor([2.0, 2.0, 2.0, 2.0, 15.0, 0.0])
    std = torch.tensor([1.0, 1.0, 2.0, 0.0, 5.0, 0.5])
    lam = 2.0
    torch.testing.assert_close(loss_weights(targets, lam), 1.0 / (mean_abs + lam * std))
    assert loss_weights(targets, lam)[0].item() == pytest.approx(0.25)


def test_format_like_table_1():
    table = format_loss_weights(torch.tensor([10.34, 0.33, 56.09, 178.05, 227.27, 39.05]))
    header, rule, values = table.splitlines()
    assert header.split(" | ")[0].strip() == "Δx" and header.split(" | ")[-1].strip() == "Δyaw"
    assert set(rule) == {"-"}
    assert [float(v) for v in values.split(" | ")] == [10.34, 0.33, 56.09, 178.05, 227.27, 39.05]


def test_weighted_mse_known_value():
    pred = torch.zeros(2, 6)
    target = torch.tensor([[1.0, 0, 0, 0, 0, 0], [0, 2.0, 0, 0, 0, 0]])
    weights = torch.tensor([3.0, 0.5, 1, 1, 1, 1])
    assert weighted_mse(pred, target, weights).item() == pytest.approx((3.0 * 1 + 0.5 * 4) / 2)


def test_nll_diag_and_full_equal_the_gaussian_log_density():
    g = torch.Generator().manual_seed(0)
    pred = torch.randn(3, 2, 6, generator=g, dtype=torch.float64)
    target = torch.randn(3, 2, 6, generator=g, dtype=torch.float64)
    log_var = torch.randn(3, 2, 6, generator=g, dtype=torch.float64)
    cov_diag = torch.diag_embed(log_var.exp())
    a = torch.randn(3, 2, 6, 6, generator=g, dtype=torch.float64)
    cov_full = a @ a.transpose(-1, -2) + 0.1 * torch.eye(6, dtype=torch.float64)
    for nll, cov in ((gaussian_nll_diag(pred, target, log_var), cov_diag), (gaussian_nll_full(pred, target, cov_full), cov_full)):
        ref = -torch.distributions.MultivariateNormal(pred, covariance_matrix=cov).log_prob(target).mean()
        assert nll.item() == pytest.approx(ref.item(), rel=1e-10)
    assert gaussian_nll_full(pred, target, cov_diag).item() == pytest.approx(gaussian_nll_diag(pred, target, log_var).item())


def test_raci_loss_switches_from_mse_to_nll_and_adds_radar_aux():
    pred, target = torch.zeros(1, 2, 6), torch.ones(1, 2, 6)
    log_var = torch.zeros(1, 2, 6)
    w = torch.ones(6)
    warm = raci_loss(pred, target, w, use_nll=False)
    assert warm["total"] is warm["mse"] and "nll" not in warm
    nll = raci_loss(pred, target, w, use_nll=True, log_var=log_var)
    assert torch.equal(nll["total"], nll["nll"])
    half = raci_loss(pred, target, w, use_nll=True, log_var=log_var, nll_weight=0.5)
    assert half["total"].item() == pytest.approx(0.5 * nll["nll"].item())
    aux = raci_loss(pred, target, w, use_nll=False, radar_pose_aux=torch.zeros(1, 2, 3),
                    radar_target=torch.tensor([[[1.0, 1.0, 0.0]] * 2]), radar_aux_weight=2.0)
    assert aux["radar_svd"].item() == pytest.approx(1.0)
    assert aux["total"].item() == pytest.approx(warm["mse"].item() + 2.0)
    # correspondence loss: keypoint (10, 0) m, target 1 m forward -> true match (9, 0); pseudo (11, 0)
    kp = torch.tensor([10.0, 0.0]).expand(1, 2, 1, 2)
    match = raci_loss(pred, target, w, use_nll=False, radar_target=torch.tensor([[[1.0, 0.0, 0.0]] * 2]),
                      radar_matches=(kp, kp + 1.0 * torch.tensor([1.0, 0.0])), radar_half_extent_m=64.0,
                      radar_match_weight=3.0)
    assert match["radar_match"].item() == pytest.approx(1.5)  # Huber(2 m, delta 1) = 1.5
    assert match["total"].item() == pytest.approx(warm["mse"].item() + 3.0 * 1.5)
    with pytest.raises(ValueError, match="radar_match_weight > 0 needs radar_matches"):
        raci_loss(pred, target, w, use_nll=False, radar_match_weight=1.0)


def test_loss_weights_reject_wrong_width():
    with pytest.raises(ValueError, match=r"targets: expected shape \(N, 6\) = \(\*, 6\), got \(4, 5\)"):
        loss_weights(torch.zeros(4, 5), 1.0)


def test_loss_weights_reject_constant_zero_component():
    targets = torch.ones(3, 6)
    targets[:, 2] = 0.0
    with pytest.raises(ValueError, match=r"is 0 for \['Δz'\]"):
        loss_weights(targets, 1.0)


def test_loss_weights_reject_negative_lambda():
    with pytest.raises(ValueError, match="lam: expected >= 0, got -1"):
        loss_weights(torch.ones(3, 6), -1.0)


def test_nll_needs_its_covariance():
    with pytest.raises(ValueError, match="needs log_var"):
        raci_loss(torch.zeros(1, 1, 6), torch.zeros(1, 1, 6), torch.ones(6), use_nll=True)
    with pytest.raises(ValueError, match="needs cov"):
        raci_loss(torch.zeros(1, 1, 6), torch.zeros(1, 1, 6), torch.ones(6), use_nll=True, covariance="full")


def test_pose_loss_rejects_shape_mismatch():
    with pytest.raises(ValueError, match=r"expected pred and target of the same shape \(\.\.\., 6\)"):
        weighted_mse(torch.zeros(2, 6), torch.zeros(3, 6), torch.ones(6))


def test_detached_nll_trains_the_covariance_and_leaves_the_pose_to_the_mse():
    g = torch.Generator().manual_seed(1)
    target = torch.randn(2, 3, 6, generator=g)
    weights = torch.rand(6, generator=g) + 0.5

    def grads(detach):
        pose = torch.randn(2, 3, 6, generator=torch.Generator().manual_seed(2)).requires_grad_()
        log_var = torch.full((2, 3, 6), -3.0, requires_grad=True)
        terms = raci_loss(pose, target, weights, use_nll=True, log_var=log_var, nll_detach_pose=detach)
        terms["total"].backward()
        return pose, log_var, terms

    pose, log_var, terms = grads(detach=True)
    assert terms["total"].item() == pytest.approx(terms["mse"].item() + terms["nll"].item())
    # the pose gradient is the weighted MSE's alone: 2 w (pred - target) / (B W)
    torch.testing.assert_close(pose.grad, 2 * weights * (pose.detach() - target) / 6)
    # the covariance still gets the NLL gradient ½ (1 - e² / σ²) / (B W)
    e2 = (pose.detach() - target) ** 2
    torch.testing.assert_close(log_var.grad, 0.5 * (1 - e2 * torch.exp(torch.tensor(3.0))) / 6)
    pose_nd, _, _ = grads(detach=False)  # without: the pose gradient is e / σ² (precision-weighted)
    torch.testing.assert_close(pose_nd.grad, (pose_nd.detach() - target) * torch.exp(torch.tensor(3.0)) / 6)
