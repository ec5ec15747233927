"""MuJoCo WidowX-250 tabletop tasks (installed as ``sitcom_gym.envs``).

Importing this package only picks a headless GL backend (see :mod:`.gl`); MuJoCo loads
with :mod:`.base`.
"""

from . import gl as _gl

_gl.select_backend(strict=False)

__all__ = ["WidowXEnv", "SimState", "is_widowx"]


def is_widowx(env) -> bool:
    """Whether ``env`` (or what it wraps) is a WidowX task, without importing MuJoCo for other envs."""
    import sys

    base = sys.modules.get(f"{__name__}.base")  # not imported yet: no WidowX env can exist
    return base is not None and isinstance(getattr(env, "unwrapped", env), base.WidowXEnv)


def __getattr__(name: str):
    if name == "WidowXEnv":
        from .base import WidowXEnv

        return WidowXEnv
    if name == "SimState":
        from .sim_state import SimState

        return SimState
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
