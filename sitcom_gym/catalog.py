"""Constants several packages share, in one place (ground floor: imports nothing heavy).

Sections: tasks and episode lengths; dimensions; shipped checkpoints. (Seed splits live here
too once merged from the seed-hygiene work; they are not defined in this section.)
"""

from __future__ import annotations

from pathlib import Path

# ---------------------------------------------------------------------- tasks and episode lengths
# WidowX task module (envs/tasks/<module>.py) -> SimplerEnv episode length in control steps (5 Hz).
EPISODE_STEPS = {
    "put_carrot_on_plate": 60,
    "put_spoon_on_towel": 60,
    "stack_green_on_yellow": 60,
    "put_eggplant_in_basket": 120,
}
TASK_MODULES = tuple(EPISODE_STEPS)

# Gymnasium id suffix (WidowX-<suffix>-v0) -> (task module, episode length).
WIDOWX_TASKS = {
    "PutCarrotOnPlate": ("put_carrot_on_plate", EPISODE_STEPS["put_carrot_on_plate"]),
    "PutSpoonOnTowel": ("put_spoon_on_towel", EPISODE_STEPS["put_spoon_on_towel"]),
    "StackGreenOnYellow": ("stack_green_on_yellow", EPISODE_STEPS["stack_green_on_yellow"]),
    "PutEggplantInBasket": ("put_eggplant_in_basket", EPISODE_STEPS["put_eggplant_in_basket"]),
}

# SITCOM-<name>-v0 -> WidowX task suffix: the task env wrapped in SITCOM (sitcom_gym.wrapper.make_sitcom_env).
SITCOM_TASKS = {
    "PutCarrot": "PutCarrotOnPlate",
    "PutSpoon": "PutSpoonOnTowel",
    "StackBlock": "StackGreenOnYellow",
    "PutEggplant": "PutEggplantInBasket",
}

# dm_control suite tasks registered as DMC-<domain>-<task>-v0 (sitcom_gym.envs.dmc.DMControlEnv; any
# other suite task: DMControlEnv(domain, task)). The suite's own time limit ends episodes (truncated).
DM_CONTROL_TASKS = (("reacher", "easy"), ("reacher", "hard"), ("cartpole", "swingup"), ("cartpole", "balance"),
                    ("cheetah", "run"), ("walker", "walk"))

# ---------------------------------------------------------------------- dimensions
ACTION_DIM = 7  # WidowX action: [dx, dy, dz, droll, dpitch, dyaw, gripper]
STATE_DIM = 7  # WidowX proprio state: [x, y, z, roll, pitch, yaw, gripper_opening]
IMAGE_SIZE = 64  # camera frames of the shipped models (policies, world models, reward model)

# ---------------------------------------------------------------------- shipped checkpoints
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
SHIPPED_POLICIES = {"base": "vla_base.pt", "sft": "vla_sft.pt"}  # name -> file in CHECKPOINT_DIR
SHIPPED_WORLD_MODELS = {"base": "dynamics_base.pt", "finetuned": "dynamics_finetuned.pt"}
SHIPPED_REWARD_MODEL = "reward_model.pt"


def shipped_checkpoint(file_name: str) -> Path:
    """The path of a shipped checkpoint file."""
    return CHECKPOINT_DIR / file_name
