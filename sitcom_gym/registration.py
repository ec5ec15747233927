"""Gymnasium ids of the project. String entry points only: registering imports nothing heavy."""

from __future__ import annotations

import gymnasium as gym

# Gymnasium id suffix -> (task module in envs/tasks, SimplerEnv episode length in control steps).
WIDOWX_TASKS = {
    "PutCarrotOnPlate": ("put_carrot_on_plate", 60),
    "PutSpoonOnTowel": ("put_spoon_on_towel", 60),
    "StackGreenOnYellow": ("stack_green_on_yellow", 60),
    "PutEggplantInBasket": ("put_eggplant_in_basket", 120),
}


def widowx_id(suffix: str) -> str:
    return f"WidowX-{suffix}-v0"


def register_envs() -> None:
    """Registers ``WidowX-<Task>-v0`` for the four tasks (idempotent)."""
    for suffix, (task, steps) in WIDOWX_TASKS.items():
        env_id = widowx_id(suffix)
        if env_id in gym.registry:
            continue
        gym.register(env_id, entry_point="sitcom_gym.envs.base:WidowXEnv", max_episode_steps=steps,
                     kwargs={"task": task})
