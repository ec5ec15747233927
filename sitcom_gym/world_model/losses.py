"""Training losses of the dynamics model: L1 on pixels + a perceptual (LPIPS) term + L1 on state,
and an optional policy-consistency term (:class:`PolicyConsistencyLoss`).

The paper trains with L1 + LPIPS. The official ``lpips`` package downloads its AlexNet
backbone at first use, which fails offline; ``stlpips-pytorch`` ships complete
shift-tolerant LPIPS weights and loads offline, so it is the perceptual loss used here.
If it cannot be imported and its weight is non-zero, :func:`make_perceptual_loss`
raises: the loss is never swapped or dropped silently. The name of the perceptual
loss in use is :attr:`DynamicsLoss.perceptual_name` (trainers log it).

Motion weighting: only ~1.5% of the pixels change between two frames (the arm and the
moved object), so plain L1 is minimised by predicting "no change" (the median), and a
model trained on it collapses to copying its input frame (measured: residual 0.01/255).
``motion_weight`` > 0 weights each pixel's L1 by ``1 + motion_weight * |true_t+1 - true_t|``
(channel mean), so the pixels that move carry a share of the loss comparable to the static
background. Even so, L1's constant-size gradient moved the collapsed model only slowly;
``mse_weight`` adds the same weighting on squared error, which in a 200-step probe cut the
error on moving pixels from 55 to 47 (0-255) where motion-weighted L1 alone did not move it
(``configs/dynamics_pretrain.yaml``, the recipe of the shipped ``dynamics_base.pt``, uses it).

LPIPS costs more than the dynamics model itself on the CPU, so it is budgeted: it is
evaluated on at most ``perceptual_batch`` samples of a batch, every
``perceptual_every``-th call (its weight is scaled so its average contribution equals
``perceptual_weight``).
"""

from __future__ import annotations

import torch
from torch import nn

PERCEPTUAL_LOSSES = ("stlpips_alex_shift_tolerant", "none")


class PerceptualLossUnavailable(RuntimeError):
    """The requested perceptual loss cannot be built (package missing or broken)."""


def make_perceptual_loss(name: str = "stlpips_alex_shift_tolerant") -> nn.Module | None:
    """Builds a frozen perceptual distance ``f(x, y) -> (B,)`` on images in [-1, 1].

    Args:
        name: one of :data:`PERCEPTUAL_LOSSES`; ``"none"`` returns None.

    Raises:
        ValueError: unknown name.
        PerceptualLossUnavailable: ``stlpips-pytorch`` (or its undeclared dependencies
            IPython and torchsummary) is not installed.
    """
    if name not in PERCEPTUAL_LOSSES:
        raise ValueError(f"Unknown perceptual loss {name!r}; choose one of {PERCEPTUAL_LOSSES}.")
    if name == "none":
        return None
    try:
        from stlpips_pytorch import stlpips
    except ImportError as err:
        raise PerceptualLossUnavailable(
            f"Perceptual loss {name!r} needs the 'stlpips-pytorch' package (and IPython, torchsummary), "
            f"which could not be imported ({err}). Install them (`pip install stlpips-pytorch ipython "
            f"torchsummary`) or set perceptual_weight to 0 to train with L1 only.") from err
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):  # it prints a banner while loading
        net = stlpips.LPIPS(net="alex", variant="shift_tolerant", verbose=False)
    net.requires_grad_(False)  # it leaves its weights trainable
    return net.eval()


class DynamicsLoss(nn.Module):
    """``l1_weight * L1(frames) + perceptual_weight * LPIPS(frames) + state_weight * L1(state)``.

    The L1 on frames is motion-weighted when ``motion_weight`` > 0; ``terms["l1"]`` always logs
    the plain (unweighted) error.

    Args:
        l1_weight, perceptual_weight, state_weight: loss weights.
        perceptual: name of the perceptual loss (see :func:`make_perceptual_loss`); a zero
            weight never builds it.
        perceptual_batch: at most this many samples per call go through LPIPS.
        perceptual_every: LPIPS runs on every k-th call only (weight scaled by k).
        motion_weight: pixel L1 weighted by ``1 + motion_weight * |true change|`` (0: plain L1).
        mse_weight: weight of an extra (equally motion-weighted) squared pixel error.
    """

    def __init__(self, l1_weight: float = 10.0, perceptual_weight: float = 1.0, state_weight: float = 0.5,
                 perceptual: str = "stlpips_alex_shift_tolerant", perceptual_batch: int = 4,
                 perceptual_every: int = 8, motion_weight: float = 0.0, mse_weight: float = 0.0):
        super().__init__()
        for key, value in (("l1_weight", l1_weight), ("perceptual_weight", perceptual_weight),
                           ("state_weight", state_weight), ("motion_weight", motion_weight),
                           ("mse_weight", mse_weight)):
            if value < 0:
                raise ValueError(f"{key} must be >= 0, got {value}.")
        if perceptual_batch < 1 or perceptual_every < 1:
            raise ValueError(f"perceptual_batch and perceptual_every must be >= 1, got "
                             f"{perceptual_batch}, {perceptual_every}.")
        self.l1_weight, self.perceptual_weight, self.state_weight = l1_weight, perceptual_weight, state_weight
        self.perceptual_batch, self.perceptual_every = perceptual_batch, perceptual_every
        self.motion_weight, self.mse_weight = motion_weight, mse_weight
        self.perceptual_net = make_perceptual_loss(perceptual) if perceptual_weight > 0 else None
        self.perceptual_name = perceptual if self.perceptual_net is not None else "none"
        self._calls = 0

    def forward(self, pred_frames, true_frames, pred_state, true_state, state_std=None,
                prev_frames=None) -> tuple[torch.Tensor, dict]:
        """Loss over frames ``(..., 3, H, W)`` in [0, 1] and states ``(..., 7)``.

        Args:
            state_std: optional (7,) scale; state errors are divided by it so all dims count.
            prev_frames: the true frames one step before ``true_frames`` (same shape); needed
                when ``motion_weight`` > 0.

        Returns:
            ``(loss, terms)`` where ``terms`` holds floats for logging.
        """
        pixel_err = (pred_frames - true_frames).abs()
        l1 = pixel_err.mean()
        weight = 1.0
        if self.motion_weight > 0:
            if prev_frames is None or prev_frames.shape != true_frames.shape:
                raise ValueError("motion_weight > 0 needs prev_frames shaped like true_frames.")
            weight = 1 + self.motion_weight * (true_frames - prev_frames).abs().mean(dim=-3, keepdim=True)
        image_term = (weight * pixel_err).mean()
        diff = pred_state - true_state
        if state_std is not None:
            diff = diff / state_std
        state_l1 = diff.abs().mean()
        loss = self.l1_weight * image_term + self.state_weight * state_l1
        terms = {"l1": l1.item(), "state_l1": state_l1.item()}
        if self.motion_weight > 0:
            terms["motion_l1"] = image_term.item()
        if self.mse_weight > 0:  # squared error: a gradient that grows with the miss, unlike L1's sign
            mse = (weight * pixel_err ** 2).mean()
            loss = loss + self.mse_weight * mse
            terms["mse"] = mse.item()
        if self.perceptual_net is not None and self._calls % self.perceptual_every == 0:
            p = pred_frames.reshape(-1, *pred_frames.shape[-3:])
            t = true_frames.reshape(-1, *true_frames.shape[-3:])
            idx = torch.linspace(0, p.shape[0] - 1, min(self.perceptual_batch, p.shape[0])).long()
            lp = self.perceptual_net(p[idx] * 2 - 1, t[idx] * 2 - 1).mean()
            loss = loss + self.perceptual_weight * self.perceptual_every * lp
            terms["lpips"] = lp.item()
        self._calls += 1
        terms["loss"] = loss.item()
        return loss, terms


def action_kl(target_logits: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
    """KL(softmax(target_logits) || softmax(logits)) over the last (bin) axis, averaged over the rest.

    Args:
        target_logits: ``(..., num_bins)`` logits of the reference distribution (not differentiated
            through by callers that pass a detached teacher).
        logits: logits of the same shape.
    """
    if target_logits.shape != logits.shape:
        raise ValueError(f"Logits must have the same shape, got {tuple(target_logits.shape)} and "
                         f"{tuple(logits.shape)}.")
    target = torch.log_softmax(target_logits, -1)
    return (target.exp() * (target - torch.log_softmax(logits, -1))).sum(-1).mean()


class PolicyConsistencyLoss(nn.Module):
    """How differently a frozen VLA reads an imagined frame and the true one.

    A SITCOM plan's follow-up actions come from the policy acting on imagined frames, so
    what matters in a frame is what the policy reads from it, not every pixel. Two terms:

    * ``policy_kl``: KL(policy(true frame) || policy(imagined frame)) of the action-token
      distributions, summed over the bins, averaged over the 7 action dimensions;
    * ``object_l1``: L1 between the VLA's object-head estimates (source and target xyz,
      normalised units) on the two frames.

    Both frames are paired with the *true* proprio state, so the gradient reaches the
    imagined frame only (the state has its own loss). The VLA is frozen and evaluated on at
    most ``max_frames`` evenly spaced frames of a batch, which bounds its cost.

    Args:
        policy: a :class:`~sitcom_gym.policies.vla.VLAPolicy` (its weights are frozen here).
        action_weight, object_weight: weights of the two terms (>= 0, not both 0).
        max_frames: frames per call that go through the VLA.
    """

    def __init__(self, policy, action_weight: float = 1.0, object_weight: float = 1.0, max_frames: int = 16):
        super().__init__()
        if action_weight < 0 or object_weight < 0 or action_weight + object_weight == 0:
            raise ValueError(f"action_weight and object_weight must be >= 0 and not both 0, got "
                             f"{action_weight}, {object_weight}.")
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}.")
        if object_weight > 0 and policy.model.object_head is None:
            raise ValueError(f"object_weight {object_weight} needs a VLA with an object head; "
                             f"{policy.name} has none.")
        self.vla = policy.model.eval().requires_grad_(False)
        self.word_tokenizer = policy.word_tokenizer
        self.register_buffer("state_mean", torch.as_tensor(policy.state_mean, dtype=torch.float32))
        self.register_buffer("state_std", torch.as_tensor(policy.state_std, dtype=torch.float32))
        self.action_weight, self.object_weight, self.max_frames = action_weight, object_weight, max_frames

    def encode_instructions(self, instructions) -> torch.Tensor:
        """Instructions (list of str) -> (N, max_words) word ids for :meth:`forward`."""
        import numpy as np

        return torch.from_numpy(np.asarray(self.word_tokenizer.encode(list(instructions))))

    def forward(self, pred_frames, true_frames, true_states, words) -> tuple[torch.Tensor, dict]:
        """Loss over frames ``(B, L, 3, H, W)`` in [0, 1], raw states ``(B, L, 7)`` and
        word ids ``(B, max_words)`` (one instruction per window).

        Returns:
            ``(loss, terms)``; ``terms`` holds ``policy_kl`` and ``object_l1`` as floats.
        """
        if pred_frames.shape != true_frames.shape or pred_frames.ndim != 5:
            raise ValueError(f"Frames must both be (B, L, 3, H, W), got {tuple(pred_frames.shape)} and "
                             f"{tuple(true_frames.shape)}.")
        b, length = pred_frames.shape[:2]
        if true_states.shape[:2] != (b, length) or words.shape[0] != b:
            raise ValueError(f"States {tuple(true_states.shape)} and words {tuple(words.shape)} do not match "
                             f"{b} windows of {length} steps.")
        flat = b * length
        idx = torch.linspace(0, flat - 1, min(self.max_frames, flat)).round().long()
        pred = pred_frames.reshape(flat, *pred_frames.shape[2:])[idx]
        true = true_frames.reshape(flat, *true_frames.shape[2:])[idx]
        state = ((true_states.reshape(flat, -1)[idx] - self.state_mean) / self.state_std).float() \
            if self.vla.config.use_state else None
        words = words.repeat_interleave(length, 0)[idx]
        with torch.no_grad():
            true_logits, true_objects = self.vla(true, words, state, return_objects=True) \
                if self.object_weight > 0 else (self.vla(true, words, state), None)
        if self.object_weight > 0:
            pred_logits, pred_objects = self.vla(pred, words, state, return_objects=True)
        else:
            pred_logits, pred_objects = self.vla(pred, words, state), None
        kl = action_kl(true_logits, pred_logits)
        loss = self.action_weight * kl
        terms = {"policy_kl": kl.item()}
        if pred_objects is not None:
            object_l1 = (pred_objects - true_objects).abs().mean()
            loss = loss + self.object_weight * object_l1
            terms["object_l1"] = object_l1.item()
        return loss, terms
