"""Device and numeric-precision names, resolved with errors that say what is available.

A device name is ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"mps"``. ``"auto"`` picks
CUDA when it is available, else MPS, else the CPU; any other name that this machine cannot
serve is an error (nothing falls back silently). A precision is ``"fp32"`` (the default: plain
float32) or ``"bf16"`` (``torch.autocast`` to bfloat16 around the forward pass and the loss).

torch loads only when a name is resolved, so ``import sitcom_gym`` stays cheap.
"""

from __future__ import annotations

import contextlib
import re

DEVICE_NAMES = ("auto", "cpu", "cuda", "cuda:N", "mps")
PRECISIONS = ("fp32", "bf16")
_DEVICE_PATTERN = re.compile(r"auto|cpu|mps|cuda(:\d+)?")


def check_device_name(name: str) -> None:
    """Raises ``ValueError`` unless ``name`` is a device name (the spelling only, not availability)."""
    if not isinstance(name, str) or not _DEVICE_PATTERN.fullmatch(name):
        raise ValueError(f"Unknown device {name!r}; choose one of {', '.join(DEVICE_NAMES)}.")


def check_precision_name(precision: str) -> None:
    """Raises ``ValueError`` unless ``precision`` is one of :data:`PRECISIONS`."""
    if precision not in PRECISIONS:
        raise ValueError(f"Unknown precision {precision!r}; choose one of {', '.join(PRECISIONS)}.")


def available_devices() -> list[str]:
    """The devices this machine can run on: ``"cpu"``, then each ``"cuda:N"``, then ``"mps"``."""
    import torch

    names = ["cpu"] + [f"cuda:{i}" for i in range(torch.cuda.device_count() if torch.cuda.is_available() else 0)]
    if torch.backends.mps.is_available():
        names.append("mps")
    return names


def resolve_device(name: str = "auto"):
    """The ``torch.device`` that ``name`` stands for on this machine.

    Args:
        name: ``"auto"`` (CUDA, else MPS, else CPU), ``"cpu"``, ``"cuda"`` (the current CUDA
            device), ``"cuda:N"`` or ``"mps"``.

    Raises:
        ValueError: an unknown name, or a device this machine does not have (the message names
            the device asked for and the available ones).
    """
    import torch

    check_device_name(name)
    available = available_devices()
    if name == "auto":
        if len(available) > 1 and available[1].startswith("cuda"):
            return torch.device("cuda", torch.cuda.current_device())
        return torch.device("mps" if "mps" in available else "cpu")
    if name == "cuda":
        if not any(d.startswith("cuda") for d in available):
            raise ValueError(f"Device 'cuda' is not available on this machine; available: {', '.join(available)}.")
        return torch.device("cuda", torch.cuda.current_device())
    if name not in available:
        raise ValueError(f"Device {name!r} is not available on this machine; available: {', '.join(available)}.")
    return torch.device(name)


def check_precision(precision: str, device) -> None:
    """Raises ``ValueError`` unless ``precision`` can be used on ``device`` (a ``torch.device``).

    bf16 needs autocast on the device type, and on CUDA a GPU with bfloat16 support.
    """
    import torch

    check_precision_name(precision)
    if precision == "fp32":
        return
    if not torch.amp.is_autocast_available(device.type):
        raise ValueError(f"Precision {precision!r} needs torch.autocast, which device {str(device)!r} does not "
                         f"support; use precision 'fp32'.")
    if device.type == "cuda" and not torch.cuda.is_bf16_supported():
        raise ValueError(f"Precision 'bf16' is not supported by {torch.cuda.get_device_name(device)} "
                         f"({str(device)!r}); use precision 'fp32'.")


def autocast(device, precision: str):
    """A context for the forward pass and the loss: ``torch.autocast`` to bfloat16 for ``"bf16"``,
    nothing at all for ``"fp32"`` (so fp32 runs are exactly what they were without it).

    Raises:
        ValueError: see :func:`check_precision`.
    """
    check_precision(precision, device)
    if precision == "fp32":
        return contextlib.nullcontext()
    import torch

    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
