"""Dynamics checkpoints: their format, the migrations that upgrade old ones, and growing a model.

A checkpoint is a dict (written by ``DynamicsModel.checkpoint_state``)::

    {"kind": "sitcom_dynamics", "format_version": 1, "arch": "conv_film",
     "config": {every field of the architecture's config}, "model": state_dict, ...extras}

Format versions (:data:`MIGRATIONS` ``[v]`` upgrades version ``v`` to ``v + 1``):

* **0** (no ``format_version``; every checkpoint before 1.0, the shipped ones included): one flat
  config holding the fields of both architectures, ``arch`` missing before the conv architecture
  existed, each later option missing before it existed, and a top-level ``image_size``.
* **1**: ``arch`` at the top level and the complete config of that architecture alone.

Growing (:func:`grown_config`) is not a migration: it turns on an option a trained conv model
lacks (the painted-arm input, the background, the history, the proprio MLP), whose new weights
start where the model computes what the checkpoint computed (the proprio MLP excepted).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable

from sitcom_gym.world_model.config import ARCHITECTURES, ArchitectureConfig, ConvFiLMConfig

CHECKPOINT_KIND = "sitcom_dynamics"
CHECKPOINT_VERSION = 1


def _v0_to_v1(state: dict, name: str) -> dict:
    """The flat two-architecture config of version 0 -> the chosen architecture's config alone.

    Options 1.0 removed (never in a shipped model) load only when they are off: a patch
    transformer without the compositing mask (``composite``, before 122a6a3), a conv model with
    a flow head (``flow``) or one that pastes the painted arm (``paint_arm``).
    """
    flat = dict(state["config"])
    arch = flat.pop("arch", "patch_transformer")  # written before the conv architecture existed
    if arch not in ARCHITECTURES:
        raise ValueError(f"Checkpoint {name} has an unknown dynamics architecture {arch!r}; this code knows "
                         f"{sorted(ARCHITECTURES)}.")
    composite = flat.pop("composite", False)  # the patch transformer's mask; written before it existed: off
    if arch == "patch_transformer" and composite is not True:
        raise ValueError(f"Checkpoint {name} is a patch transformer without the compositing mask (composite "
                         f"{composite}, before 122a6a3), a model sitcom-gym 1.0 no longer builds.")
    for key, supported in {"flow": False, "paint_arm": ""}.items():  # removed options: loadable when off
        if flat.pop(key, supported) != supported:
            raise ValueError(f"Checkpoint {name} uses {key}={state['config'][key]!r}, an option sitcom-gym 1.0 "
                             f"removed (never shipped; docs/RESULTS.md has its measurements).")
    options = {"arm_input": "", "background": False, "history": False, "proprio_hidden": 0}  # off when absent
    if arch == "conv_film":
        flat = {**options, **flat}
    else:
        for key, off in options.items():  # the patch transformer never had them on
            if flat.pop(key, off) != off:
                raise ValueError(f"Checkpoint {name} is a patch transformer with the conv_film option {key} on.")
    fields = {f.name for f in dataclasses.fields(ARCHITECTURES[arch])}
    other = {f.name for cls in ARCHITECTURES.values() for f in dataclasses.fields(cls)} - fields
    unknown = sorted(set(flat) - fields - other)
    if unknown:
        raise ValueError(f"Checkpoint {name} has architecture fields this code does not know: {unknown}.")
    upgraded = {k: v for k, v in state.items() if k not in ("config", "image_size")}
    return {**upgraded, "format_version": 1, "arch": arch, "config": {k: v for k, v in flat.items() if k in fields}}


# MIGRATIONS[v] upgrades a version-v checkpoint to version v + 1: one per version after 0, in order.
MIGRATIONS: tuple[Callable[[dict, str], dict], ...] = (_v0_to_v1,)


def upgraded(state: dict, name: str = "<dict>") -> dict:
    """A dynamics checkpoint dict of any known format version, upgraded to :data:`CHECKPOINT_VERSION`.

    Raises:
        ValueError: not a dynamics checkpoint, a version this code does not know, or an old
            checkpoint that uses a removed option.
    """
    if not isinstance(state, dict) or state.get("kind") != CHECKPOINT_KIND:
        kind = state.get("kind") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"Checkpoint {name} is a {kind!r} checkpoint, expected {CHECKPOINT_KIND!r}.")
    version = state.get("format_version", 0)
    if not isinstance(version, int) or isinstance(version, bool) or not 0 <= version <= CHECKPOINT_VERSION:
        raise ValueError(f"Checkpoint {name} has dynamics format version {version!r}; this code reads versions "
                         f"0 to {CHECKPOINT_VERSION}.")
    for migrate in MIGRATIONS[version:]:
        state = migrate(state, name)
    return state


def read_checkpoint(source: str | os.PathLike | dict) -> tuple[dict, str]:
    """``(checkpoint dict at the current version, its name for messages)`` from a path or a loaded dict.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a damaged file, or one :func:`upgraded` refuses.
    """
    if isinstance(source, dict):
        return upgraded(source), "<dict>"
    from sitcom_gym.checkpoint_io import load_checkpoint

    path = Path(source)
    try:
        state = load_checkpoint(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"No dynamics checkpoint at {path}.") from None
    return upgraded(state, str(path)), str(path)


def grown_config(config: ArchitectureConfig, name: str, arm_input: str | None = None, add_background: bool = False,
                 add_history: bool = False, add_proprio: int = 0) -> tuple[ArchitectureConfig, list[str]]:
    """A checkpoint's config with the requested conv_film options turned on, and the prefixes of the
    state-dict entries that the checkpoint then lacks (its new, freshly initialised modules).

    Args:
        config: the checkpoint's config.
        name: the checkpoint, for messages.
        arm_input: a visual domain: the painted-arm input (:attr:`ConvFiLMConfig.arm_input`).
            A checkpoint that reads another domain's arm is refused; the same domain changes nothing.
        add_background, add_history: :attr:`ConvFiLMConfig.background`, :attr:`ConvFiLMConfig.history`.
        add_proprio: width of a proprio MLP (:attr:`ConvFiLMConfig.proprio_hidden`); 0 = none.

    Raises:
        ValueError: an option for a patch transformer, or a combination the config refuses.
    """
    wanted = {"arm_input": arm_input or "", "background": add_background, "history": add_history,
              "proprio_hidden": int(add_proprio)}
    if not isinstance(config, ConvFiLMConfig):
        asked = [k for k, v in wanted.items() if v]
        if asked:
            raise ValueError(f"{', '.join(asked)} {'is a conv_film option' if len(asked) == 1 else 'are conv_film options'}"
                             f"; checkpoint {name} is a {config.arch}.")
        return config, []
    if arm_input and config.arm_input and arm_input != config.arm_input:
        raise ValueError(f"Checkpoint {name} reads the arm of the {config.arm_input!r} domain; "
                         f"arm_input {arm_input!r} cannot replace it (its weights learned that arm).")
    heads = {"arm_input": ["arm_merge.", "arm_gate."], "background": ["background_stem.", "background_gate.", "background"],
             "history": ["history_in."], "proprio_hidden": ["proprio."]}
    changes, new_heads = {}, []
    for key, value in wanted.items():
        if value and not getattr(config, key):
            changes[key] = value
            new_heads += heads[key]
    config = dataclasses.replace(config, **changes)
    config.validate()
    return config, new_heads
