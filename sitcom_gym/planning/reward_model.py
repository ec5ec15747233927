"""A learned reward ``r(I_l, T)``: a small CNN on a 64x64 frame plus the instruction.

Trained (``python -m sitcom_gym.trainers.reward_model``) to regress the privileged task
reward of collected frames, so world-model planning can score imagined final frames
without a simulator, as it would on a real robot. The instruction is a bag of hashed
words (no vocabulary to keep in sync), so any instruction text is accepted.
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path

import numpy as np
import torch
from torch import nn

from sitcom_gym.checkpoint_io import load_checkpoint

CHECKPOINT_KIND = "sitcom_reward_model"


@dataclasses.dataclass
class RewardModelConfig:
    """Architecture of :class:`RewardModel` (stored in every checkpoint)."""

    image_size: int = 64
    channels: int = 32
    text_buckets: int = 512
    text_dim: int = 32
    hidden: int = 256


def hash_words(instructions, buckets: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Instructions -> (flat word-bucket ids, offsets) for ``nn.EmbeddingBag``."""
    ids, offsets = [], []
    for text in instructions:
        offsets.append(len(ids))
        words = str(text).lower().split() or [""]
        ids += [zlib.crc32(w.encode()) % buckets for w in words]
    return torch.tensor(ids, dtype=torch.long), torch.tensor(offsets, dtype=torch.long)


class RewardModel(nn.Module):
    """Frame + instruction -> predicted task reward (in the units of the task reward)."""

    def __init__(self, config: RewardModelConfig | None = None):
        super().__init__()
        self.config = config or RewardModelConfig()
        c = self.config.channels
        if self.config.image_size % 16:
            raise ValueError(f"image_size must be a multiple of 16, got {self.config.image_size}.")
        self.conv = nn.Sequential(
            nn.Conv2d(3, c, 5, 2, 2), nn.GELU(),
            nn.Conv2d(c, 2 * c, 3, 2, 1), nn.GELU(),
            nn.Conv2d(2 * c, 4 * c, 3, 2, 1), nn.GELU(),
            nn.Conv2d(4 * c, 4 * c, 3, 2, 1), nn.GELU(),
        )
        side = self.config.image_size // 16
        self.text = nn.EmbeddingBag(self.config.text_buckets, self.config.text_dim, mode="mean")
        self.head = nn.Sequential(nn.Linear(4 * c * side * side + self.config.text_dim, self.config.hidden), nn.GELU(),
                                  nn.Linear(self.config.hidden, 1))
        # Target normalisation, measured on the training data.
        self.register_buffer("reward_mean", torch.zeros(()))
        self.register_buffer("reward_std", torch.ones(()))

    @property
    def image_size(self) -> int:
        return self.config.image_size

    def forward(self, frames: torch.Tensor, word_ids: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """Normalised reward of float frames (B, 3, H, W) in [0, 1]: (B,)."""
        feats = self.conv(frames * 2 - 1).flatten(1)
        return self.head(torch.cat([feats, self.text(word_ids, offsets)], 1)).squeeze(1)

    def frames_to_tensor(self, images) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, 3, H, W) float in [0, 1], rejecting other sizes."""
        t = torch.as_tensor(np.asarray(images))
        s = self.image_size
        if t.ndim != 4 or tuple(t.shape[1:]) != (s, s, 3) or t.dtype != torch.uint8:
            raise ValueError(f"Reward model takes (B, {s}, {s}, 3) uint8 frames, got {tuple(t.shape)} {t.dtype}.")
        return t.permute(0, 3, 1, 2).float().div(255)

    @torch.no_grad()
    def predict(self, images, instructions) -> np.ndarray:
        """Predicted task reward of each frame: (B,) float64."""
        frames = self.frames_to_tensor(images)
        if isinstance(instructions, str):
            instructions = [instructions] * len(frames)
        if len(instructions) != len(frames):
            raise ValueError(f"Got {len(frames)} frames but {len(instructions)} instructions.")
        ids, offsets = hash_words(instructions, self.config.text_buckets)
        was_training = self.training
        self.eval()
        device = self.reward_std.device  # the model's; a no-op on the CPU
        out = self(frames.to(device), ids.to(device), offsets.to(device)) * self.reward_std + self.reward_mean
        self.train(was_training)
        return out.double().cpu().numpy()

    def checkpoint_state(self, **extra) -> dict:
        return {"kind": CHECKPOINT_KIND, "config": dataclasses.asdict(self.config), "model": self.state_dict(),
                **extra}


def load_reward_model(path: str | Path, device: str = "cpu") -> RewardModel:
    """Loads a reward-model checkpoint (eval mode).

    Raises:
        FileNotFoundError: no such file. ValueError: not a reward-model checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No reward-model checkpoint at {path} (train one with "
                                f"python -m sitcom_gym.trainers.reward_model).")
    state = load_checkpoint(path, expected_kind=CHECKPOINT_KIND)
    model = RewardModel(RewardModelConfig(**state["config"]))
    model.load_state_dict(state["model"])
    return model.to(device).eval()
