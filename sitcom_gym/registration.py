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


# SITCOM-<name>-v0 -> WidowX task suffix: the task env wrapped in SITCOM (sitcom_gym.wrapper.make_sitcom_env).
SITCOM_TASKS = {
    "PutCarrot": "PutCarrotOnPlate",
    "PutSpoon": "PutSpoonOnTowel",
    "StackBlock": "StackGreenOnYellow",
    "PutEggplant": "PutEggplantInBasket",
}


def widowx_id(suffix: str) -> str:
    return f"WidowX-{suffix}-v0"


def register_envs() -> None:
    """Registers ``WidowX-<Task>-v0`` and ``SITCOM-<Name>-v0`` for the four tasks (idempotent)."""
    for suffix, (task, steps) in WIDOWX_TASKS.items():
        env_id = widowx_id(suffix)
        if env_id in gym.registry:
            continue
        gym.register(env_id, entry_point="sitcom_gym.envs.base:WidowXEnv", max_episode_steps=steps,
                     kwargs={"task": task})
    for name, suffix in SITCOM_TASKS.items():
        env_id = f"SITCOM-{name}-v0"
        if env_id in gym.registry:
            continue
        # The time limit lives on the inner task env (real control steps), not on SITCOM's steps.
        gym.register(env_id, entry_point="sitcom_gym.wrapper:make_sitcom_env", kwargs={"task": suffix})
