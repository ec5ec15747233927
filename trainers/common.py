"""Pieces every trainer shares: config (dataclass + YAML + CLI), seeding, atomic
checkpoints that resume, a JSON-lines metrics log, and progress bars.

Config and checkpoint I/O live in :mod:`sitcom_gym.config` and
:mod:`sitcom_gym.checkpoint_io` (the models use them too) and are re-exported here.

A trainer reads top to bottom (CleanRL style)::

    cfg = parse_config(MyConfig)          # defaults < --config file.yaml < --field value
    seed_everything(cfg.seed)
    state = load_checkpoint(path) if resuming else None
    ...
    save_checkpoint(path, {...})          # temp file + rename: never half-written
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path

import numpy as np

# Re-exported so a trainer imports everything it needs from one place.
from sitcom_gym.atomic import atomic_write_bytes, atomic_write_text  # noqa: F401
from sitcom_gym.checkpoint_io import load_checkpoint, save_checkpoint  # noqa: F401
from sitcom_gym.config import config_changes, config_dict, load_yaml, make_config, parse_config  # noqa: F401


# ---------------------------------------------------------------------- validation
def check_ranges(config, *, at_least_one: tuple = (), positive: tuple = (), non_negative: tuple = ()) -> None:
    """Raise a ``ValueError`` naming the first field of ``config`` out of its range.

    Args:
        config: a trainer's config dataclass; its class name prefixes the message.
        at_least_one: fields that must be >= 1 (counts, sizes, intervals).
        positive: fields that must be finite and > 0 (learning rates, scales).
        non_negative: fields that must be >= 0 (loss weights); NaN fails too.
    """
    prefix = type(config).__name__
    for name in at_least_one:
        if not getattr(config, name) >= 1:
            raise ValueError(f"{prefix}.{name} must be >= 1, got {getattr(config, name)}.")
    for name in positive:
        value = getattr(config, name)
        if not (value > 0 and np.isfinite(value)):
            raise ValueError(f"{prefix}.{name} must be > 0, got {value}.")
    for name in non_negative:
        if not getattr(config, name) >= 0:
            raise ValueError(f"{prefix}.{name} must be >= 0, got {getattr(config, name)}.")


# ---------------------------------------------------------------------- seeding
def seed_everything(seed: int, deterministic_torch: bool = True) -> None:
    """Seeds Python, NumPy and torch (when installed) for a reproducible run."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:
        return
    torch.manual_seed(seed)
    if deterministic_torch:
        torch.use_deterministic_algorithms(True, warn_only=True)


# ---------------------------------------------------------------------- optimisation
def optimizer_step(optimizer, loss, parameters, lr: float, grad_clip: float) -> None:
    """Sets ``lr`` on every parameter group, back-propagates ``loss``, clips the gradient norm of
    ``parameters`` to ``grad_clip`` and steps ``optimizer``."""
    import torch

    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
    optimizer.step()


# ---------------------------------------------------------------------- metrics and progress
class MetricsLog:
    """Append-only JSON-lines log. On resume, lines past the checkpoint's step are dropped."""

    def __init__(self, path: str | os.PathLike, resume_step: int | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume_step is None:
            self.path.write_text("")
        elif self.path.exists():
            kept = [line for line in self.path.read_text().splitlines()
                    if line.strip() and _json_or_none(line) and _json_or_none(line).get("step", 0) <= resume_step]
            atomic_write_bytes(self.path, ("\n".join(kept) + ("\n" if kept else "")).encode())

    def log(self, **values) -> None:
        with open(self.path, "a") as fh:
            fh.write(json.dumps(values, default=float) + "\n")
            fh.flush()

    def read(self) -> list[dict]:
        return [json.loads(line) for line in self.path.read_text().splitlines() if line.strip()]


def _json_or_none(line: str):
    try:
        return json.loads(line)
    except json.JSONDecodeError:
        return None  # a line cut short by a kill is dropped


def progress(iterable=None, **kwargs):
    """A tqdm progress bar (to stderr), disabled when SITCOM_NO_PROGRESS is set."""
    from tqdm.auto import tqdm

    return tqdm(iterable, disable=bool(os.environ.get("SITCOM_NO_PROGRESS")), dynamic_ncols=True, **kwargs)
