"""Saving and loading ``torch`` checkpoints: atomic writes, integrity checks, clear errors.

Shared by the models (VLA, dynamics, reward model) and the trainers, so a damaged or
foreign checkpoint gives the same clear error wherever it is loaded.
"""

from __future__ import annotations

import os
from pathlib import Path

from sitcom_gym.atomic import atomic_write_bytes
from sitcom_gym.integrity import verify_torch_archive


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Saves a dict of tensors/numbers with ``torch.save``, atomically."""
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(state, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | os.PathLike, expected_kind: str | None = None) -> dict:
    """Loads a checkpoint written by :func:`save_checkpoint`.

    Args:
        expected_kind: when given, the checkpoint's ``"kind"`` entry must match it.

    Raises:
        FileNotFoundError: no such file.
        ValueError: truncated/corrupted file, or a checkpoint of another kind.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No checkpoint at {path}.")
    verify_torch_archive(path)  # torch.load skips the archive's CRCs: a flipped bit would load silently
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise ValueError(f"Checkpoint {path} is truncated or corrupted ({type(err).__name__}: {err}).") from err
    if not isinstance(state, dict):
        raise ValueError(f"Checkpoint {path} does not hold a dict (got {type(state).__name__}).")
    if expected_kind is not None and state.get("kind") != expected_kind:
        raise ValueError(f"Checkpoint {path} is a {state.get('kind')!r} checkpoint, expected {expected_kind!r}.")
    return state
