"""Tokenizers of the compact VLA: actions to bins (OpenVLA's scheme) and instructions to words.

Action tokens follow OpenVLA: each of the 7 action dimensions is normalised to [-1, 1]
with the 1st and 99th percentiles of the training data, clipped, and cut into 256
uniform bins. A bin decodes to its centre, so a round trip is exact to half a bin
inside the percentile range. The statistics travel with the checkpoint.
"""

from __future__ import annotations

import re

import numpy as np

from sitcom_gym.catalog import ACTION_DIM
NUM_BINS = 256
PAD, UNK = "<pad>", "<unk>"


class ActionTokenizer:
    """Maps continuous actions to integer tokens in ``[0, num_bins)`` and back.

    Args:
        low, high: per-dimension normalisation bounds (the data's 1st / 99th percentiles).
        num_bins: number of uniform bins over the normalised range [-1, 1].
    """

    def __init__(self, low, high, num_bins: int = NUM_BINS):
        low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        if low.shape != (ACTION_DIM,) or high.shape != (ACTION_DIM,):
            raise ValueError(f"Action bounds must have shape ({ACTION_DIM},), got {low.shape} and {high.shape}.")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(f"Action bounds must be finite, got low={low.tolist()} high={high.tolist()}.")
        if np.any(high < low):
            raise ValueError(f"Action bounds need high >= low, got low={low.tolist()} high={high.tolist()}.")
        if not (isinstance(num_bins, (int, np.integer)) and num_bins >= 2):
            raise ValueError(f"num_bins must be an int >= 2, got {num_bins!r}.")
        self.low, self.high, self.num_bins = low, high, int(num_bins)

    @classmethod
    def fit(cls, actions, num_bins: int = NUM_BINS, percentiles=(1.0, 99.0)) -> "ActionTokenizer":
        """Bounds from the 1st / 99th percentiles of ``actions`` (N, 7) of a training set."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.ndim != 2 or actions.shape[1] != ACTION_DIM or len(actions) == 0:
            raise ValueError(f"fit needs actions of shape (N, {ACTION_DIM}) with N > 0, got {actions.shape}.")
        if not np.all(np.isfinite(actions)):
            raise ValueError("fit got non-finite actions.")
        low, high = np.percentile(actions, percentiles, axis=0)
        return cls(low, high, num_bins)

    @property
    def bin_width(self) -> np.ndarray:
        """Width of one bin per dimension, in action units."""
        return (self.high - self.low) / self.num_bins

    def normalize(self, actions) -> np.ndarray:
        """Actions to [-1, 1] (clipped); a constant dimension maps to 0."""
        span = np.where(self.high > self.low, self.high - self.low, 1.0)
        unit = 2.0 * (np.asarray(actions, dtype=np.float64) - self.low) / span - 1.0
        return np.clip(unit, -1.0, 1.0)

    def encode(self, actions) -> np.ndarray:
        """(..., 7) actions -> (..., 7) int64 tokens."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape[-1:] != (ACTION_DIM,):
            raise ValueError(f"encode expects (..., {ACTION_DIM}) actions, got {actions.shape}.")
        unit = (self.normalize(actions) + 1.0) / 2.0
        return np.minimum((unit * self.num_bins).astype(np.int64), self.num_bins - 1)

    def decode(self, tokens) -> np.ndarray:
        """(..., 7) tokens -> (..., 7) float32 actions at the bin centres."""
        tokens = np.asarray(tokens)
        if tokens.shape[-1:] != (ACTION_DIM,):
            raise ValueError(f"decode expects (..., {ACTION_DIM}) tokens, got {tokens.shape}.")
        if tokens.size and (tokens.min() < 0 or tokens.max() >= self.num_bins):
            raise ValueError(f"Action tokens must lie in [0, {self.num_bins}), got [{tokens.min()}, {tokens.max()}].")
        unit = (tokens.astype(np.float64) + 0.5) / self.num_bins * 2.0 - 1.0
        return ((unit + 1.0) / 2.0 * (self.high - self.low) + self.low).astype(np.float32)

    def state_dict(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist(), "num_bins": self.num_bins}

    @classmethod
    def from_state_dict(cls, state: dict) -> "ActionTokenizer":
        return cls(state["low"], state["high"], state["num_bins"])


def split_words(text: str) -> list[str]:
    """Lower-case alphanumeric words of an instruction."""
    if not isinstance(text, str):
        raise TypeError(f"An instruction must be a str, got {type(text).__name__}.")
    return re.findall(r"[a-z0-9]+", text.lower())


class WordTokenizer:
    """A word-level vocabulary built from a dataset's instructions.

    Index 0 is padding, 1 is the unknown word. Instructions are cut or padded to
    ``max_length`` words.
    """

    def __init__(self, words, max_length: int = 16):
        words = list(words)
        if words[:2] != [PAD, UNK]:
            words = [PAD, UNK] + [w for w in words if w not in (PAD, UNK)]
        if len(set(words)) != len(words):
            raise ValueError("WordTokenizer vocabulary has duplicate words.")
        if not (isinstance(max_length, (int, np.integer)) and max_length >= 1):
            raise ValueError(f"max_length must be an int >= 1, got {max_length!r}.")
        self.words = words
        self.index = {w: i for i, w in enumerate(words)}
        self.max_length = int(max_length)

    @classmethod
    def build(cls, instructions, max_length: int = 16) -> "WordTokenizer":
        """Vocabulary of every word in ``instructions``, in sorted order (reproducible)."""
        vocab = sorted({w for text in instructions for w in split_words(text)})
        return cls(vocab, max_length)

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, instructions) -> np.ndarray:
        """A str or list of str -> (B, max_length) int64 word ids (0-padded)."""
        if isinstance(instructions, str):
            instructions = [instructions]
        ids = np.zeros((len(instructions), self.max_length), dtype=np.int64)
        for row, text in enumerate(instructions):
            tokens = [self.index.get(w, 1) for w in split_words(text)][: self.max_length]
            ids[row, : len(tokens)] = tokens
        return ids

    def state_dict(self) -> dict:
        return {"words": list(self.words), "max_length": self.max_length}

    @classmethod
    def from_state_dict(cls, state: dict) -> "WordTokenizer":
        return cls(state["words"], state["max_length"])
