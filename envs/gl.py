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


def select_backend() -> str:
    """Sets ``MUJOCO_GL`` (egl, then osmesa) when unset and returns the backend in use.

    Raises:
        RuntimeError: neither EGL nor OSMesa can be loaded and ``MUJOCO_GL`` is unset.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    for backend in ("egl", "osmesa"):
        if _loadable(backend):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
    raise RuntimeError(f"No headless OpenGL backend found for MuJoCo rendering: {HOW_TO_FIX}.")
