"""The learned world model: dynamics models, their checkpoints, and the TorchRL env over them.

Modules: ``config`` (one config per architecture), ``dynamics`` (the shared model interface and
its step API, ``unroll``, ``load_packaged``), ``conv`` and ``patch`` (the two architectures),
``history`` (the controller history a model reads), ``checkpoints`` (format versions and their
migrations), ``env`` (``WorldModelEnv``), ``data``, ``losses``, ``metrics``, ``evaluate``.

The names below are imported on first use, so ``import sitcom_gym`` stays free of torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "WorldModelEnv": "env",
    "DynamicsModel": "dynamics",
    "build_dynamics_model": "dynamics",
    "load_packaged": "dynamics",
    "unroll": "dynamics",
    "ConvDynamicsModel": "conv",
    "PatchDynamicsModel": "patch",
    "ConvFiLMConfig": "config",
    "PatchTransformerConfig": "config",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
