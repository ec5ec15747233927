"""The learned dynamics model ``f_dyn(image, state, action) -> next image, next state``.

:class:`DynamicsModel` is what every architecture shares: the normalisation buffers, the step
API, uint8 frame I/O and checkpoints. The architectures (``world_model.config``):

* ``"conv_film"``, :class:`~sitcom_gym.world_model.conv.ConvDynamicsModel`: the world model
  planning uses (the shipped ``dynamics_finetuned.pt``);
* ``"patch_transformer"``, :class:`~sitcom_gym.world_model.patch.PatchDynamicsModel`: the
  paper's patch transformer (the shipped ``dynamics_base.pt``).

Stepping a model:

* :meth:`DynamicsModel.step` is the one step on float frames ``(B, 3, H, W)`` in [0, 1]: the
  next frames clamped to [0, 1] and the next proprio states. Every planner, env and evaluation
  steps a model through it.
* :meth:`DynamicsModel.predict` is the same step on uint8 arrays, in eval mode, without gradients.
* :func:`unroll` steps open loop on the model's own predictions, calling the model itself
  (``forward``: unclamped frames, for the training loss).

The models are deterministic and batched: one forward pass steps every candidate of a planning
step at once. Only a few percent of the pixels change per step, so both architectures predict a
change over the input frame that starts at zero: an untrained model copies its input.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import torch
from torch import nn

from sitcom_gym.catalog import ACTION_DIM, HISTORY_DIM, SHIPPED_WORLD_MODELS, STATE_DIM, shipped_checkpoint
from sitcom_gym.world_model.checkpoints import CHECKPOINT_KIND, CHECKPOINT_VERSION, grown_config, read_checkpoint
from sitcom_gym.world_model.config import ArchitectureConfig, architecture_config
from sitcom_gym.world_model.history import previous_step


class DynamicsModel(nn.Module):
    """What every dynamics model shares: normalisation buffers, the step API, uint8 I/O, checkpoints.

    Subclasses implement ``forward(frames, state, action, history=None) -> (next_frames,
    next_state)`` on float frames ``(B, 3, H, W)`` in [0, 1], unclamped; ``history`` (B, 17), the
    previous step and the controller target's offset (``world_model.history.previous_step``), is
    read only by a model whose :attr:`reads_history` is true (others ignore it).

    Args:
        config: architecture; ``config.image_size`` is the only frame size accepted.
        action_scale: per-dimension action magnitude used to normalise actions (7,).
        state_mean, state_std: proprio-state normalisation statistics (7,), usually
            measured on the training data (:meth:`set_state_stats`).
    """

    reads_history = False  # whether the model reads the previous step (a conv_film model with history)

    def __init__(self, config: ArchitectureConfig, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        super().__init__()
        self.config = config
        config.validate()
        if action_scale is None:
            from sitcom_gym.envs.base import ACTION_HIGH

            action_scale = ACTION_HIGH
        self.register_buffer("action_scale", torch.as_tensor(np.asarray(action_scale, np.float32)))
        self.register_buffer("state_mean", torch.as_tensor(np.asarray(
            state_mean if state_mean is not None else np.zeros(STATE_DIM), np.float32)))
        self.register_buffer("state_std", torch.as_tensor(np.asarray(
            state_std if state_std is not None else np.ones(STATE_DIM), np.float32)))

    # ------------------------------------------------------------------ stepping
    def step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
             history: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of a batch: the public way to step a model.

        Gradients are tracked as the caller's context says (wrap it in ``torch.no_grad()`` to
        plan); the mode (train or eval) is the model's.

        Args:
            frames: ``(B, 3, H, W)`` float frames in [0, 1] of ``config.image_size``.
            state: ``(B, 7)`` proprio states.
            action: ``(B, 7)`` actions.
            history: ``(B, 17)`` the previous steps (``world_model.history.previous_step``), or
                ``None`` at an episode's first step; ignored by a model that does not read it.

        Returns:
            ``(next_frames (B, 3, H, W) clamped to [0, 1], next_state (B, 7))``.
        """
        next_frames, next_state = self(frames, state, action, history)
        return next_frames.clamp(0.0, 1.0), next_state

    @torch.no_grad()
    def predict(self, image, state, action, history=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` on uint8 arrays, in eval mode, checking every input.

        Args:
            image: ``(B, H, W, 3)`` or ``(H, W, 3)`` uint8 frames of ``config.image_size``.
            state: ``(B, 7)`` or ``(7,)`` proprio states.
            action: ``(B, 7)`` or ``(7,)`` actions.
            history: ``(B, 17)`` or ``(17,)`` previous steps, or ``None`` for an episode's first step.

        Returns:
            ``(next_image uint8 (B, H, W, 3), next_state float32 (B, 7))``, unbatched when the
            inputs were unbatched.
        """
        single = np.ndim(image) == 3
        frames = self.frames_to_tensor(image[None] if single else image)
        state_t = _as_float_tensor(state, "state", STATE_DIM)
        action_t = _as_float_tensor(action, "action", ACTION_DIM)
        history_t = None if history is None else _as_float_tensor(history, "history", HISTORY_DIM)
        if single:
            if state_t.numel() != STATE_DIM or action_t.numel() != ACTION_DIM or (
                    history_t is not None and history_t.numel() != HISTORY_DIM):
                raise ValueError(f"One frame needs one state, one action and at most one history, got state "
                                 f"{tuple(state_t.shape)}, action {tuple(action_t.shape)} and history "
                                 f"{None if history_t is None else tuple(history_t.shape)}.")
            state_t, action_t = state_t.reshape(1, -1), action_t.reshape(1, -1)
            history_t = None if history_t is None else history_t.reshape(1, -1)
        _check_batch(frames, state_t, action_t, history_t)
        was_training = self.training
        self.eval()
        next_frames, next_state = self.step(frames, state_t, action_t, history_t)
        self.train(was_training)
        out_img = self.tensor_to_frames(next_frames)
        out_state = next_state.numpy().astype(np.float32)
        return (out_img[0], out_state[0]) if single else (out_img, out_state)

    # ------------------------------------------------------------------ frames and statistics
    @property
    def image_size(self) -> int:
        return self.config.image_size

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def set_state_stats(self, states: np.ndarray) -> None:
        """Sets the proprio normalisation from an ``(N, 7)`` array of training states."""
        states = np.asarray(states, np.float32).reshape(-1, STATE_DIM)
        self.state_mean.copy_(torch.from_numpy(states.mean(0)))
        self.state_std.copy_(torch.from_numpy(np.maximum(states.std(0), 1e-3)))

    def frames_to_tensor(self, image) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` frames -> float ``(B, 3, H, W)`` in [0, 1], checking size and dtype."""
        return self._checked_frames(image).permute(0, 3, 1, 2).float().div_(255.0)

    def _checked_frames(self, image) -> torch.Tensor:
        """``image`` as a uint8 ``(B, H, W, 3)`` tensor of this model's frame size (TypeError, ValueError)."""
        try:
            image = torch.as_tensor(image)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TypeError(f"Frames must be a uint8 array, got {type(image).__name__}.") from err
        if image.dtype != torch.uint8:
            raise TypeError(f"Frames must be uint8, got {image.dtype}.")
        s = self.config.image_size
        if image.ndim != 4 or tuple(image.shape[1:]) != (s, s, 3):
            raise ValueError(f"Frames must have shape (B, {s}, {s}, 3) for this model, got {tuple(image.shape)}.")
        return image

    @staticmethod
    def tensor_to_frames(frames: torch.Tensor) -> np.ndarray:
        """float ``(B, 3, H, W)`` in [0, 1] -> uint8 ``(B, H, W, 3)``."""
        return (frames.detach().clamp(0, 1).mul(255).round().to(torch.uint8).permute(0, 2, 3, 1).numpy())

    def _check_frame_size(self, frames: torch.Tensor) -> None:
        h, w = frames.shape[-2:]
        if h != self.config.image_size or w != self.config.image_size:
            raise ValueError(f"Frames are {h}x{w}, this model takes {self.config.image_size}x{self.config.image_size}.")

    def _normalised_inputs(self, state: torch.Tensor, action: torch.Tensor):
        return (state - self.state_mean) / self.state_std, action / self.action_scale

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_state(self, **extra) -> dict:
        """The dict to pass to ``save_checkpoint`` (format ``world_model.checkpoints``), with ``extra`` entries."""
        return {"kind": CHECKPOINT_KIND, "format_version": CHECKPOINT_VERSION, "arch": self.config.arch,
                "config": dataclasses.asdict(self.config), "model": self.state_dict(), **extra}

    @classmethod
    def from_checkpoint(cls, source, image_size: int | None = None, arm_input: str | None = None,
                        add_background: bool = False, add_history: bool = False,
                        add_proprio: int = 0) -> "DynamicsModel":
        """Builds a model from a checkpoint path or dict of any format version, in eval mode.

        The class is the one the checkpoint's architecture names, whichever class this is called on.
        The other arguments grow a conv_film checkpoint (``world_model.checkpoints.grown_config``):
        each adds an option the checkpoint lacks and changes nothing when it has it.

        Args:
            source: path written by the dynamics trainer, or the loaded dict.
            image_size: when given, the frame size the caller will feed; a checkpoint trained
                on another size is rejected.
            arm_input: add the arm painted in this domain: a zero-initialised decoder input and a
                gate that starts half open, so on the arm's pixels the model first predicts the
                mean of the checkpoint's frame and the painted arm, elsewhere the checkpoint's frame.
            add_background: add the background input and gate, zero-initialised and nearly shut
                (about 2% of the background shows at every step). Its background frame is unset,
                and the model refuses to step, until ``set_background`` sets it (the trainer does).
            add_history: add the previous-step input, zero-initialised (the model then computes
                what the checkpoint computed).
            add_proprio: add a proprio MLP of this width to a model with history, untrained: it
                predicts the pose from then on, so fit it (the trainer's ``proprio_steps``) before use.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a dynamics checkpoint, a removed or unknown option, a growth option for a
                patch transformer, or a frame-size mismatch.
        """
        state, name = read_checkpoint(source)
        config = architecture_config(state["arch"], state["config"])
        if image_size is not None and int(image_size) != config.image_size:
            raise ValueError(f"Checkpoint {name} was trained on {config.image_size}x{config.image_size} frames, "
                             f"but {image_size}x{image_size} frames were requested.")
        config, new_heads = grown_config(config, name, arm_input, add_background, add_history, add_proprio)
        model = build_dynamics_model(config)
        missing, unexpected = model.load_state_dict(state["model"], strict=not new_heads)
        if new_heads and (unexpected or any(not k.startswith(tuple(new_heads)) for k in missing)):
            raise ValueError(f"Checkpoint {name} does not match its architecture: missing {missing}, "
                             f"unexpected {unexpected}.")
        return model.eval()


def build_dynamics_model(config: ArchitectureConfig, **kwargs) -> DynamicsModel:
    """A fresh model of the architecture ``config`` describes (``kwargs`` as :class:`DynamicsModel`)."""
    from sitcom_gym.world_model.config import ConvFiLMConfig, PatchTransformerConfig
    from sitcom_gym.world_model.conv import ConvDynamicsModel
    from sitcom_gym.world_model.patch import PatchDynamicsModel

    classes = {ConvFiLMConfig: ConvDynamicsModel, PatchTransformerConfig: PatchDynamicsModel}
    if type(config) not in classes:
        raise TypeError(f"A dynamics model is built from a ConvFiLMConfig or a PatchTransformerConfig, "
                        f"got {type(config).__name__}.")
    return classes[type(config)](config, **kwargs)


def unroll(model: nn.Module, frames: torch.Tensor, state: torch.Tensor, actions: torch.Tensor,
           clamp: bool = True, history: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Open-loop multi-step rollout feeding the model its own predictions (DAgger-style).

    Args:
        model: callable ``model(frames, state, action) -> (next_frames, next_state)``, e.g. a
            :class:`DynamicsModel` (its ``forward``: unclamped frames); one whose ``reads_history``
            is true is also given ``history``.
        frames: ``(B, 3, H, W)`` float start frames.
        state: ``(B, 7)`` start states.
        actions: ``(B, L, 7)`` action sequence.
        clamp: clamp each predicted frame to [0, 1] before feeding it back.
        history: ``(B, 17)`` the step before the first (``world_model.history.previous_step``), or
            ``None`` at an episode's start. Each later step's history is the unroll's own previous
            action and predicted state change, with the target moved by the action.

    Returns:
        ``(frames (B, L, 3, H, W), states (B, L, 7))``: the L predicted steps, unclamped.
        Gradients flow through the whole unroll.
    """
    if actions.ndim != 3 or actions.shape[0] != frames.shape[0]:
        raise ValueError(f"actions must be (B={frames.shape[0]}, L, {ACTION_DIM}), got {tuple(actions.shape)}.")
    out_frames, out_states = [], []
    reads_history = getattr(model, "reads_history", False)
    for t in range(actions.shape[1]):
        if reads_history:
            previous = state
            frames, state = model(frames, state, actions[:, t], history)
            history = previous_step(actions[:, t], previous, state, history)
        else:
            frames, state = model(frames, state, actions[:, t])
        out_frames.append(frames)
        out_states.append(state)
        if clamp:
            frames = frames.clamp(0.0, 1.0)
    return torch.stack(out_frames, 1), torch.stack(out_states, 1)


def load_packaged(name: str = "finetuned") -> DynamicsModel:
    """Loads a shipped checkpoint: ``"base"`` (bridge pretraining) or ``"finetuned"`` (sim)."""
    if name not in SHIPPED_WORLD_MODELS:
        raise ValueError(f"Unknown packaged dynamics model {name!r}; choose one of {sorted(SHIPPED_WORLD_MODELS)}.")
    return DynamicsModel.from_checkpoint(shipped_checkpoint(SHIPPED_WORLD_MODELS[name]))


def _as_float_tensor(x, name: str, dim: int) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x, dtype=np.float32))
    if t.shape[-1:] != (dim,) or t.ndim > 2:
        raise ValueError(f"{name} must have shape (B, {dim}) or ({dim},), got {tuple(t.shape)}.")
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf.")
    return t


def _check_batch(frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                 history: torch.Tensor | None = None) -> None:
    sizes = {"image": frames.shape[0], "state": state.shape[0], "action": action.shape[0]}
    if history is not None:
        sizes["history"] = history.shape[0]
    if len(set(sizes.values())) != 1:
        raise ValueError(f"Batch sizes differ: {sizes}.")
