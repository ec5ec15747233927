"""Constants several packages share, in one place (ground floor: imports nothing heavy).

Sections: seed splits; tasks and episode lengths; dimensions; shipped checkpoints.

Seed splits: every reset seed belongs to exactly one split:

- **training** ``[0, VALIDATION_SEED_START)``: data collection, trainers, anything a model
  or a recipe may learn from;
- **validation** ``[VALIDATION_SEED_START, EVALUATION_SEED_START)``: checks made while
  choosing recipes, settings and defaults (benchmarks default here);
- **evaluation** ``[EVALUATION_SEED_START, ...)``: the reported tables, run once per shipped
  set of checkpoints and never used to choose anything.

Collectors and trainers call :func:`check_training_seeds` with the whole range of seeds they
will touch, so no training episode can come from a validation or evaluation scene.
"""

from __future__ import annotations

import operator
from pathlib import Path

# ---------------------------------------------------------------------- seed splits
VALIDATION_SEED_START = 90_000
EVALUATION_SEED_START = 100_000
TRAINING_SEEDS = range(0, VALIDATION_SEED_START)  # [0, 90000)
VALIDATION_SEEDS = range(VALIDATION_SEED_START, EVALUATION_SEED_START)  # [90000, 100000)


def seed_split(seed: int) -> str:
    """``"training"``, ``"validation"`` or ``"evaluation"``: the split ``seed`` belongs to.

    Raises:
        ValueError: a negative or non-integer seed.
    """
    if isinstance(seed, bool):
        raise ValueError(f"A seed must be an int, got {seed!r}.")
    try:
        seed = operator.index(seed)
    except TypeError:
        raise ValueError(f"A seed must be an int, got {seed!r}.") from None
    if seed < 0:
        raise ValueError(f"Seeds are >= 0, got {seed}.")
    if seed < VALIDATION_SEED_START:
        return "training"
    return "validation" if seed < EVALUATION_SEED_START else "evaluation"


def check_training_seeds(first: int, last: int, what: str) -> None:
    """Refuses a seed range that is not entirely training seeds.

    Args:
        first: the smallest seed that will be used.
        last: the largest seed that will be used (inclusive).
        what: who uses them, for the message (e.g. ``"collect --seed 95000"``).

    Raises:
        ValueError: ``first > last``, a negative seed, or a range that reaches the
            validation (90000-99999) or evaluation (>= 100000) seeds; the message names
            the range and the split it reaches.
    """
    first, last = int(first), int(last)
    if first > last:
        raise ValueError(f"{what}: empty seed range {first}..{last}.")
    if first < 0:
        raise ValueError(f"{what}: seeds are >= 0, got {first}.")
    if last >= VALIDATION_SEED_START:
        split = seed_split(last)
        raise ValueError(
            f"{what} would use seeds {first}..{last}, which reach the {split} seeds "
            f"({VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1} validate, >= {EVALUATION_SEED_START} evaluate): "
            f"training and data collection must stay below {VALIDATION_SEED_START}.")


def check_training_episodes(seeds, what: str) -> None:
    """Refuses training data that holds an episode from a validation or evaluation seed.

    Args:
        seeds: the reset seeds of the episodes (``None`` entries, episodes without a
            recorded seed such as converted real-robot data, are allowed).
        what: the data's name, for the message.

    Raises:
        ValueError: some seed is >= 90000; the message names how many and the largest.
    """
    bad = sorted(int(s) for s in seeds if s is not None and int(s) >= VALIDATION_SEED_START)
    if bad:
        raise ValueError(
            f"{what}: {len(bad)} episode(s) come from validation/evaluation seeds (e.g. seed {bad[0]}, largest "
            f"{bad[-1]}; training data must have seeds < {VALIDATION_SEED_START}). Collect them with training "
            f"seeds or leave those files out.")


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

# SITCOM's rollout backends by name (sitcom_gym.wrapper.make_planner; trainers.collect --planner).
PLANNING_BACKENDS = ("envsim", "world_model")

# dm_control suite tasks registered as DMC-<domain>-<task>-v0 (sitcom_gym.envs.dmc.DMControlEnv; any
# other suite task: DMControlEnv(domain, task)). The suite's own time limit ends episodes (truncated).
DM_CONTROL_TASKS = (("reacher", "easy"), ("reacher", "hard"), ("cartpole", "swingup"), ("cartpole", "balance"),
                    ("cheetah", "run"), ("walker", "walk"))

# ---------------------------------------------------------------------- dimensions
ACTION_DIM = 7  # WidowX action: [dx, dy, dz, droll, dpitch, dyaw, gripper]
STATE_DIM = 7  # WidowX proprio state: [x, y, z, roll, pitch, yaw, gripper_opening]
OPENING = 6  # index of the finger opening (0 closed .. 1 open) in the proprio state
GRIPPER = 6  # index of the gripper command (negative: close) in an action
# The WidowX task env's controller: per step its target position moves by the action's translation,
# clipped to +-MAX_TRANSLATION, and stays inside the workspace (envs.base, envs.scene; the world model
# carries the target along a plan with the same clips).
MAX_TRANSLATION = 0.05  # m per control step
MAX_ROTATION = 0.25  # rad per control step
WORKSPACE_LOW = (0.12, -0.28, 0.005)  # m; objects are placed and the end effector may go inside it
WORKSPACE_HIGH = (0.48, 0.28, 0.35)
IMAGE_SIZE = 64  # camera frames of the shipped models (policies, world models, reward model)
# A world model's history input: the previous action, the proprio-state change it caused, and the
# controller's target position minus the end effector's (zeros where the target is not known).
PREVIOUS_STEP_DIM = ACTION_DIM + STATE_DIM
TARGET_OFFSET_DIM = 3
HISTORY_DIM = PREVIOUS_STEP_DIM + TARGET_OFFSET_DIM
# Keys of the real env's previous step in the observation a WorldModelEnv starts from (the world-model
# backend adds them from the env's robot_feedback(), planning.imagined.robot_start; a world model that
# reads history starts its rollouts from them). Observations the env returns never carry them.
PREVIOUS_ACTION_KEY = "previous_action"
PREVIOUS_STATE_KEY = "previous_state"
# Where the real env's controller holds the end effector now, (3,), under the same rule (robot_feedback()'s
# target_position); a world model that reads it carries it along the plan.
CONTROLLER_TARGET_KEY = "controller_target"

# ---------------------------------------------------------------------- shipped checkpoints
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
# name -> file in CHECKPOINT_DIR: the base VLA; the SFT VLA improved by DAgger ("sft"); the SFT VLA before
# DAgger, distilled on the world model's imagined frames ("sft-imagination")
SHIPPED_POLICIES = {"base": "vla_base.pt", "sft": "vla_sft.pt", "sft-imagination": "vla_sft_imagination.pt"}
# The shipped proposal policy each rollout backend plans with by default: the best for it on validation seeds
# (docs/RESULTS.md, "The proposal policy").
DEFAULT_PROPOSAL_POLICY = {"envsim": "sft", "world_model": "sft-imagination"}
SHIPPED_WORLD_MODELS = {"base": "dynamics_base.pt", "finetuned": "dynamics_finetuned.pt"}
SHIPPED_REWARD_MODEL = "reward_model.pt"  # reward="learned-frame"
SHIPPED_REWARD_RANKER = "reward_ranker.pt"  # reward="learned"


def shipped_checkpoint(file_name: str) -> Path:
    """The path of a shipped checkpoint file."""
    return CHECKPOINT_DIR / file_name
