"""The learned dynamics model ``f_dyn(image, state, action) -> next image, next state``.

An encoder-decoder transformer over image patches (paper, Section 3.1):

* the **encoder** reads the current frame's patches plus one action token and one
  proprio-state token, so every patch can see what the arm is told to do;
* the **decoder** starts from the current frame's patch embeddings (plus the action
  embedding), self-attends, cross-attends to the encoder memory, and predicts a
  per-patch *residual* over the input frame and a delta for the 7-D proprio state.

With ``composite`` (the default) the residual is gated per pixel: the decoder also predicts
a mask ``m`` in (0, 1) and the next frame is ``input + m * residual``, a compositing mask as
in Finn et al.'s video prediction. Only ~1.5% of the pixels change per step; without the
mask the residual head adds noise to the static ones (measured: worse than copying the
input frame), with it "unchanged" is one mask value away.

The model is deterministic (no dropout, no sampling) and batched: one forward pass
steps every candidate of a planning step at once. Public methods take uint8 frames
``(B, H, W, 3)``; the private ``_step`` works on float frames ``(B, 3, H, W)`` in
``[0, 1]`` so training and multi-step unrolls avoid quantisation.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn


CHECKPOINT_KIND = "sitcom_dynamics"
STATE_DIM = 7
ACTION_DIM = 7


@dataclasses.dataclass
class DynamicsConfig:
    """Architecture of :class:`PatchDynamicsModel` (stored in every checkpoint)."""

    image_size: int = 64  # square frames, pixels per side
    patch_size: int = 8
    dim: int = 96
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 2
    mlp_ratio: int = 2
    composite: bool = True  # gate the residual with a predicted per-pixel mask (checkpoints before it: False)

    def validate(self) -> None:
        if self.image_size <= 0 or self.patch_size <= 0 or self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} must be a positive multiple of patch_size {self.patch_size}.")
        if self.dim % self.heads:
            raise ValueError(f"dim {self.dim} must be divisible by heads {self.heads}.")
        if min(self.encoder_layers, self.decoder_layers, self.mlp_ratio) < 1:
            raise ValueError("encoder_layers, decoder_layers and mlp_ratio must be >= 1.")


class PatchDynamicsModel(nn.Module):
    """Encoder-decoder patch transformer predicting the next frame and proprio state.

    Args:
        config: architecture; ``config.image_size`` is the only frame size accepted.
        action_scale: per-dimension action magnitude used to normalise actions (7,).
        state_mean, state_std: proprio-state normalisation statistics (7,), usually
            measured on the training data (:meth:`set_state_stats`).
    """

    def __init__(self, config: DynamicsConfig | None = None, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        super().__init__()
        self.config = config = config or DynamicsConfig()
        config.validate()
        p, d = config.patch_size, config.dim
        self.grid = config.image_size // p
        self.num_patches = self.grid * self.grid
        patch_dim = 3 * p * p
        if action_scale is None:
            from sitcom_gym.envs.base import ACTION_HIGH

            action_scale = ACTION_HIGH
        self.register_buffer("action_scale", torch.as_tensor(np.asarray(action_scale, np.float32)))
        self.register_buffer("state_mean", torch.as_tensor(np.asarray(
            state_mean if state_mean is not None else np.zeros(STATE_DIM), np.float32)))
        self.register_buffer("state_std", torch.as_tensor(np.asarray(
            state_std if state_std is not None else np.ones(STATE_DIM), np.float32)))

        self.patch_embed = nn.Linear(patch_dim, d)
        self.pos_embed = nn.Parameter(torch.randn(1, self.num_patches, d) * 0.02)
        self.action_embed = nn.Sequential(nn.Linear(ACTION_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.state_embed = nn.Sequential(nn.Linear(STATE_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.type_embed = nn.Parameter(torch.randn(1, 2, d) * 0.02)  # action token, state token

        def layer(kind):
            return kind(d, config.heads, dim_feedforward=config.mlp_ratio * d, dropout=0.0,
                        activation="gelu", batch_first=True, norm_first=True)

        self.encoder = nn.TransformerEncoder(layer(nn.TransformerEncoderLayer), config.encoder_layers,
                                             norm=nn.LayerNorm(d), enable_nested_tensor=False)
        self.decoder = nn.TransformerDecoder(layer(nn.TransformerDecoderLayer), config.decoder_layers,
                                             norm=nn.LayerNorm(d))
        self.state_query = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        self.patch_head = nn.Linear(d, patch_dim)
        self.state_head = nn.Linear(d, STATE_DIM)
        # Start as the identity map (zero residual): the first gradient steps learn motion.
        for head in (self.patch_head, self.state_head):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)
        self.mask_head = nn.Linear(d, p * p) if config.composite else None  # one gate per pixel, all channels
        if self.mask_head is not None:
            nn.init.constant_(self.mask_head.bias, -3.0)  # mostly closed at the start (m ~ 0.05)

    # ------------------------------------------------------------------ public API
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

    @torch.no_grad()
    def predict(self, image, state, action) -> tuple[np.ndarray, np.ndarray]:
        """Steps a batch of (image, state, action) triples once, in eval mode.

        Args:
            image: ``(B, H, W, 3)`` or ``(H, W, 3)`` uint8 frames of ``config.image_size``.
            state: ``(B, 7)`` or ``(7,)`` proprio states.
            action: ``(B, 7)`` or ``(7,)`` actions.

        Returns:
            ``(next_image uint8 (B, H, W, 3), next_state float32 (B, 7))``, unbatched when the
            inputs were unbatched.
        """
        single = np.ndim(image) == 3
        frames = self.frames_to_tensor(image[None] if single else image)
        state_t = _as_float_tensor(state, "state", STATE_DIM)
        action_t = _as_float_tensor(action, "action", ACTION_DIM)
        if single:
            if state_t.numel() != STATE_DIM or action_t.numel() != ACTION_DIM:
                raise ValueError(f"One frame needs one state and one action, got state {tuple(state_t.shape)} "
                                 f"and action {tuple(action_t.shape)}.")
            state_t, action_t = state_t.reshape(1, -1), action_t.reshape(1, -1)
        _check_batch(frames, state_t, action_t)
        was_training = self.training
        self.eval()
        next_frames, next_state = self._step(frames, state_t, action_t)
        self.train(was_training)
        out_img = self.tensor_to_frames(next_frames)
        out_state = next_state.numpy().astype(np.float32)
        return (out_img[0], out_state[0]) if single else (out_img, out_state)

    def frames_to_tensor(self, image) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` frames -> float ``(B, 3, H, W)`` in [0, 1], checking size and dtype."""
        try:
            image = torch.as_tensor(image)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TypeError(f"Frames must be a uint8 array, got {type(image).__name__}.") from err
        if image.dtype != torch.uint8:
            raise TypeError(f"Frames must be uint8, got {image.dtype}.")
        s = self.config.image_size
        if image.ndim != 4 or tuple(image.shape[1:]) != (s, s, 3):
            raise ValueError(f"Frames must have shape (B, {s}, {s}, 3) for this model, got {tuple(image.shape)}.")
        return image.permute(0, 3, 1, 2).float().div_(255.0)

    @staticmethod
    def tensor_to_frames(frames: torch.Tensor) -> np.ndarray:
        """float ``(B, 3, H, W)`` in [0, 1] -> uint8 ``(B, H, W, 3)``."""
        return (frames.detach().clamp(0, 1).mul(255).round().to(torch.uint8).permute(0, 2, 3, 1).numpy())

    # ------------------------------------------------------------------ tensors
    def forward(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor):
        """One step on float frames ``(B, 3, H, W)`` in [0, 1]; returns unclamped predictions."""
        return self._step(frames, state, action, clamp=False)

    def _step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor, clamp: bool = True):
        b = frames.shape[0]
        patches = self._patchify(frames)  # (B, N, 3 p p)
        tokens = self.patch_embed(patches * 2.0 - 1.0) + self.pos_embed
        act = self.action_embed(action / self.action_scale).unsqueeze(1)  # (B, 1, d)
        norm_state = (state - self.state_mean) / self.state_std
        st = self.state_embed(norm_state).unsqueeze(1)
        memory = self.encoder(torch.cat([tokens, act + self.type_embed[:, :1], st + self.type_embed[:, 1:]], dim=1))
        queries = torch.cat([tokens + act, self.state_query.expand(b, -1, -1) + act + st], dim=1)
        out = self.decoder(queries, memory)
        residual = self.patch_head(out[:, : self.num_patches])
        if self.mask_head is not None:
            mask = torch.sigmoid(self.mask_head(out[:, : self.num_patches]))  # (B, N, p p)
            residual = residual * mask.repeat(1, 1, 3)  # patch vectors are channel-major (c, p, p)
        next_patches = patches + residual
        next_frames = self._unpatchify(next_patches)
        next_state = state + self.state_head(out[:, self.num_patches]) * self.state_std
        if clamp:
            next_frames = next_frames.clamp(0.0, 1.0)
        return next_frames, next_state

    def _patchify(self, frames: torch.Tensor) -> torch.Tensor:
        b, c, h, w = frames.shape
        p, g = self.config.patch_size, self.grid
        if h != self.config.image_size or w != self.config.image_size:
            raise ValueError(f"Frames are {h}x{w}, this model takes {self.config.image_size}x{self.config.image_size}.")
        x = frames.reshape(b, c, g, p, g, p).permute(0, 2, 4, 1, 3, 5)
        return x.reshape(b, g * g, c * p * p)

    def _unpatchify(self, patches: torch.Tensor) -> torch.Tensor:
        b = patches.shape[0]
        p, g = self.config.patch_size, self.grid
        x = patches.reshape(b, g, g, 3, p, p).permute(0, 3, 1, 4, 2, 5)
        return x.reshape(b, 3, g * p, g * p)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_state(self, **extra) -> dict:
        """The dict to pass to ``save_checkpoint`` (architecture, frame size, weights, extras)."""
        return {"kind": CHECKPOINT_KIND, "config": dataclasses.asdict(self.config),
                "image_size": self.config.image_size, "model": self.state_dict(), **extra}

    @classmethod
    def from_checkpoint(cls, source: str | Path | dict, image_size: int | None = None) -> "PatchDynamicsModel":
        """Builds a model from a checkpoint path or dict, in eval mode.

        Args:
            source: path written by the dynamics trainer, or the loaded dict.
            image_size: when given, the frame size the caller will feed; a checkpoint trained
                on another size is rejected.

        Raises:
            FileNotFoundError: no such file. ValueError: not a dynamics checkpoint, or a
            frame-size mismatch.
        """
        if isinstance(source, dict):
            state, name = source, "<dict>"
        else:
            state, name = _load_file(Path(source)), str(source)
        if state.get("kind") != CHECKPOINT_KIND:
            raise ValueError(f"Checkpoint {name} is a {state.get('kind')!r} checkpoint, expected {CHECKPOINT_KIND!r}.")
        saved = dict(state["config"])
        saved.setdefault("composite", False)  # written before the mask existed
        config = DynamicsConfig(**saved)
        if image_size is not None and int(image_size) != config.image_size:
            raise ValueError(f"Checkpoint {name} was trained on {config.image_size}x{config.image_size} frames, "
                             f"but {image_size}x{image_size} frames were requested.")
        model = cls(config)
        model.load_state_dict(state["model"])
        return model.eval()


def unroll(model: nn.Module, frames: torch.Tensor, state: torch.Tensor, actions: torch.Tensor,
           clamp: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """Open-loop multi-step rollout feeding the model its own predictions (DAgger-style).

    Args:
        model: callable ``model(frames, state, action) -> (next_frames, next_state)``.
        frames: ``(B, 3, H, W)`` float start frames. state: ``(B, 7)``.
        actions: ``(B, L, 7)`` action sequence.
        clamp: clamp each predicted frame to [0, 1] before feeding it back.

    Returns:
        ``(frames (B, L, 3, H, W), states (B, L, 7))``: the L predicted steps. Gradients
        flow through the whole unroll.
    """
    if actions.ndim != 3 or actions.shape[0] != frames.shape[0]:
        raise ValueError(f"actions must be (B={frames.shape[0]}, L, 7), got {tuple(actions.shape)}.")
    out_frames, out_states = [], []
    for t in range(actions.shape[1]):
        frames, state = model(frames, state, actions[:, t])
        out_frames.append(frames)
        out_states.append(state)
        if clamp:
            frames = frames.clamp(0.0, 1.0)
    return torch.stack(out_frames, 1), torch.stack(out_states, 1)


def load_packaged(name: str = "finetuned") -> PatchDynamicsModel:
    """Loads a shipped checkpoint: ``"base"`` (bridge pretraining) or ``"finetuned"`` (sim)."""
    if name not in ("base", "finetuned"):
        raise ValueError(f"Unknown packaged dynamics model {name!r}; choose 'base' or 'finetuned'.")
    path = Path(__file__).resolve().parent.parent / "checkpoints" / f"dynamics_{name}.pt"
    return PatchDynamicsModel.from_checkpoint(path)


def _load_file(path: Path) -> dict:
    from sitcom_gym.checkpoint_io import load_checkpoint

    try:
        return load_checkpoint(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"No dynamics checkpoint at {path}.") from None


def _as_float_tensor(x, name: str, dim: int) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x, dtype=np.float32))
    if t.shape[-1:] != (dim,) or t.ndim > 2:
        raise ValueError(f"{name} must have shape (B, {dim}) or ({dim},), got {tuple(t.shape)}.")
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf.")
    return t


def _check_batch(frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor) -> None:
    sizes = {"image": frames.shape[0], "state": state.shape[0], "action": action.shape[0]}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"Batch sizes differ: {sizes}.")
