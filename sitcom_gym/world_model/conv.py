"""The ``"conv_film"`` dynamics model: the world model planning uses (the shipped ``dynamics_finetuned.pt``).

A convolutional U-Net over the frame, space-to-depth by ``patch_size``, one stage at that
resolution and one at half of it, every residual block modulated (FiLM) by the normalised proprio
state and action. The next proprio state is predicted from the pooled bottleneck, and the decoder
blocks are modulated by that *predicted* state, so where the arm is drawn follows where the state
says it is. Coordinate channels let the network map a state to a place in the frame. Output: a
per-pixel change and a per-pixel mask, composited over the input frame (``next = input + mask *
change``).

Options (:class:`~sitcom_gym.world_model.config.ConvFiLMConfig`), each of the shipped model:

* ``arm_input``: the arm painted at the predicted state from its kinematic model and the camera
  (``envs.arm_painter``) enters the decoder, and a learned per-pixel gate inside the arm's
  silhouette blends it into the network's own frame. The network keeps drawing the scene, so it
  can close the gate where an object hides the fingers and move what the fingers carry.
* ``background``: a frame of the static scene (the per-pixel median of the training frames: the
  table, the robot's base, the targets that stand in one place), read beside the input frame and
  composited through a learned per-pixel gate, so the floor behind a moving arm is recalled rather
  than invented.
* ``history``: the previous action and the proprio-state change it caused
  (``world_model.history``) enter the condition, so the model can follow the controller's lag;
  with ``proprio_hidden`` an MLP predicts the end effector's next pose from the state, the action
  and the whole history instead of the frame's state head (the opening still comes from the frame).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from sitcom_gym.catalog import ACTION_DIM, HISTORY_DIM, OPENING, PREVIOUS_STEP_DIM, STATE_DIM, TARGET_OFFSET_DIM
from sitcom_gym.world_model.config import ConvFiLMConfig
from sitcom_gym.world_model.dynamics import DynamicsModel


def _unit_grid(size: int) -> torch.Tensor:
    """``(size, size, 2)`` pixel-centre coordinates (x, y) spanning [-1, 1]."""
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, size), torch.linspace(-1, 1, size), indexing="ij")
    return torch.stack([xs, ys], dim=-1)


class _FiLMBlock(nn.Module):
    """Pre-norm residual conv block whose second norm is scaled and shifted by a condition."""

    def __init__(self, channels: int, cond_dim: int):
        super().__init__()
        self.norm1 = nn.GroupNorm(8, channels)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
        self.norm2 = nn.GroupNorm(8, channels)
        self.film = nn.Linear(cond_dim, 2 * channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.conv1(F.silu(self.norm1(x)))
        scale, shift = self.film(cond)[:, :, None, None].chunk(2, dim=1)
        h = self.conv2(F.silu(self.norm2(h) * (1 + scale) + shift))
        return x + h


class ProprioMLP(nn.Module):
    """Normalised (state, action, history) ``(B, 31)`` -> normalised next change of the end effector's
    pose ``(B, 6)`` (the finger opening depends on what lies between the fingers: the frame tells)."""

    def __init__(self, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(STATE_DIM + ACTION_DIM + HISTORY_DIM, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, OPENING))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ConvDynamicsModel(DynamicsModel):
    """Convolutional U-Net with FiLM conditioning and a composited per-pixel change.

    Args: as :class:`~sitcom_gym.world_model.dynamics.DynamicsModel`, with a
    :class:`~sitcom_gym.world_model.config.ConvFiLMConfig` (default: its defaults).
    """

    def __init__(self, config: ConvFiLMConfig | None = None, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        config = config or ConvFiLMConfig()
        if not isinstance(config, ConvFiLMConfig):
            raise TypeError(f"ConvDynamicsModel needs a ConvFiLMConfig, got {type(config).__name__}.")
        super().__init__(config, action_scale, state_mean, state_std)
        self._arm_painter = None  # built at the first step that reads the painted arm (envs.arm_painter)
        # The modules are built in this order so that a seed gives the same initial weights as ever.
        p, c, k = config.patch_size, config.channels, config.cond_dim
        self.register_buffer("coords", _unit_grid(config.image_size // p).permute(2, 0, 1)[None],
                             persistent=False)  # (1, 2, g, g)
        self.cond = nn.Sequential(nn.Linear(STATE_DIM + ACTION_DIM, k), nn.SiLU(), nn.Linear(k, k))
        self.history_in = None
        if config.history:  # the previous step, added inside the condition's first layer; zero at the start.
            # No bias: a zero history (an episode's first step, or none given) then adds exactly nothing.
            # It reads the previous action and state change; the target's offset goes to the proprio MLP.
            self.history_in = nn.Linear(PREVIOUS_STEP_DIM, k, bias=False)
            nn.init.zeros_(self.history_in.weight)
        self.proprio = ProprioMLP(config.proprio_hidden) if config.proprio_hidden else None
        self.stem = nn.Conv2d(3 * p * p + 2, c, 3, padding=1)
        self.encoder = nn.ModuleList(_FiLMBlock(c, k) for _ in range(config.encoder_blocks))
        self.down = nn.Conv2d(c, 2 * c, 3, stride=2, padding=1)
        self.middle = nn.ModuleList(_FiLMBlock(2 * c, k) for _ in range(config.middle_blocks))
        self.state_head = nn.Sequential(nn.Linear(2 * c + k, k), nn.SiLU(), nn.Linear(k, STATE_DIM))
        # The decoder's condition adds the predicted next state to the current (state, action).
        self.decoder_cond = nn.Sequential(nn.Linear(k + STATE_DIM, k), nn.SiLU(), nn.Linear(k, k))
        self.up = nn.Conv2d(2 * c, c, 3, padding=1)
        self.merge = nn.Conv2d(2 * c + 2, c, 1)  # upsampled bottleneck + skip + coordinates
        self.decoder = nn.ModuleList(_FiLMBlock(c, k) for _ in range(config.decoder_blocks))
        self.arm_merge = self.arm_gate = None
        if config.arm_input:
            # the arm painted at the predicted state (RGB + mask), space-to-depth'd, zero at the start
            self.arm_merge = nn.Conv2d(4 * p * p, c, 1)
            nn.init.zeros_(self.arm_merge.weight)
            nn.init.zeros_(self.arm_merge.bias)
            # per pixel of the arm's silhouette: how much of the painted arm shows (half at the start;
            # a closed start would leave the gate's logits too little gradient to open)
            self.arm_gate = nn.Conv2d(c, p * p, 1)
            nn.init.zeros_(self.arm_gate.weight)
            nn.init.zeros_(self.arm_gate.bias)
        self.background_stem = self.background_gate = None
        if config.background:
            self.register_buffer("background", torch.zeros(1, 3, config.image_size, config.image_size))
            # the background and the input's difference from it, space-to-depth'd, zero at the start
            self.background_stem = nn.Conv2d(6 * p * p, c, 1)
            nn.init.zeros_(self.background_stem.weight)
            nn.init.zeros_(self.background_stem.bias)
            # per pixel: how much of the background shows (nearly shut at the start)
            self.background_gate = nn.Conv2d(c, p * p, 1)
            nn.init.zeros_(self.background_gate.weight)
            nn.init.constant_(self.background_gate.bias, -4.0)
        self.out_norm = nn.GroupNorm(8, c)
        self.head = nn.Conv2d(c, 4 * p * p, 1)  # per pixel: 3 change channels + 1 mask logit
        # Start as the identity map (zero change, mostly closed mask); the first steps learn motion.
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        with torch.no_grad():
            self.head.bias[3 * p * p:] = -3.0
        nn.init.zeros_(self.state_head[-1].weight)
        nn.init.zeros_(self.state_head[-1].bias)

    @property
    def reads_history(self) -> bool:
        """Whether the model reads the previous step (``config.history``)."""
        return self.config.history

    def forward(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                history: torch.Tensor | None = None):
        """One step on float frames, unclamped (see ``DynamicsModel``)."""
        self._check_frame_size(frames)
        b = frames.shape[0]
        p = self.config.patch_size
        norm_state, norm_action = self._normalised_inputs(state, action)
        hidden = self.cond[0](torch.cat([norm_state, norm_action], dim=1))
        if self.history_in is not None and history is not None:  # None is a zero history: it adds nothing
            # both halves (an action, a state change) are on the scale of one action
            hidden = hidden + self.history_in(history[:, :PREVIOUS_STEP_DIM] / self.action_scale.repeat(2))
        cond = self.cond[2](self.cond[1](hidden))
        coords = self.coords.expand(b, -1, -1, -1)
        x = self.stem(torch.cat([F.pixel_unshuffle(frames * 2.0 - 1.0, p), coords], dim=1))
        if self.background_stem is not None:
            if not self.has_background:
                raise ValueError("This model's background frame is unset: call set_background(frames) first "
                                 "(the dynamics trainer measures it on its training frames).")
            background = self.background.expand(b, -1, -1, -1)
            x = x + self.background_stem(F.pixel_unshuffle(
                torch.cat([background * 2.0 - 1.0, frames - background], dim=1), p))
        for block in self.encoder:
            x = block(x, cond)
        skip = x
        x = self.down(x)
        for block in self.middle:
            x = block(x, cond)
        delta = self.state_head(torch.cat([x.mean(dim=(2, 3)), cond], dim=1))
        if self.proprio is not None:  # the pose from the controller's model; the opening still from the frame
            delta = torch.cat([self._proprio_delta(norm_state, norm_action, history), delta[:, OPENING:]], dim=1)
        next_state = state + delta * self.state_std
        dec_cond = self.decoder_cond(torch.cat([cond, norm_state + delta], dim=1))
        x = self.up(F.interpolate(x, scale_factor=2, mode="nearest"))
        x = self.merge(torch.cat([x, skip, coords], dim=1))
        if self.arm_merge is not None:
            arm, arm_mask = self._painted_arm(next_state, frames)
            x = x + self.arm_merge(F.pixel_unshuffle(torch.cat([arm * 2.0 - 1.0, arm_mask], dim=1), p))
        for block in self.decoder:
            x = block(x, dec_cond)
        features = F.silu(self.out_norm(x))
        out = F.pixel_shuffle(self.head(features), p)  # (B, 4, H, W)
        change, mask = out[:, :3], torch.sigmoid(out[:, 3:])
        next_frames = frames + mask * change
        if self.background_gate is not None:
            shown = torch.sigmoid(F.pixel_shuffle(self.background_gate(features), p))
            next_frames = next_frames + shown * (background - next_frames)
        if self.arm_gate is not None:
            gate = arm_mask * torch.sigmoid(F.pixel_shuffle(self.arm_gate(features), p))
            next_frames = next_frames + gate * (arm - next_frames)
        return next_frames, next_state

    def _painted_arm(self, states: torch.Tensor, like: torch.Tensor):
        """The arm of ``config.arm_input``'s domain rendered at each state: float ``(B, 3, H, W)`` in
        [0, 1] and its mask ``(B, 1, H, W)``, of ``like``'s dtype and device; no gradient reaches ``states``."""
        if self._arm_painter is None:
            from sitcom_gym.envs.arm_painter import ArmPainter

            self._arm_painter = ArmPainter(self.config.arm_input, self.config.image_size)
        rgb, mask = self._arm_painter.paint(states.detach().cpu().numpy())
        arm = torch.from_numpy(rgb).to(like).permute(0, 3, 1, 2).div_(255.0)
        return arm, torch.from_numpy(mask).to(like).unsqueeze(1)

    def __getstate__(self):  # the painter holds a GL context: copies and pickles build their own
        return {**self.__dict__, "_arm_painter": None}

    def _proprio_delta(self, norm_state, norm_action, history):
        if history is None:
            history = norm_state.new_zeros(len(norm_state), HISTORY_DIM)
        scale = torch.cat([self.action_scale, self.action_scale, self.action_scale[:TARGET_OFFSET_DIM]])
        return self.proprio(torch.cat([norm_state, norm_action, history / scale], dim=1))

    def proprio_step(self, state: torch.Tensor, action: torch.Tensor, history: torch.Tensor | None = None):
        """The next proprio state ``(B, 7)`` from the proprio MLP (``config.proprio_hidden``) alone,
        without a frame (the trainer fits the MLP on it): the pose the full step predicts, with the
        opening held (the full step reads it from the frame).

        Raises:
            ValueError: the model has no proprio MLP.
        """
        if self.proprio is None:
            raise ValueError("This model predicts the state from the frame (config.proprio_hidden is 0).")
        norm_state, norm_action = self._normalised_inputs(state, action)
        pose = state[:, :OPENING] + self._proprio_delta(norm_state, norm_action, history) * self.state_std[:OPENING]
        return torch.cat([pose, state[:, OPENING:]], dim=1)

    @property
    def has_background(self) -> bool:
        """Whether the model composites a background frame and that frame has been set."""
        return self.background_stem is not None and bool(self.background.any())

    def set_background(self, images: np.ndarray) -> None:
        """Sets the background frame to the per-pixel median of a set of frames.

        Args:
            images: uint8 ``(N, H, W, 3)`` frames of this model's size, e.g. every training
                frame; of an even count the lower of the two middle values is taken.

        Raises:
            TypeError: the frames are not uint8.
            ValueError: the model has no background, no frames were given, or they are of another size.
        """
        if self.background_stem is None:
            raise ValueError("This model has no background (ConvFiLMConfig.background is False).")
        frames = self._checked_frames(images)
        if not len(frames):
            raise ValueError("set_background needs at least one frame.")
        median = frames.median(dim=0).values  # on uint8: a float copy of every frame would take ~8x the memory
        self.background.copy_(median.permute(2, 0, 1)[None].float().div_(255.0))
