"""The learned dynamics model ``f_dyn(image, state, action) -> next image, next state``.

Two architectures share one interface (:class:`DynamicsModel`), chosen by
``DynamicsConfig.arch`` and stored in every checkpoint:

* ``"conv_film"`` (:class:`ConvDynamicsModel`, the shipped one): a convolutional U-Net
  over the frame, space-to-depth by ``patch_size``, one stage at that resolution and one
  at half of it, every residual block modulated (FiLM) by the normalised proprio state and
  action. The next proprio state is predicted from the pooled bottleneck, and the decoder
  blocks are modulated by that *predicted* state, so where the arm is drawn follows
  where the state says it is. Coordinate channels let the network map a state to a
  place in the frame. Output: a per-pixel change and a per-pixel mask, composited over the
  input frame (``next = input + mask * change``). With ``flow`` the input frame is first
  warped by a predicted per-pixel displacement (SV2P/CDNA-style transformation), so a moving
  arm is carried along with its texture instead of being redrawn.
* ``"patch_transformer"`` (:class:`PatchDynamicsModel`): an encoder-decoder transformer
  over image patches (paper, Section 3.1). The encoder reads the current frame's patches
  plus one action and one state token; the decoder starts from the patch embeddings,
  cross-attends to the encoder memory and predicts a per-patch residual (gated by a
  per-pixel mask when ``composite``) and a state delta.

Either can paint the arm instead of learning to draw it (``paint_arm``): the arm is rendered
at the predicted proprio state from its kinematic model and the camera (``envs.arm_painter``)
and pasted over the learned frame, so the network only predicts the rest of the scene. The
``conv_film`` model can instead read that rendering (``arm_input``): the arm painted at the
predicted state enters its decoder, and a learned per-pixel gate inside the arm's silhouette
blends it into the network's own frame. The network keeps drawing the scene, so it can close
the gate where an object hides the fingers and move what the fingers carry.

What the arm uncovers as it moves was hidden in the input frame. With ``background`` a
``conv_film`` model also holds a frame of the static scene (the per-pixel median of its
training frames: the table, the robot's base and the targets that stand in one place), reads
it beside the input frame and composites it through a learned per-pixel gate, so the floor
behind a moving arm is recalled rather than invented.

The task env's controller tracks a commanded pose that the proprio state does not hold, so how far
the arm moves next depends on the steps before. With ``history`` a ``conv_film`` model also reads the
previous action and the proprio-state change it caused (zeros at an episode's first step). Along an
unroll both are the model's own; at a plan's root they come from the real env's last step.

Only a few percent of the pixels change per step, so both predict a change over the
input frame that starts at zero: an untrained model copies its input (with ``background``, up to
the background gate's nearly shut start).

The models are deterministic and batched: one forward pass steps every candidate of a
planning step at once. Public methods take uint8 frames ``(B, H, W, 3)``; ``forward``
works on float frames ``(B, 3, H, W)`` in ``[0, 1]`` so training and multi-step unrolls
avoid quantisation.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from sitcom_gym.catalog import (ACTION_DIM, CONTROLLER_TARGET_KEY, HISTORY_DIM, MAX_TRANSLATION, OPENING,
                                PREVIOUS_ACTION_KEY, PREVIOUS_STATE_KEY, PREVIOUS_STEP_DIM, SHIPPED_WORLD_MODELS,
                                STATE_DIM, TARGET_OFFSET_DIM, WORKSPACE_HIGH, WORKSPACE_LOW, shipped_checkpoint)

CHECKPOINT_KIND = "sitcom_dynamics"
ARCHITECTURES = ("patch_transformer", "conv_film")
ARM_DOMAINS = ("sim", "bridge")  # envs.scene.DOMAINS, named here so a config validates without MuJoCo


@dataclasses.dataclass
class DynamicsConfig:
    """Architecture of a dynamics model (stored in every checkpoint).

    ``image_size`` and ``patch_size`` serve both architectures (for ``conv_film`` the patch
    size is the space-to-depth factor); the other fields belong to one of them.
    """

    arch: str = "patch_transformer"  # one of ARCHITECTURES (checkpoints before the field: patch_transformer)
    image_size: int = 64  # square frames, pixels per side
    patch_size: int = 8
    # patch_transformer
    dim: int = 96
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 2
    mlp_ratio: int = 2
    composite: bool = True  # gate the residual with a predicted per-pixel mask (checkpoints before it: False)
    # conv_film
    channels: int = 48  # width of the full-resolution stage; the half-resolution stage has twice as many
    encoder_blocks: int = 1  # residual blocks before downsampling
    middle_blocks: int = 3  # residual blocks at half resolution
    decoder_blocks: int = 2  # residual blocks after upsampling (modulated by the predicted state)
    cond_dim: int = 128  # width of the (state, action) conditioning vector
    flow: bool = False  # warp the input frame by a predicted displacement before compositing (checkpoints before it: False)
    # both: the visual domain ("sim") whose arm is rendered at each predicted state, from the arm's
    # kinematic model and camera, and pasted over the learned frame; "" = the arm is learned too
    paint_arm: str = ""
    # conv_film: the visual domain whose arm, rendered at the predicted state, is an input of the
    # decoder and is blended in by a learned gate (the network still draws the frame); "" = no such
    # input. Excludes paint_arm.
    arm_input: str = ""
    # conv_film: a background frame of the static scene (the per-pixel median of the training
    # frames, set by the trainer) that the encoder reads beside the input frame and that a learned
    # per-pixel gate composites where the scene shows through, e.g. where the arm moved away
    background: bool = False
    # conv_film: the (state, action) condition also reads the previous action and the state change it
    # caused (see :func:`previous_step`), so the model can follow the controller's lag
    history: bool = False
    # conv_film with history: width of a separate MLP that predicts the next proprio state from the
    # state, the action and the whole history (with the controller target's offset, carried along the
    # plan), instead of the state head on the frame's features; 0 = the state head
    proprio_hidden: int = 0

    def validate(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"Unknown dynamics architecture {self.arch!r}; choose one of {ARCHITECTURES}.")
        if self.image_size <= 0 or self.patch_size <= 0 or self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} must be a positive multiple of patch_size {self.patch_size}.")
        if self.paint_arm and self.paint_arm not in ARM_DOMAINS:
            raise ValueError(f"paint_arm must be '' or a visual domain of {ARM_DOMAINS}, got {self.paint_arm!r}.")
        if self.arm_input and self.arm_input not in ARM_DOMAINS:
            raise ValueError(f"arm_input must be '' or a visual domain of {ARM_DOMAINS}, got {self.arm_input!r}.")
        if self.arm_input and self.paint_arm:
            raise ValueError(f"arm_input {self.arm_input!r} and paint_arm {self.paint_arm!r} exclude each other: "
                             f"a model either reads the painted arm or pastes it.")
        if self.proprio_hidden < 0 or (self.proprio_hidden and (self.arch != "conv_film" or not self.history)):
            raise ValueError(f"proprio_hidden must be 0, or > 0 for a conv_film model with history; got "
                             f"{self.proprio_hidden} with arch {self.arch!r} and history {self.history}.")
        if self.arch == "patch_transformer":
            if self.dim % self.heads:
                raise ValueError(f"dim {self.dim} must be divisible by heads {self.heads}.")
            if min(self.encoder_layers, self.decoder_layers, self.mlp_ratio) < 1:
                raise ValueError("encoder_layers, decoder_layers and mlp_ratio must be >= 1.")
        else:
            if (self.image_size // self.patch_size) % 2:
                raise ValueError(f"conv_film halves the {self.image_size // self.patch_size}-cell grid "
                                 f"(image_size / patch_size): it must be even.")
            if self.channels < 8 or self.channels % 8 or self.cond_dim < 1:
                raise ValueError(f"channels must be a multiple of 8 (got {self.channels}) and cond_dim >= 1 "
                                 f"(got {self.cond_dim}).")
            if min(self.encoder_blocks, self.middle_blocks, self.decoder_blocks) < 0:
                raise ValueError("encoder_blocks, middle_blocks and decoder_blocks must be >= 0.")


class DynamicsModel(nn.Module):
    """What every dynamics model shares: normalisation buffers, uint8 I/O, checkpoints.

    Subclasses implement ``learned_step(frames, state, action, history=None) -> (next_frames,
    next_state)`` on float frames ``(B, 3, H, W)`` in [0, 1], unclamped; ``history`` (B, 17), the
    previous step and the controller target's offset (:func:`previous_step`), is read only by a
    model with ``config.history``.

    Args:
        config: architecture; ``config.image_size`` is the only frame size accepted.
        action_scale: per-dimension action magnitude used to normalise actions (7,).
        state_mean, state_std: proprio-state normalisation statistics (7,), usually
            measured on the training data (:meth:`set_state_stats`).
    """

    def __init__(self, config: DynamicsConfig, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        super().__init__()
        self.config = config
        config.validate()
        if action_scale is None:
            from sitcom_gym.envs.base import ACTION_HIGH

            action_scale = ACTION_HIGH
        self._arm_painter = None  # built at the first step that paints or reads the arm (envs.arm_painter)
        self._arm_painter_domain = ""
        self.register_buffer("action_scale", torch.as_tensor(np.asarray(action_scale, np.float32)))
        self.register_buffer("state_mean", torch.as_tensor(np.asarray(
            state_mean if state_mean is not None else np.zeros(STATE_DIM), np.float32)))
        self.register_buffer("state_std", torch.as_tensor(np.asarray(
            state_std if state_std is not None else np.ones(STATE_DIM), np.float32)))

    # ------------------------------------------------------------------ public API
    @property
    def image_size(self) -> int:
        return self.config.image_size

    @property
    def reads_history(self) -> bool:
        """Whether the model reads the previous step (``config.history``)."""
        return self.config.history

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def set_state_stats(self, states: np.ndarray) -> None:
        """Sets the proprio normalisation from an ``(N, 7)`` array of training states."""
        states = np.asarray(states, np.float32).reshape(-1, STATE_DIM)
        self.state_mean.copy_(torch.from_numpy(states.mean(0)))
        self.state_std.copy_(torch.from_numpy(np.maximum(states.std(0), 1e-3)))

    @torch.no_grad()
    def predict(self, image, state, action, history=None) -> tuple[np.ndarray, np.ndarray]:
        """Steps a batch of (image, state, action) triples once, in eval mode.

        Args:
            image: ``(B, H, W, 3)`` or ``(H, W, 3)`` uint8 frames of ``config.image_size``.
            state: ``(B, 7)`` or ``(7,)`` proprio states.
            action: ``(B, 7)`` or ``(7,)`` actions.
            history: ``(B, 17)`` or ``(17,)`` previous steps (:func:`previous_step`), or ``None``
                for an episode's first step; read only by a model with ``config.history``.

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
        next_frames, next_state = self._step(frames, state_t, action_t, history=history_t)
        self.train(was_training)
        out_img = self.tensor_to_frames(next_frames)
        out_state = next_state.numpy().astype(np.float32)
        return (out_img[0], out_state[0]) if single else (out_img, out_state)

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

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_state(self, **extra) -> dict:
        """The dict to pass to ``save_checkpoint`` (architecture, frame size, weights, extras)."""
        return {"kind": CHECKPOINT_KIND, "config": dataclasses.asdict(self.config),
                "image_size": self.config.image_size, "model": self.state_dict(), **extra}

    @classmethod
    def from_checkpoint(cls, source: str | Path | dict, image_size: int | None = None,
                        add_flow: bool = False, paint_arm: str | None = None,
                        arm_input: str | None = None, add_background: bool = False,
                        add_history: bool = False, add_proprio: int = 0) -> "DynamicsModel":
        """Builds a model from a checkpoint path or dict, in eval mode.

        The class is the one the checkpoint's ``config.arch`` names, whichever subclass
        this is called on.

        Args:
            source: path written by the dynamics trainer, or the loaded dict.
            image_size: when given, the frame size the caller will feed; a checkpoint trained
                on another size is rejected.
            add_flow: give a ``conv_film`` checkpoint without ``flow`` a zero-initialised flow
                head (the model then computes what the checkpoint computed; fine-tuning
                learns the warp).
            paint_arm: when given, replaces the checkpoint's ``paint_arm`` (the weights are the
                same either way), e.g. to fine-tune a model that learned the arm to paint it.
            arm_input: when given to a ``conv_film`` checkpoint without ``arm_input``, adds the
                arm painted in that domain: a zero-initialised decoder input and a gate that
                starts half open, so on the arm's pixels the model first predicts the mean of
                the checkpoint's frame and the painted arm, elsewhere the checkpoint's frame.
            add_background: give a ``conv_film`` checkpoint without ``background`` the background
                input and gate, zero-initialised and nearly shut (about 2% of the background shows
                at every step). Its background frame is unset, and the model refuses to step,
                until :meth:`ConvDynamicsModel.set_background` sets it (the trainer does).
            add_history: give a ``conv_film`` checkpoint without ``history`` the previous-step input,
                zero-initialised (the model then computes what the checkpoint computed).
            add_proprio: give a ``conv_film`` checkpoint with ``history`` and without a proprio MLP one
                of this width (:attr:`DynamicsConfig.proprio_hidden`), untrained: it predicts the
                state from then on, so fit it (``trainers/dynamics.py``'s ``proprio_steps``) before use.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a dynamics checkpoint, or a frame-size mismatch.
        """
        if isinstance(source, dict):
            state, name = source, "<dict>"
        else:
            state, name = _load_file(Path(source)), str(source)
        if state.get("kind") != CHECKPOINT_KIND:
            raise ValueError(f"Checkpoint {name} is a {state.get('kind')!r} checkpoint, expected {CHECKPOINT_KIND!r}.")
        saved = dict(state["config"])
        saved.setdefault("composite", False)  # written before the mask existed
        saved.setdefault("arch", "patch_transformer")  # written before the conv architecture existed
        saved.setdefault("flow", False)  # written before the flow head existed
        saved.setdefault("paint_arm", "")  # written before arm painting existed
        saved.setdefault("arm_input", "")  # written before the painted-arm input existed
        saved.setdefault("background", False)  # written before the background frame existed
        saved.setdefault("history", False)  # written before the previous-step input existed
        saved.setdefault("proprio_hidden", 0)  # written before the proprio MLP existed
        unknown = sorted(set(saved) - {f.name for f in dataclasses.fields(DynamicsConfig)})
        if unknown:
            raise ValueError(f"Checkpoint {name} has architecture fields this code does not know: {unknown}.")
        config = DynamicsConfig(**saved)
        if image_size is not None and int(image_size) != config.image_size:
            raise ValueError(f"Checkpoint {name} was trained on {config.image_size}x{config.image_size} frames, "
                             f"but {image_size}x{image_size} frames were requested.")
        if paint_arm is not None:
            config = dataclasses.replace(config, paint_arm=paint_arm)
            config.validate()
        new_heads = []  # zero-initialised modules the checkpoint has no weights for
        if add_flow and not config.flow:
            config, new_heads = dataclasses.replace(config, flow=True), new_heads + ["flow_head."]
        if arm_input and config.arm_input and arm_input != config.arm_input:
            raise ValueError(f"Checkpoint {name} reads the arm of the {config.arm_input!r} domain; "
                             f"arm_input {arm_input!r} cannot replace it (its weights learned that arm).")
        if arm_input and not config.arm_input:
            config, new_heads = dataclasses.replace(config, arm_input=arm_input), new_heads + ["arm_merge.", "arm_gate."]
            config.validate()
        if add_background and not config.background:
            config = dataclasses.replace(config, background=True)
            config.validate()
            new_heads += ["background_stem.", "background_gate.", "background"]
        if add_history and not config.history:
            config = dataclasses.replace(config, history=True)
            config.validate()
            new_heads += ["history_in."]
        if add_proprio and not config.proprio_hidden:
            config = dataclasses.replace(config, proprio_hidden=int(add_proprio))
            config.validate()
            new_heads += ["proprio."]
        model = MODEL_CLASSES[config.arch](config)
        missing, unexpected = model.load_state_dict(state["model"], strict=not new_heads)
        if new_heads and (unexpected or any(not k.startswith(tuple(new_heads)) for k in missing)):
            raise ValueError(f"Checkpoint {name} does not match its architecture: missing {missing}, "
                             f"unexpected {unexpected}.")
        return model.eval()

    # ------------------------------------------------------------------ tensors
    def forward(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                history: torch.Tensor | None = None):
        """One step on float frames ``(B, 3, H, W)`` in [0, 1]; returns unclamped predictions.

        ``history`` (B, 17) is the previous step (:func:`previous_step`; ``None``: an episode's
        first step), read only with ``config.history``.

        With ``config.paint_arm`` the arm pixels of the learned frame are replaced by the arm
        rendered at the predicted state (no gradient flows through them). ``config.arm_input``
        acts inside :meth:`learned_step`.
        """
        next_frames, next_state = self.learned_step(frames, state, action, history)
        if not self.config.paint_arm:
            return next_frames, next_state
        arm, mask = self.render_arm(next_state, self.config.paint_arm, next_frames)
        return next_frames * (1.0 - mask) + arm * mask, next_state

    def render_arm(self, states: torch.Tensor, domain: str, like: torch.Tensor):
        """The arm rendered at each state: float ``(B, 3, H, W)`` in [0, 1] and its mask ``(B, 1, H, W)``.

        No gradient flows to ``states``; the tensors take ``like``'s dtype and device.
        """
        if self._arm_painter is None or self._arm_painter_domain != domain:
            from sitcom_gym.envs.arm_painter import ArmPainter

            if self._arm_painter is not None:
                self._arm_painter.close()
            self._arm_painter, self._arm_painter_domain = ArmPainter(domain, self.config.image_size), domain
        rgb, mask = self._arm_painter.paint(states.detach().cpu().numpy())
        arm = torch.from_numpy(rgb).to(like).permute(0, 3, 1, 2).div_(255.0)
        return arm, torch.from_numpy(mask).to(like).unsqueeze(1)

    def learned_step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                     history: torch.Tensor | None = None):
        """The network's prediction, before ``paint_arm`` pastes the arm (same arguments as ``forward``).

        With ``arm_input`` it already reads and blends the painted arm.
        """
        raise NotImplementedError

    def __getstate__(self):  # the painter holds a GL context: copies and pickles build their own
        return {**self.__dict__, "_arm_painter": None}

    def _step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor, clamp: bool = True,
              history: torch.Tensor | None = None):
        next_frames, next_state = self(frames, state, action, history)
        return (next_frames.clamp(0.0, 1.0) if clamp else next_frames), next_state

    def _normalised_inputs(self, state: torch.Tensor, action: torch.Tensor):
        return (state - self.state_mean) / self.state_std, action / self.action_scale


class PatchDynamicsModel(DynamicsModel):
    """Encoder-decoder patch transformer predicting the next frame and proprio state.

    Args: as :class:`DynamicsModel`; ``config.arch`` must be ``"patch_transformer"``.
    """

    def __init__(self, config: DynamicsConfig | None = None, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        config = config or DynamicsConfig()
        super().__init__(config, action_scale, state_mean, state_std)
        if config.arch != "patch_transformer":
            raise ValueError(f"PatchDynamicsModel needs arch 'patch_transformer', got {config.arch!r}.")
        if config.flow:
            raise ValueError("flow is a conv_film option; the patch transformer has no flow head.")
        if config.arm_input:
            raise ValueError("arm_input is a conv_film option; the patch transformer has no painted-arm input.")
        if config.background:
            raise ValueError("background is a conv_film option; the patch transformer has no background frame.")
        if config.history:
            raise ValueError("history is a conv_film option; the patch transformer reads no previous step.")
        p, d = config.patch_size, config.dim
        self.grid = config.image_size // p
        self.num_patches = self.grid * self.grid
        patch_dim = 3 * p * p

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

    def learned_step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                     history: torch.Tensor | None = None):  # no history input (refused in __init__)
        b = frames.shape[0]
        patches = self._patchify(frames)  # (B, N, 3 p p)
        tokens = self.patch_embed(patches * 2.0 - 1.0) + self.pos_embed
        norm_state, norm_action = self._normalised_inputs(state, action)
        act = self.action_embed(norm_action).unsqueeze(1)  # (B, 1, d)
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



def _unit_grid(size: int) -> torch.Tensor:
    """``(size, size, 2)`` pixel-centre coordinates (x, y) spanning [-1, 1] (grid_sample's convention)."""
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


class ConvDynamicsModel(DynamicsModel):
    """Convolutional U-Net with FiLM conditioning and a composited per-pixel change.

    Args: as :class:`DynamicsModel`; ``config.arch`` must be ``"conv_film"``.
    """

    def __init__(self, config: DynamicsConfig | None = None, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        config = config or DynamicsConfig(arch="conv_film", patch_size=4)
        super().__init__(config, action_scale, state_mean, state_std)
        if config.arch != "conv_film":
            raise ValueError(f"ConvDynamicsModel needs arch 'conv_film', got {config.arch!r}.")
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
        self.flow_head = None
        if config.flow:  # per pixel: a displacement (dx, dy) in pixels, zero at the start
            self.flow_head = nn.Conv2d(c, 2 * p * p, 1)
            nn.init.zeros_(self.flow_head.weight)
            nn.init.zeros_(self.flow_head.bias)
            self.register_buffer("pixel_grid", _unit_grid(config.image_size)[None], persistent=False)  # (1, H, W, 2)
        nn.init.zeros_(self.state_head[-1].weight)
        nn.init.zeros_(self.state_head[-1].bias)

    def learned_step(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                     history: torch.Tensor | None = None):
        b, _, h, w = frames.shape
        if h != self.config.image_size or w != self.config.image_size:
            raise ValueError(f"Frames are {h}x{w}, this model takes {self.config.image_size}x{self.config.image_size}.")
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
            arm, arm_mask = self.render_arm(next_state, self.config.arm_input, frames)
            x = x + self.arm_merge(F.pixel_unshuffle(torch.cat([arm * 2.0 - 1.0, arm_mask], dim=1), p))
        for block in self.decoder:
            x = block(x, dec_cond)
        features = F.silu(self.out_norm(x))
        out = F.pixel_shuffle(self.head(features), p)  # (B, 4, H, W)
        change, mask = out[:, :3], torch.sigmoid(out[:, 3:])
        if self.flow_head is not None:
            frames = self._warp(frames, F.pixel_shuffle(self.flow_head(features), p))
        next_frames = frames + mask * change
        if self.background_gate is not None:
            shown = torch.sigmoid(F.pixel_shuffle(self.background_gate(features), p))
            next_frames = next_frames + shown * (background - next_frames)
        if self.arm_gate is not None:
            gate = arm_mask * torch.sigmoid(F.pixel_shuffle(self.arm_gate(features), p))
            next_frames = next_frames + gate * (arm - next_frames)
        return next_frames, next_state

    def _proprio_delta(self, norm_state, norm_action, history):
        if history is None:
            history = norm_state.new_zeros(len(norm_state), HISTORY_DIM)
        scale = torch.cat([self.action_scale, self.action_scale, self.action_scale[:TARGET_OFFSET_DIM]])
        return self.proprio(torch.cat([norm_state, norm_action, history / scale], dim=1))

    def proprio_step(self, state: torch.Tensor, action: torch.Tensor, history: torch.Tensor | None = None):
        """The next proprio state ``(B, 7)`` from the proprio MLP (``config.proprio_hidden``) alone,
        without a frame: the model's full step predicts the same pose; the opening is held (the full
        step reads it from the frame).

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
            TypeError: the frames are not uint8. ValueError: the model has no background, no
            frames were given, or they are of another size.
        """
        if self.background_stem is None:
            raise ValueError("This model has no background (DynamicsConfig.background is False).")
        frames = self._checked_frames(images)
        if not len(frames):
            raise ValueError("set_background needs at least one frame.")
        median = frames.median(dim=0).values  # on uint8: a float copy of every frame would take ~8x the memory
        self.background.copy_(median.permute(2, 0, 1)[None].float().div_(255.0))

    def _warp(self, frames: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        """Samples ``frames`` at each pixel plus its displacement ``flow`` (B, 2, H, W), in pixels."""
        scale = 2.0 / (self.config.image_size - 1)  # pixels -> grid_sample's [-1, 1] coordinates
        grid = self.pixel_grid + flow.permute(0, 2, 3, 1) * scale
        return F.grid_sample(frames, grid, mode="bilinear", padding_mode="border", align_corners=True)


MODEL_CLASSES = {"patch_transformer": PatchDynamicsModel, "conv_film": ConvDynamicsModel}


def build_dynamics_model(config: DynamicsConfig, **kwargs) -> DynamicsModel:
    """A fresh model of the architecture ``config.arch`` names (``kwargs`` as :class:`DynamicsModel`)."""
    config.validate()
    return MODEL_CLASSES[config.arch](config, **kwargs)


class ProprioMLP(nn.Module):
    """Normalised (state, action, history) ``(B, 31)`` -> normalised next change of the end effector's
    pose ``(B, 6)`` (the finger opening depends on what lies between the fingers: the frame tells)."""

    def __init__(self, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(STATE_DIM + ACTION_DIM + HISTORY_DIM, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, OPENING))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def advance_target(target, action) -> torch.Tensor:
    """The task env's controller target after ``action``, ``(..., 3)``: its translation clipped to
    +-``MAX_TRANSLATION``, added, and the sum clipped to the workspace (``envs.base.WidowXEnv.step``)."""
    target = torch.as_tensor(target, dtype=torch.float32)
    step = torch.as_tensor(action, dtype=torch.float32)[..., :TARGET_OFFSET_DIM].clamp(-MAX_TRANSLATION, MAX_TRANSLATION)
    low, high = (torch.tensor(b, dtype=torch.float32, device=target.device) for b in (WORKSPACE_LOW, WORKSPACE_HIGH))
    return torch.clamp(target + step, low, high)


def controller_targets(first_state, actions) -> np.ndarray:
    """The controller's target position through an episode recorded from reset, ``(T + 1, 3)`` float32:
    the end effector's position at reset, then :func:`advance_target` after each of the ``(T, 7)`` actions."""
    targets = [torch.as_tensor(np.asarray(first_state[:3], np.float32))]
    for action in torch.as_tensor(np.asarray(actions, np.float32)):
        targets.append(advance_target(targets[-1], action))
    return torch.stack(targets).numpy()


def previous_step(previous_action, previous_state, state, previous_history=None) -> torch.Tensor:
    """The history input of a step, ``(B, 17)``: the previous action, the state change it caused, and
    the controller target's offset from the end effector now.

    Args:
        previous_action: ``(B, 7)`` the action taken before the current step.
        previous_state: ``(B, 7)`` the state it was taken in.
        state: ``(B, 7)`` the current state.
        previous_history: ``(B, 17)`` the history of the previous step, whose target offset the
            action moved (:func:`advance_target`); ``None``: the target was at the end effector.
    """
    previous_action, previous_state, state = (torch.as_tensor(x, dtype=torch.float32)
                                              for x in (previous_action, previous_state, state))
    target = previous_state[..., :TARGET_OFFSET_DIM]
    if previous_history is not None:
        target = target + torch.as_tensor(previous_history, dtype=torch.float32)[..., PREVIOUS_STEP_DIM:]
    offset = advance_target(target, previous_action) - state[..., :TARGET_OFFSET_DIM]
    return torch.cat([previous_action, state - previous_state, offset], dim=-1)


def observation_history(obs: dict) -> torch.Tensor:
    """The history input ``(17,)`` of a planning observation: from its ``previous_action`` and
    ``previous_state`` (``planning.base.with_previous_step``), zeros when it carries neither; the
    target offset from its ``controller_target``, zeros without one.

    Raises:
        ValueError: only one of the two previous-step keys, or a value of the wrong size or not finite.
    """
    given = [k for k in (PREVIOUS_ACTION_KEY, PREVIOUS_STATE_KEY) if k in obs]
    if len(given) == 1:
        raise ValueError(f"An observation with a previous step needs both {PREVIOUS_ACTION_KEY!r} and "
                         f"{PREVIOUS_STATE_KEY!r}; it has only {given[0]!r}.")
    keys = given + [CONTROLLER_TARGET_KEY] * (CONTROLLER_TARGET_KEY in obs)
    history = torch.zeros(HISTORY_DIM)
    if not keys:
        return history
    sizes = {PREVIOUS_ACTION_KEY: ACTION_DIM, PREVIOUS_STATE_KEY: STATE_DIM, "state": STATE_DIM,
             CONTROLLER_TARGET_KEY: TARGET_OFFSET_DIM}
    values = {}
    for name in [*keys, "state"]:
        value = torch.as_tensor(np.asarray(obs[name], np.float32))
        if value.shape != (sizes[name],) or not torch.isfinite(value).all():
            raise ValueError(f"The observation's {name!r} must be {sizes[name]} finite numbers, got {value.tolist()}.")
        values[name] = value
    if given:
        history[:PREVIOUS_STEP_DIM] = previous_step(values[PREVIOUS_ACTION_KEY], values[PREVIOUS_STATE_KEY],
                                                    values["state"])[:PREVIOUS_STEP_DIM]
    if CONTROLLER_TARGET_KEY in values:
        history[PREVIOUS_STEP_DIM:] = values[CONTROLLER_TARGET_KEY] - values["state"][:TARGET_OFFSET_DIM]
    return history


def unroll(model: nn.Module, frames: torch.Tensor, state: torch.Tensor, actions: torch.Tensor,
           clamp: bool = True, history: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Open-loop multi-step rollout feeding the model its own predictions (DAgger-style).

    Args:
        model: callable ``model(frames, state, action) -> (next_frames, next_state)``; a model whose
            ``reads_history`` is true is also given ``history``.
        frames: ``(B, 3, H, W)`` float start frames. state: ``(B, 7)``.
        actions: ``(B, L, 7)`` action sequence.
        clamp: clamp each predicted frame to [0, 1] before feeding it back.
        history: ``(B, 17)`` the step before the first (:func:`previous_step`), or ``None`` at an
            episode's start. Each later step's history is the unroll's own previous action and
            predicted state change, with the target moved by the action.

    Returns:
        ``(frames (B, L, 3, H, W), states (B, L, 7))``: the L predicted steps. Gradients
        flow through the whole unroll.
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


def _check_batch(frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                 history: torch.Tensor | None = None) -> None:
    sizes = {"image": frames.shape[0], "state": state.shape[0], "action": action.shape[0]}
    if history is not None:
        sizes["history"] = history.shape[0]
    if len(set(sizes.values())) != 1:
        raise ValueError(f"Batch sizes differ: {sizes}.")
