"""Pick a headless OpenGL backend for MuJoCo before `mujoco` is imported.

MuJoCo reads ``MUJOCO_GL`` once, at import time. When the user has not set it we
choose EGL (Mesa's software EGL works without a display), then OSMesa, by probing
for their shared libraries. Without either, rendering cannot work, and we say how
to fix it instead of letting ``mujoco.Renderer`` fail later with a cryptic error.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_LIBRARIES = {"egl": ("libEGL.so.1", "EGL"), "osmesa": ("libOSMesa.so.8", "OSMesa")}

HOW_TO_FIX = (
    "install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgl1) "
    "or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL yourself (`make sysdeps` does the former)"
)


def _loadable(backend: str) -> bool:
    soname, short = _LIBRARIES[backend]
    for name in (soname, ctypes.util.find_library(short)):
        if not name:
            continue
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def preload_triton() -> None:
    """Loads Triton's native library (if installed) before Mesa creates a GL context.

    Mesa's llvmpipe and Triton each bring their own LLVM; when Mesa's loads first,
    a later ``import triton`` (pulled in by ``torch._dynamo``, e.g. when building any
    torch optimizer) segfaults. Loaded in the other order both work. Measured with
    torch 2.14.1 and Debian's Mesa EGL.
    """
    import importlib.util

    try:
        spec = importlib.util.find_spec("triton")
    except (ImportError, ValueError):
        return
    if spec is None or spec.origin is None:
        return
    lib = os.path.join(os.path.dirname(spec.origin), "_C", "libtriton.so")
    if os.path.isfile(lib):
        try:
            ctypes.CDLL(lib)
        except OSError:
            pass


def select_backend(strict: bool = True) -> str | None:
    """Sets ``MUJOCO_GL`` (egl, then osmesa) when unset and returns the backend in use.

    Also sets ``PYOPENGL_PLATFORM`` to match: whichever library imports PyOpenGL or MuJoCo
    first (torchrl does, for instance) fixes the GL platform for the whole process, so this
    runs at ``import sitcom_gym``, before any of them.

    Args:
        strict: raise when no backend is found (else return None and fail at render time).

    Raises:
        RuntimeError: ``strict`` and neither EGL nor OSMesa can be loaded with ``MUJOCO_GL`` unset.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if not chosen:
        chosen = next((b for b in ("egl", "osmesa") if _loadable(b)), None)
        if chosen:
            os.environ["MUJOCO_GL"] = chosen
    if chosen in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    if chosen is None and strict:
        raise RuntimeError(f"No headless OpenGL backend found for MuJoCo rendering: {HOW_TO_FIX}.")
    return chosen


def rebind_mujoco() -> None:
    """Makes an already imported MuJoCo use the selected backend.

    MuJoCo binds its GL context class when it is imported; a library imported before
    sitcom_gym (torchrl imports mujoco) binds it with ``MUJOCO_GL`` unset, i.e. to GLFW,
    which cannot open a context without a display. Re-importing that one module rebinds it.
    """
    import importlib
    import sys

    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    if module is not None and getattr(module, "_MUJOCO_GL", wanted) != wanted:
        importlib.reload(module)
