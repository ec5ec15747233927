"""sitcom-gym: make any robot policy plan before it acts (SITCOM, inference-time rollouts).

Importing the package only registers the Gymnasium ids; MuJoCo, torch and torchrl load
when an env, model or planner is built.
"""

# Picks the headless GL backend (cheap: environment variables only) before anything else
# can import PyOpenGL or MuJoCo with the wrong platform.
from .envs import gl as _gl  # noqa: F401
from .registration import WIDOWX_TASKS, register_envs, widowx_id

__version__ = "1.1.0"

register_envs()

__all__ = ["SITCOM", "WIDOWX_TASKS", "register_envs", "widowx_id", "__version__"]


def __getattr__(name):
    # Lazy: the wrapper pulls in the planners (and through them torch) only when used.
    if name == "SITCOM":
        from .wrapper import SITCOM

        return SITCOM
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
