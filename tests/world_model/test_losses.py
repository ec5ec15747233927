"""DynamicsLoss: L1 + shift-tolerant LPIPS; clear error when the perceptual loss is unavailable."""

import sys

import pytest
import torch

from sitcom_gym.world_model.losses import DynamicsLoss, PerceptualLossUnavailable, make_perceptual_loss
from tiny_vla import tiny_vla


def test_perceptual_loss_unavailable_gives_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "stlpips_pytorch", None)  # import now raises ImportError
    with pytest.raises(PerceptualLossUnavailable, match="stlpips-pytorch.*perceptual_weight to 0"):
        DynamicsLoss(perceptual_weight=0.5)
    loss = DynamicsLoss(perceptual_weight=0.0)  # weight 0: no perceptual net needed
    assert loss.perceptual_name == "none" and loss.perceptual_net is None


def test_unknown_perceptual_name_and_bad_weights():
    with pytest.raises(ValueError, match="Unknown perceptual loss"):
        make_perceptual_loss("vgg_lpips")
    with pytest.raises(ValueError, match="l1_weight"):
        DynamicsLoss(l1_weight=-1, perceptual_weight=0)


def test_loss_values_and_lpips_budget():
    torch.manual_seed(0)
    loss_fn = DynamicsLoss(l1_weight=1.0, perceptual_weight=1.0, state_weight=0.0, perceptual_batch=2,
                           perceptual_every=2)
    assert loss_fn.perceptual_name == "stlpips_alex_shift_tolerant"
    assert not any(p.requires_grad for p in loss_fn.perceptual_net.parameters())
    a = torch.rand(3, 3, 32, 32)
    same, terms = loss_fn(a, a, torch.zeros(3, 7), torch.zeros(3, 7))
    assert terms["l1"] == 0 and terms["lpips"] == pytest.approx(0, abs=1e-6)
    b = torch.rand(3, 3, 32, 32, requires_grad=True)
    _, terms_odd = loss_fn(b, a, torch.zeros(3, 7), torch.zeros(3, 7))  # 2nd call: LPIPS skipped
    assert "lpips" not in terms_odd
    loss, terms = loss_fn(b, a, torch.zeros(3, 7), torch.zeros(3, 7))
    assert terms["lpips"] > 0.01
    assert terms["loss"] == pytest.approx(terms["l1"] + 2 * terms["lpips"], rel=1e-5)  # weight x every
    loss.backward()
    assert b.grad is not None and b.grad.abs().sum() > 0


def test_state_term_is_scaled_by_std():
    loss_fn = DynamicsLoss(perceptual_weight=0.0)
    x = torch.zeros(1, 3, 8, 8)
    _, terms = loss_fn(x, x, torch.full((1, 7), 2.0), torch.zeros(1, 7), state_std=torch.full((7,), 4.0))
    assert terms["state_l1"] == pytest.approx(0.5)


def test_motion_weighting_emphasises_changed_pixels():
    prev = torch.zeros(1, 3, 8, 8)
    true = prev.clone()
    true[..., :2, :2] = 1.0  # 4 of 64 pixels change
    pred = prev.clone()  # predicts "no change"
    plain = DynamicsLoss(perceptual_weight=0.0, state_weight=0.0)
    weighted = DynamicsLoss(perceptual_weight=0.0, state_weight=0.0, motion_weight=15.0)
    zeros = torch.zeros(1, 7)
    loss_plain, _ = plain(pred, true, zeros, zeros, prev_frames=prev)
    loss_weighted, terms = weighted(pred, true, zeros, zeros, prev_frames=prev)
    assert terms["l1"] == pytest.approx(4 / 64)
    assert float(loss_weighted) == pytest.approx(10 * 16 * 4 / 64)  # l1_weight x (1 + 15) on moved pixels
    assert float(loss_plain) == pytest.approx(10 * 4 / 64)
    with pytest.raises(ValueError, match="prev_frames"):
        weighted(pred, true, zeros, zeros)


def test_mse_term_adds_weighted_squared_error():
    prev = torch.zeros(1, 3, 8, 8)
    true = prev.clone()
    true[..., :2, :2] = 0.5
    loss_fn = DynamicsLoss(l1_weight=0.0, perceptual_weight=0.0, state_weight=0.0, motion_weight=2.0, mse_weight=3.0)
    loss, terms = loss_fn(prev, true, torch.zeros(1, 7), torch.zeros(1, 7), prev_frames=prev)
    # moved pixels: weight 1 + 2 * 0.5 = 2, squared error 0.25, on 4 of 64 pixels
    assert terms["mse"] == pytest.approx(2 * 0.25 * 4 / 64)
    assert float(loss) == pytest.approx(3 * terms["mse"])


def test_policy_consistency_is_zero_on_true_frames_and_trains_the_frames_only():
    from sitcom_gym.world_model.losses import PolicyConsistencyLoss

    policy = tiny_vla()
    loss_fn = PolicyConsistencyLoss(policy, action_weight=1.0, object_weight=2.0, max_frames=4)
    torch.manual_seed(1)
    true = torch.rand(2, 3, 3, 16, 16)
    states = torch.randn(2, 3, 7)
    words = loss_fn.encode_instructions(["move the square"] * 2)
    same, terms = loss_fn(true.clone(), true, states, words)
    assert same.item() == pytest.approx(0.0, abs=1e-6) and terms["object_l1"] == pytest.approx(0.0, abs=1e-6)
    pred = (true + 0.3 * torch.randn_like(true)).clamp(0, 1).requires_grad_(True)
    loss, terms = loss_fn(pred, true, states, words)
    assert terms["policy_kl"] > 0 and terms["object_l1"] > 0
    assert loss.item() == pytest.approx(terms["policy_kl"] + 2.0 * terms["object_l1"], rel=1e-5)
    loss.backward()
    # 4 of the 6 frames go through the VLA (evenly spaced): only those get a gradient
    touched = (pred.grad.reshape(6, -1).abs().sum(1) > 0).tolist()
    assert sum(touched) == 4 and touched[0] and touched[-1]
    assert all(p.grad is None for p in policy.model.parameters())  # the VLA stays frozen


def test_policy_consistency_rejects_bad_settings():
    from sitcom_gym.world_model.losses import PolicyConsistencyLoss

    with pytest.raises(ValueError, match="not both 0"):
        PolicyConsistencyLoss(tiny_vla(), action_weight=0.0, object_weight=0.0)
    with pytest.raises(ValueError, match="object head"):
        PolicyConsistencyLoss(tiny_vla(object_head=False), object_weight=1.0)
    loss_fn = PolicyConsistencyLoss(tiny_vla(), object_weight=0.0)
    with pytest.raises(ValueError, match=r"\(B, L, 3, H, W\)"):
        loss_fn(torch.rand(2, 3, 16, 16), torch.rand(2, 3, 16, 16), torch.zeros(2, 7), torch.zeros(2, 6).long())
