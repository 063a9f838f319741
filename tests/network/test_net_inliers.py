"""Radar inliers at a known rotation: labels from a known motion, the consensus translation,
the classifier's loss and gradients, the range mask and the matcher's spread."""
from __future__ import annotations

import torch

from network.config import ModelConfig
from network.inliers import InlierClassifier, consensus_mode, inlier_labels, inlier_loss, translation_votes
from network.kabsch import position_in_next_scan
from network.keypoints import softmax_match
from network.radar_encoder import MatchEvidence
from network.radar_encoders.under_the_radar import UnderTheRadar

MOTION = torch.tensor([[1.8, -0.3, 0.05]])  # T_k_k1 [t_x, t_y, yaw]


def _pair(n=60, n_right=20, seed=0):
    """Keypoints in scan k; the first n_right pseudo-points are right (within 0.2 m of the
    truth), the others uniformly wrong."""
    g = torch.Generator().manual_seed(seed)
    kp = (torch.rand(1, n, 2, generator=g) - 0.5) * 80.0
    truth = position_in_next_scan(kp, MOTION)
    pseudo = (torch.rand(1, n, 2, generator=g) - 0.5) * 80.0
    pseudo[:, :n_right] = truth[:, :n_right] + 0.1 * torch.randn(1, n_right, 2, generator=g)
    return kp, pseudo


def _evidence(n):
    ones = torch.ones(1, n)
    return MatchEvidence(kp_score=ones * 0.5, pseudo_score=ones * 0.5, similarity=ones * 0.9,
                         spread_m=ones * 0.5, lse=ones, in_range=ones.clone())


def test_labels_mark_exactly_the_right_matches():
    kp, pseudo = _pair()
    labels, valid = inlier_labels(kp, pseudo, MOTION, half_extent_m=64.0)
    assert labels[0, :20].eq(1).all() and labels[0, 20:].sum() <= 1  # a random one may land near
    assert valid.eq(1).all()
    # a keypoint whose true position leaves the image is not valid
    labels, valid = inlier_labels(torch.tensor([[[63.9, 0.0]]]), torch.zeros(1, 1, 2),
                                  torch.tensor([[-2.0, 0.0, 0.0]]), half_extent_m=64.0)
    assert valid.item() == 0


def test_votes_of_right_matches_are_the_true_translation_and_the_mode_finds_it():
    kp, pseudo = _pair()
    votes = translation_votes(kp, pseudo, MOTION[:, 2])
    torch.testing.assert_close(votes[0, :20].mean(0), MOTION[0, :2], atol=0.1, rtol=0)
    mode, density = consensus_mode(votes, torch.ones(1, 60))
    assert (mode[0] - MOTION[0, :2]).norm() < 0.3
    assert density[0, :20].min() > density[0, 20:].max()


def test_untrained_classifier_fits_the_translation_through_two_thirds_outliers():
    kp, pseudo = _pair()
    clf = InlierClassifier(hidden_dim=8, range_scale_m=64.0)
    fit = clf(kp, pseudo, _evidence(60), MOTION[:, 2], MOTION[:, 2])
    assert (fit.translation[0] - MOTION[0, :2]).norm() < 0.1
    uniform = translation_votes(kp, pseudo, MOTION[:, 2]).mean(1)  # what equal weights give
    assert (uniform[0] - MOTION[0, :2]).norm() > 2.0
    assert fit.quality.shape == (1, 5) and 0.2 < fit.quality[0, 0] < 0.6  # ~1/3 of the mass


def test_range_mask_removes_matches_from_the_fit():
    kp, pseudo = _pair()
    ev = _evidence(60)
    ev.in_range[:, :20] = 0.0  # hide every right match
    fit = InlierClassifier(8, 64.0)(kp, pseudo, ev, MOTION[:, 2], MOTION[:, 2])
    assert fit.prob[0, :20].eq(0).all()
    assert (fit.translation[0] - MOTION[0, :2]).norm() > 1.0


def test_inlier_loss_trains_the_classifier_towards_the_labels():
    torch.manual_seed(0)
    kp, pseudo = _pair(seed=1)
    ev = _evidence(60)
    ev.similarity = torch.cat([torch.full((1, 20), 0.95), torch.full((1, 40), 0.6)], dim=1)
    # the geometric start sees a wrong consensus when told a wrong yaw; the learned part must
    # lean on the similarity instead
    clf = InlierClassifier(8, 64.0)
    labels, valid = inlier_labels(kp, pseudo, MOTION, 64.0)
    opt = torch.optim.Adam(clf.parameters(), lr=0.05)
    first = None
    for _ in range(60):
        fit = clf(kp, pseudo, ev, MOTION[:, 2] + 0.2, MOTION[:, 2])
        loss = inlier_loss(fit.logits, labels, valid)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first
    fit = clf(kp, pseudo, ev, MOTION[:, 2] + 0.2, MOTION[:, 2])
    assert fit.prob[0, :20].mean() > 3 * fit.prob[0, 20:].mean()


def test_matcher_spread_is_small_for_a_sharp_match_and_large_for_a_flat_one():
    desc_map = torch.nn.functional.normalize(torch.randn(1, 16, 8, 8), dim=1)
    sharp = desc_map[:, :, 3, 5][:, None]  # exactly one cell's descriptor
    flat = torch.zeros(1, 1, 16)  # equal logits everywhere
    out = softmax_match(torch.cat([sharp, flat], 1), desc_map, 1, 0.01, 0, with_stats=True)
    torch.testing.assert_close(out[0, 0, :2], torch.tensor([5.0, 3.0]), atol=1e-3, rtol=0)
    assert out[0, 0, 2] < 1e-3 and out[0, 1, 2] > 5.0  # uniform over 8 x 8: variance 10.5 px^2
    torch.testing.assert_close(out[0, 1, 3], torch.log(torch.tensor(64.0)), atol=1e-5, rtol=0)


def test_encoder_range_mask_zeroes_the_far_keypoints():
    cfg = ModelConfig(radar_px=64, radar_res_m=1.0, radar_patch_px=16, radar_unet_channels=(4, 8),
                      radar_match_chunk=0, radar_desc_proj_channels=2, radar_feature_dim=8,
                      radar_max_range_m=30.0, use_camera=False)
    enc = UnderTheRadar(cfg)
    out = enc(torch.rand(1, 2, 1, 64, 64))
    far = out.matches.keypoints_m.norm(dim=-1) > 30.0
    assert far.any() and (~far).any()
    assert out.matches.weights[far].eq(0).all() and out.matches.evidence.in_range[far].eq(0).all()
    assert out.matches.weights[~far].gt(0).all()


def test_descriptor_loss_is_small_at_the_true_cell_and_large_elsewhere():
    from network.kabsch import metres_to_pixel, pixel_to_metres
    from network.keypoints import sample_at
    from network.radar_encoders.under_the_radar import radar_descriptor_loss

    uv = torch.tensor([[[3.0, 4.0], [10.5, 2.0]]])
    torch.testing.assert_close(metres_to_pixel(pixel_to_metres(uv, 16, 0.5), 16, 0.5), uv)
    torch.manual_seed(0)
    # one distinct descriptor per cell of a 16 x 16 map; scan k+1 = scan k (no motion)
    desc_map = torch.nn.functional.normalize(torch.randn(1, 64, 16, 16), dim=1)
    kp_uv = torch.tensor([[[3.0, 4.0], [9.0, 12.0], [6.0, 6.0]]])
    desc_kp = torch.nn.functional.normalize(sample_at(desc_map, kp_uv, 16), dim=-1)
    kp_m = pixel_to_metres(kp_uv, 16, 1.0)[:, None]  # (B, W, N, 2)
    match = softmax_match(desc_kp, desc_map, 1, 0.05, 0, with_stats=True)
    lse = match[..., 3][:, None]
    still = radar_descriptor_loss(kp_m, lse, desc_kp, desc_map, torch.zeros(1, 1, 3), 16, 1.0, 0.05)
    moved = radar_descriptor_loss(kp_m, lse, desc_kp, desc_map, torch.tensor([[[2.0, 1.0, 0.0]]]), 16, 1.0, 0.05)
    assert float(still) < 0.05 and float(moved) > 10.0
