"""MuJoCo WidowX-250 tabletop tasks (installed as ``sitcom_gym.envs``).

Importing this package chooses a headless GL backend (see :mod:`.gl`) before MuJoCo
loads, so rendering works on machines without a display.
"""

from . import gl as _gl

_gl.select_backend()

from .base import WidowXEnv  # noqa: E402
from .sim_state import SimState  # noqa: E402

__all__ = ["WidowXEnv", "SimState"]
