"""Gymnasium ids of the project. String entry points only: registering imports nothing heavy."""

from __future__ import annotations

import gymnasium as gym

from .catalog import DM_CONTROL_TASKS, SITCOM_TASKS, WIDOWX_TASKS

__all__ = ["DM_CONTROL_TASKS", "SITCOM_TASKS", "WIDOWX_TASKS", "dm_control_id", "register_envs", "widowx_id"]


def dm_control_id(domain: str, task: str) -> str:
    return f"DMC-{domain}-{task}-v0"


def widowx_id(suffix: str) -> str:
    return f"WidowX-{suffix}-v0"


def register_envs() -> None:
    """Registers ``WidowX-<Task>-v0`` and ``SITCOM-<Name>-v0`` for the four tasks and ``DMC-<domain>-<task>-v0``.

    Idempotent; string entry points, so nothing heavy is imported.
    """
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
    for domain, task in DM_CONTROL_TASKS:
        env_id = dm_control_id(domain, task)
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="sitcom_gym.envs.dmc:DMControlEnv",
                         kwargs={"domain": domain, "task": task})
