"""The project's compact vision-language-action model (a stand-in for OpenVLA on 2 CPU cores).

Inputs: the camera image (ViT-style 8x8 patches), the instruction (a word vocabulary
built from the training instructions) and, optionally, the proprioceptive state. One
transformer encoder reads ``[image patches, words, state, 7 action queries]``; each action
query is read out as logits over 256 bins of its action dimension (OpenVLA's action
tokens, decoded in parallel as in OpenVLA-OFT rather than autoregressively, so one
forward pass gives the whole action). Greedy decoding takes the argmax bin; sampling
draws each token from ``softmax(logits / temperature)``.

:class:`VLAPolicy` wraps the network with its tokenizers and statistics and implements
the :class:`~sitcom_gym.policies.protocol.Policy` protocol, vectorised over the batch.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from sitcom_gym.catalog import ACTION_DIM, STATE_DIM

from .protocol import batch_size, check_actions, check_temperature
from .tokenizer import ActionTokenizer, WordTokenizer

CHECKPOINT_KIND = "sitcom_vla"
FORMAT_VERSION = 1
# Options removed from VLAConfig -> the stored value that behaves as the code without them.
REMOVED_OPTIONS = {"keypoint_upsample": 1}
OBJECT_DIM = 6  # source xyz, target xyz


@dataclasses.dataclass
class VLAConfig:
    """Architecture of the compact VLA (saved in, and checked against, every checkpoint)."""

    image_size: int = 64
    patch_size: int = 16
    stem: str = "conv"  # "conv": stride-2 convolutions down to the patch grid; "patch": one linear patch embedding
    d_model: int = 128
    depth: int = 4
    heads: int = 4
    mlp_ratio: int = 4
    vocab_size: int = 32
    max_words: int = 16
    use_state: bool = True
    keypoints: int = 0  # > 0: add a token of this many spatial-softmax keypoints from the conv stem (x, y each)
    pool_text: bool = True  # one instruction token (position-aware mean of word embeddings) instead of one per word
    num_bins: int = 256
    dropout: float = 0.0
    # Head on the keypoints predicting the source and target objects' positions (in the units of
    # the normalised proprio state), trained with an auxiliary loss: a direct signal that makes
    # the image encoder localise what to reach for. Its prediction, and the offsets from the end
    # effector to both objects, form a token the action queries read.
    object_head: bool = False
    # The object head also reads the pooled instruction embedding (which blob is the source).
    object_text: bool = False

    def validate(self) -> None:
        if self.stem not in ("conv", "patch"):
            raise ValueError(f"VLAConfig.stem must be 'conv' or 'patch', got {self.stem!r}.")
        if self.stem == "conv" and (self.patch_size < 2 or self.patch_size & (self.patch_size - 1)):
            raise ValueError(f"The conv stem needs a power-of-two patch_size >= 2, got {self.patch_size}.")
        if self.keypoints and (self.stem != "conv" or self.patch_size < 4):
            raise ValueError("VLAConfig.keypoints needs the conv stem with patch_size >= 4.")
        if self.object_text and not self.object_head:
            raise ValueError("VLAConfig.object_text feeds the object head: set object_head too.")
        if self.object_head and not self.keypoints:
            raise ValueError("VLAConfig.object_head reads the keypoints: set keypoints > 0.")
        if self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} must be a multiple of patch_size {self.patch_size}.")
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} must be a multiple of heads {self.heads}.")
        for name in ("image_size", "patch_size", "d_model", "depth", "heads", "mlp_ratio", "vocab_size",
                     "max_words", "num_bins"):
            if getattr(self, name) < 1:
                raise ValueError(f"VLAConfig.{name} must be >= 1, got {getattr(self, name)}.")


def config_from_dict(values: dict) -> "VLAConfig":
    """The :class:`VLAConfig` a checkpoint stored; a removed option (:data:`REMOVED_OPTIONS`) is accepted
    at the value that behaves as without it.

    Raises:
        ValueError: unknown keys or bad values, or a removed option set to anything else.
    """
    from sitcom_gym.config import make_config

    values = dict(values)
    for key, neutral in REMOVED_OPTIONS.items():
        stored = values.pop(key, neutral)
        if stored != neutral:
            raise ValueError(f"VLAConfig.{key}={stored!r} is an option this code no longer has (only {key}={neutral}); "
                             f"retrain the policy.")
    return make_config(VLAConfig, values)


class CompactVLA(nn.Module):
    """The network: tokens in, (B, 7, num_bins) action-token logits out."""

    def __init__(self, config: VLAConfig):
        super().__init__()
        config.validate()
        self.config = config
        d = config.d_model
        num_patches = (config.image_size // config.patch_size) ** 2
        self.patch_embed = self._stem(config)
        if config.keypoints:
            # Spatial softmax over a quarter-resolution feature map: the expected (x, y) of each of
            # K learned features, the classic sample-efficient image encoder for visuomotor BC.
            mid = self.patch_embed[2].out_channels
            self.keypoint_conv = nn.Conv2d(mid, config.keypoints, 1)
            side = config.image_size // 4
            grid = torch.linspace(-1.0, 1.0, side)
            self.register_buffer("keypoint_grid", torch.stack(torch.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2),
                                 persistent=False)
            self.keypoint_embed = nn.Sequential(nn.Linear(2 * config.keypoints, d), nn.GELU(), nn.Linear(d, d))
        object_in = 2 * config.keypoints + (d if config.object_text else 0)
        self.object_head = (nn.Sequential(nn.Linear(object_in, d), nn.GELU(), nn.Linear(d, OBJECT_DIM))
                            if config.object_head else None)
        self.object_embed = (nn.Sequential(nn.Linear(2 * OBJECT_DIM, d), nn.GELU(), nn.Linear(d, d))
                             if config.object_head else None)
        # A direct path from (objects, offsets, state, instruction) to the action logits, added to
        # the transformer's, so the offsets reach the actions without attention having to learn it.
        self.object_action = (nn.Sequential(nn.Linear(2 * OBJECT_DIM + STATE_DIM + d, 2 * d), nn.GELU(),
                                            nn.Linear(2 * d, ACTION_DIM * config.num_bins))
                              if config.object_head else None)
        self.patch_pos = nn.Parameter(torch.randn(1, num_patches, d) * 0.02)
        self.word_embed = nn.Embedding(config.vocab_size, d, padding_idx=0)
        self.word_pos = nn.Parameter(torch.randn(1, config.max_words, d) * 0.02)
        self.text_proj = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, d)) if config.pool_text else None
        self.state_embed = nn.Sequential(nn.Linear(STATE_DIM, d), nn.GELU(), nn.Linear(d, d)) if config.use_state else None
        self.action_queries = nn.Parameter(torch.randn(1, ACTION_DIM, d) * 0.02)
        layer = nn.TransformerEncoderLayer(d, config.heads, d * config.mlp_ratio, config.dropout,
                                           activation="gelu", batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, config.depth, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, config.num_bins)

    @staticmethod
    def _stem(config: VLAConfig) -> nn.Module:
        """Image -> (B, d, H / patch, W / patch). The conv stem (as in "early convolutions help
        transformers see better") halves the resolution per layer, so a 64 px image becomes a
        4x4 grid of tokens at patch 16: few tokens keep a batch of candidates cheap."""
        d = config.d_model
        if config.stem == "patch":
            return nn.Conv2d(3, d, kernel_size=config.patch_size, stride=config.patch_size)
        layers, channels = [], 3
        num_layers = config.patch_size.bit_length() - 1
        for i in range(num_layers):
            out = d if i == num_layers - 1 else min(32 * 2 ** i, d)
            layers += [nn.Conv2d(channels, out, 3, stride=2, padding=1)] + ([nn.GELU()] if i < num_layers - 1 else [])
            channels = out
        return nn.Sequential(*layers)

    def _keypoints(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Centred images -> (quarter-resolution features, (B, 2K) keypoint coordinates)."""
        quarter = self.patch_embed[:4](x)  # two stride-2 convolutions (+ GELU): H / 4
        logits = self.keypoint_conv(quarter)
        attention = torch.softmax(logits.flatten(2), -1)  # (B, K, side * side)
        return quarter, (attention @ self.keypoint_grid).flatten(1)

    def _instruction(self, words: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Word ids -> (text tokens, their padding mask, one pooled (B, d) vector)."""
        b = words.shape[0]
        text = self.word_embed(words) + self.word_pos[:, : words.shape[1]]
        if self.config.pool_text:
            real = (words != 0).unsqueeze(-1).float()
            text = self.text_proj((text * real).sum(1, keepdim=True) / real.sum(1, keepdim=True).clamp(min=1.0))
            return text, torch.zeros(b, 1, dtype=torch.bool), text[:, 0]
        return text, words == 0, text.mean(1)

    def _objects(self, coords: torch.Tensor, pooled_text: torch.Tensor | None) -> torch.Tensor:
        if self.config.object_text:
            if pooled_text is None:
                raise ValueError("This VLA's object head reads the instruction: pass its word ids.")
            coords = torch.cat([coords, pooled_text], 1)
        return self.object_head(coords)

    def locate(self, images: torch.Tensor, words: torch.Tensor | None = None) -> torch.Tensor:
        """The object head alone: (B, 3, H, W) images in [0, 1] -> (B, 6) normalised object xyz.

        Cheaper than :meth:`forward` (only the first two convolutions run), so the trainer can
        supervise localisation on extra frames that have no action labels. ``words`` (B,
        max_words) are needed when ``config.object_text``.
        """
        if self.object_head is None:
            raise ValueError("This VLA has no object head (VLAConfig.object_head is False).")
        pooled = self._instruction(words)[2] if (self.config.object_text and words is not None) else None
        return self._objects(self._keypoints(images - 0.5)[1], pooled)

    def locate_parameters(self) -> list[nn.Parameter]:
        """The parameters :meth:`locate` depends on: the first two convolutions, the keypoint
        convolution, the object head (and the instruction encoder with ``config.object_text``)."""
        if self.object_head is None:
            raise ValueError("This VLA has no object head (VLAConfig.object_head is False).")
        modules = [self.patch_embed[:4], self.keypoint_conv, self.object_head]
        if self.config.object_text:
            modules += [self.word_embed, self.text_proj] if self.text_proj is not None else [self.word_embed]
        params = [p for m in modules for p in m.parameters()]
        return params + ([self.word_pos] if self.config.object_text else [])

    def forward(self, images: torch.Tensor, words: torch.Tensor, state: torch.Tensor | None = None,
                return_objects: bool = False):
        """Action-token logits.

        Args:
            images: (B, 3, H, W) float in [0, 1].
            words: (B, max_words) int64 word ids, 0 = padding.
            state: (B, 7) normalised proprio state (used when ``config.use_state``).
            return_objects: also return the object head's (B, 6) source and target xyz, normalised
                like the state's xyz (``(position - state_mean[:3]) / state_std[:3]``).

        Returns:
            (B, 7, num_bins) logits, or ``(logits, objects)`` with ``return_objects``.
        """
        if return_objects and self.object_head is None:
            raise ValueError("This VLA has no object head (VLAConfig.object_head is False).")
        objects = offsets = None
        b = images.shape[0]
        x = images - 0.5
        text, text_pad, pooled_text = self._instruction(words)
        if self.config.keypoints:
            quarter, coords = self._keypoints(x)
            keypoints = self.keypoint_embed(coords).unsqueeze(1)
            if self.object_head is not None:
                objects = self._objects(coords, pooled_text)
                ee = state[:, None, :3] if state is not None else torch.zeros(b, 1, 3)
                offsets = (objects.reshape(b, 2, 3) - ee).flatten(1)  # end effector -> source, -> target
                keypoints = torch.cat([keypoints, self.object_embed(torch.cat([objects, offsets], 1)).unsqueeze(1)], 1)
            x = self.patch_embed[4:](quarter)
        else:
            x = self.patch_embed(x)
        patches = x.flatten(2).transpose(1, 2) + self.patch_pos
        if self.config.keypoints:
            patches = torch.cat([patches, keypoints], 1)
        parts, pad = [patches, text], [torch.zeros(b, patches.shape[1], dtype=torch.bool), text_pad]
        if self.state_embed is not None:
            parts.append(self.state_embed(state).unsqueeze(1))
            pad.append(torch.zeros(b, 1, dtype=torch.bool))
        parts.append(self.action_queries.expand(b, -1, -1))
        pad.append(torch.zeros(b, ACTION_DIM, dtype=torch.bool))
        hidden = self.encoder(torch.cat(parts, 1), src_key_padding_mask=torch.cat(pad, 1))
        logits = self.head(self.norm(hidden[:, -ACTION_DIM:]))
        if self.object_action is not None:
            direct = torch.cat([objects, offsets, state if state is not None else torch.zeros(b, STATE_DIM),
                                pooled_text], 1)
            logits = logits + self.object_action(direct).reshape(b, ACTION_DIM, -1)
        return (logits, objects) if return_objects else logits


class VLAPolicy:
    """The compact VLA as a :class:`~sitcom_gym.policies.protocol.Policy`.

    Args:
        model: the network.
        action_tokenizer: action bins and their normalisation statistics.
        word_tokenizer: the instruction vocabulary.
        state_mean, state_std: proprio-state normalisation (7 values each).
        seed: seed of the sampling generator (``None``: nondeterministic).
        name: how errors and reports refer to this policy.
    """

    def __init__(self, model: CompactVLA, action_tokenizer: ActionTokenizer, word_tokenizer: WordTokenizer,
                 state_mean=None, state_std=None, seed: int | None = None, name: str = "compact-vla"):
        if len(word_tokenizer) > model.config.vocab_size:
            raise ValueError(f"Vocabulary of {len(word_tokenizer)} words exceeds the model's vocab_size "
                             f"{model.config.vocab_size}.")
        if action_tokenizer.num_bins != model.config.num_bins:
            raise ValueError(f"Action tokenizer has {action_tokenizer.num_bins} bins, model {model.config.num_bins}.")
        self.model = model.eval()
        self.action_tokenizer = action_tokenizer
        self.word_tokenizer = word_tokenizer
        self.state_mean = np.zeros(STATE_DIM, np.float32) if state_mean is None else np.asarray(state_mean, np.float32)
        self.state_std = np.ones(STATE_DIM, np.float32) if state_std is None else np.asarray(state_std, np.float32)
        self.name = name
        self.generator = torch.Generator()
        self.seed(seed)

    # ------------------------------------------------------------------ Policy protocol
    def act(self, obs: dict) -> np.ndarray:
        """Greedy action (7,) for one observation."""
        return self.predict(obs, deterministic=True)[0][0]

    def sample(self, obs_batch: dict, temperature: float = 1.0) -> np.ndarray:
        """One action per observation of a batch, (B, 7); temperature 0 is greedy."""
        return self._actions(obs_batch, check_temperature(temperature))

    def reset(self) -> None:
        """The VLA is stateless between steps."""

    def to(self, device) -> "VLAPolicy":
        """Moves the model to ``device`` (a ``torch.device``); observations cross to it, actions come
        back as numpy. Sampling stays on the CPU generator, so a seed gives the same draws anywhere."""
        self.model.to(device)
        return self

    def seed(self, seed: int | None) -> None:
        """Reseeds the sampling generator."""
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def predict(self, observation: dict, deterministic: bool = True):
        """SB3-style: a single observation (image (H, W, 3)) or a batch (image (B, H, W, 3)).

        Returns:
            ``(actions, None)``: actions (1, 7) for a single observation, (B, 7) for a batch.
        """
        image = np.asarray(observation["image"]) if isinstance(observation, dict) and "image" in observation else None
        if image is None:
            raise ValueError(f"{self.name}: an observation must be a dict with an 'image' entry.")
        single = image.ndim == 3
        batch = {k: ([v] if single and k == "instruction" else (np.asarray(v)[None] if single else v))
                 for k, v in observation.items()}
        return self._actions(batch, 0.0 if deterministic else 1.0), None

    # ------------------------------------------------------------------ tensors
    def encode_observations(self, obs_batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Observation batch -> model inputs (images, words, state), validating sizes."""
        cfg = self.model.config
        if not isinstance(obs_batch, dict) or "image" not in obs_batch:
            keys = sorted(obs_batch) if isinstance(obs_batch, dict) else type(obs_batch).__name__
            raise ValueError(f"{self.name}: an observation batch must be a dict with an 'image' entry, got {keys}.")
        n = batch_size(obs_batch)
        images = np.asarray(obs_batch["image"])
        expected = (n, cfg.image_size, cfg.image_size, 3)
        if images.shape != expected:
            raise ValueError(f"{self.name} was trained on {cfg.image_size}x{cfg.image_size} images and expects a batch "
                             f"of shape {expected}, got {images.shape}; build the env with image_size={cfg.image_size}.")
        if images.dtype != np.uint8:
            raise TypeError(f"{self.name} expects uint8 images, got {images.dtype}.")
        instructions = obs_batch.get("instruction")
        if isinstance(instructions, str):
            instructions = [instructions] * n
        if instructions is None or len(instructions) != n:
            raise ValueError(f"{self.name} needs one instruction per observation ({n}), got {instructions!r}.")
        image_t = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)
        words = torch.from_numpy(self.word_tokenizer.encode(list(instructions)))
        state = None
        if cfg.use_state:
            if "state" not in obs_batch:
                raise ValueError(f"{self.name} uses the proprio state but the observation has no 'state'.")
            raw = np.asarray(obs_batch["state"], dtype=np.float32)
            if raw.shape != (n, STATE_DIM):
                raise ValueError(f"{self.name} expects states of shape {(n, STATE_DIM)}, got {raw.shape}.")
            if not np.all(np.isfinite(raw)):  # NaN would give NaN logits: garbage actions or a sampling crash
                raise ValueError(f"{self.name} got a state with NaN or inf: {raw.tolist()}.")
            state = torch.from_numpy((raw - self.state_mean) / self.state_std)
        return image_t, words, state

    def _actions(self, obs_batch: dict, temperature: float) -> np.ndarray:
        images, words, state = self.encode_observations(obs_batch)
        device = next(self.model.parameters()).device
        with torch.inference_mode():
            logits = self.model(images.to(device), words.to(device), None if state is None else state.to(device))
            logits = logits.cpu()  # a no-op on the CPU
            if temperature == 0:
                tokens = logits.argmax(-1)
            else:
                probs = torch.softmax(logits / temperature, -1).reshape(-1, logits.shape[-1])
                tokens = torch.multinomial(probs, 1, generator=self.generator).reshape(logits.shape[:-1])
        actions = self.action_tokenizer.decode(tokens.numpy())
        return check_actions(actions, (images.shape[0], ACTION_DIM), self.name)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self, meta: dict | None = None) -> dict:
        """Everything needed to rebuild the policy (weights, config, tokenizers, statistics)."""
        return {
            "kind": CHECKPOINT_KIND, "format_version": FORMAT_VERSION,
            "config": dataclasses.asdict(self.model.config),
            "model": {k: v.detach().clone() for k, v in self.model.state_dict().items()},
            "action_tokenizer": self.action_tokenizer.state_dict(),
            "word_tokenizer": self.word_tokenizer.state_dict(),
            "state_mean": self.state_mean.tolist(), "state_std": self.state_std.tolist(),
            "meta": dict(meta or {}),
        }

    def save(self, path: str | os.PathLike, meta: dict | None = None) -> Path:
        """Writes the policy checkpoint atomically."""
        from sitcom_gym.checkpoint_io import save_checkpoint

        return save_checkpoint(path, self.state_dict(meta))

    @classmethod
    def from_state_dict(cls, state: dict, source: str = "checkpoint", seed: int | None = None) -> "VLAPolicy":
        """Rebuilds a policy, with errors that say how a checkpoint does not match this code.

        Raises:
            ValueError: wrong kind or format version, unknown config keys, or weights that do
                not fit the architecture the config describes.
        """
        if state.get("kind") != CHECKPOINT_KIND:
            raise ValueError(f"{source} is a {state.get('kind')!r} checkpoint, expected {CHECKPOINT_KIND!r}.")
        if state.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{source} has VLA format version {state.get('format_version')!r}; this code reads "
                             f"version {FORMAT_VERSION}.")
        missing = [k for k in ("config", "model", "action_tokenizer", "word_tokenizer") if k not in state]
        if missing:
            raise ValueError(f"{source} lacks the entries {missing}.")
        try:
            config = config_from_dict(state["config"])
        except (ValueError, TypeError) as err:
            raise ValueError(f"{source} has a config that does not match this code's VLAConfig: {err}") from err
        model = CompactVLA(config)
        try:
            model.load_state_dict(state["model"], strict=True)
        except RuntimeError as err:
            first = str(err).strip().splitlines()
            raise ValueError(f"{source} weights do not match the architecture of its config {config}: "
                             f"{' '.join(first[:3])}") from err
        return cls(model, ActionTokenizer.from_state_dict(state["action_tokenizer"]),
                   WordTokenizer.from_state_dict(state["word_tokenizer"]),
                   state.get("state_mean"), state.get("state_std"), seed=seed,
                   name=str(state.get("meta", {}).get("name", "compact-vla")))

    @classmethod
    def load(cls, path: str | os.PathLike, seed: int | None = None) -> "VLAPolicy":
        """Loads a checkpoint written by :meth:`save` (or a trainer's run checkpoint).

        Raises:
            FileNotFoundError: no such file.
            ValueError: corrupted, of another kind, or not matching this code.
        """
        from sitcom_gym.checkpoint_io import load_checkpoint

        state = load_checkpoint(path)
        if state.get("kind") != CHECKPOINT_KIND and isinstance(state.get("policy"), dict):
            state = state["policy"]  # a trainer run checkpoint embeds the policy
        return cls.from_state_dict(state, source=f"Checkpoint {path}", seed=seed)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.model.parameters())
