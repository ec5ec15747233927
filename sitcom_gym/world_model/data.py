"""Episode folders -> in-memory arrays of fixed-length windows for dynamics training/evaluation.

A window of length ``L`` starting at step ``t`` of an episode holds frames ``t..t+L``,
states ``t..t+L`` and actions ``t..t+L-1``. Held-out episodes are chosen by a fixed
rule (every ``holdout_every``-th file of the sorted listing, so every task is
represented), which the trainer and the evaluation share.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Sequence

import numpy as np


@dataclasses.dataclass
class EpisodeArrays:
    """Episodes loaded into memory (lists, one entry per episode)."""

    images: list[np.ndarray]  # (T+1, H, W, 3) uint8
    states: list[np.ndarray]  # (T+1, 7) float32
    actions: list[np.ndarray]  # (T, 7) float32
    names: list[str]
    success: list[bool]
    instructions: list[str] = dataclasses.field(default_factory=list)
    _targets: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)  # episode -> targets

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_transitions(self) -> int:
        return int(sum(len(a) for a in self.actions))

    def windows(self, length: int) -> np.ndarray:
        """(episode, start) index pairs of every window of ``length`` steps, shape (M, 2)."""
        if length < 1:
            raise ValueError(f"Window length must be >= 1, got {length}.")
        pairs = [(e, t) for e, a in enumerate(self.actions) for t in range(len(a) - length + 1)]
        return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)

    def gather(self, pairs: np.ndarray, length: int):
        """Stacks windows: images (B, L+1, H, W, 3) uint8, states (B, L+1, 7), actions (B, L, 7)."""
        imgs = np.stack([self.images[e][t:t + length + 1] for e, t in pairs])
        return (imgs, *self.trajectories(pairs, length))

    def trajectories(self, pairs: np.ndarray, length: int):
        """The windows' states (B, L+1, 7) and actions (B, L, 7), float32, without their frames."""
        states = np.stack([self.states[e][t:t + length + 1] for e, t in pairs])
        actions = np.stack([self.actions[e][t:t + length] for e, t in pairs])
        return states.astype(np.float32), actions.astype(np.float32)

    def history(self, pairs: np.ndarray) -> np.ndarray:
        """The history input at each window's start, (B, 17) float32 (``world_model.history.previous_step``):
        the previous action and the state change it caused (zeros for a window that starts an episode),
        and the controller target's offset from the end effector, rebuilt from the episode's actions
        (``world_model.history.controller_targets``: episodes are recorded from reset)."""
        from sitcom_gym.catalog import HISTORY_DIM, PREVIOUS_STEP_DIM, TARGET_OFFSET_DIM

        from .history import controller_targets

        out = np.zeros((len(pairs), HISTORY_DIM), np.float32)
        targets = self._targets
        for i, (e, t) in enumerate(pairs):
            if t > 0:
                out[i, :PREVIOUS_STEP_DIM] = np.concatenate([self.actions[e][t - 1],
                                                             self.states[e][t] - self.states[e][t - 1]])
            if e not in targets:
                targets[e] = controller_targets(self.states[e][0], self.actions[e])
            out[i, PREVIOUS_STEP_DIM:] = targets[e][t] - self.states[e][t][:TARGET_OFFSET_DIM]
        return out


def split_files(files: Sequence[os.PathLike], holdout_every: int) -> tuple[list, list]:
    """Splits a sorted file list into (train, held-out): every ``holdout_every``-th file is held out.

    ``holdout_every <= 0`` holds nothing out.
    """
    files = sorted(files)
    if holdout_every <= 0:
        return list(files), []
    held = [f for i, f in enumerate(files) if i % holdout_every == holdout_every - 1]
    train = [f for i, f in enumerate(files) if i % holdout_every != holdout_every - 1]
    return train, held


def dataset_files(folders: Sequence[os.PathLike], holdout_every: int, split: str,
                  max_episodes: int = 0) -> list:
    """Episode files of ``split`` ("train" or "heldout") across dataset folders.

    Raises:
        ValueError: an unknown split, no folders, or the held-out split with ``holdout_every`` < 1
            (which holds nothing out).
    """
    from sitcom_gym.data.episodes import list_episodes

    if split not in ("train", "heldout"):
        raise ValueError(f"split must be 'train' or 'heldout', got {split!r}.")
    if split == "heldout" and holdout_every < 1:
        raise ValueError(f"holdout_every {holdout_every} holds no episode out: the held-out split needs it >= 1.")
    if not folders:
        raise ValueError("No dataset folders given.")
    out = []
    for folder in folders:
        train, held = split_files(list_episodes(folder), holdout_every)
        chosen = train if split == "train" else held
        out.extend(chosen[:max_episodes] if max_episodes > 0 else chosen)
    return out


def load_episodes(files: Sequence[os.PathLike], image_size: int | None = None, min_steps: int = 1) -> EpisodeArrays:
    """Reads episode files into memory, checking the frame size.

    Raises:
        ValueError: no files, or an episode whose frames are not ``image_size`` square.
    """
    from sitcom_gym.data.episodes import read_episode

    if not files:
        raise ValueError("No episode files to load.")
    out = EpisodeArrays([], [], [], [], [])
    for path in files:
        ep = read_episode(path)
        h, w = ep.images.shape[1:3]
        if image_size is not None and (h, w) != (image_size, image_size):
            raise ValueError(f"Episode {path} has {h}x{w} frames; this model takes {image_size}x{image_size}.")
        if len(ep) < min_steps:
            continue
        out.images.append(ep.images)
        out.states.append(ep.states.astype(np.float32))
        out.actions.append(ep.actions.astype(np.float32))
        out.names.append(str(path))
        out.success.append(ep.success)
        out.instructions.append(ep.instruction)
    if not len(out):
        raise ValueError(f"None of the {len(files)} episodes has at least {min_steps} steps.")
    return out
