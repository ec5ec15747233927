"""sitcom-gym: make any robot policy plan before it acts (SITCOM, inference-time rollouts).

Importing the package only registers the Gymnasium ids; MuJoCo, torch and torchrl load
when an env, model or planner is built.
"""

from .registration import WIDOWX_TASKS, register_envs, widowx_id

__version__ = "0.1.0"

register_envs()

__all__ = ["WIDOWX_TASKS", "register_envs", "widowx_id", "__version__"]
