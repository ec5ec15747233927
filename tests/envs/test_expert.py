"""The state-feedback expert (DAgger's labeller): it succeeds from a reset, it recovers from states the
demonstrations never show (a dropped object), where the history-driven expert fails, and it labels a clean
demonstration's states as the demonstrator acted."""

import numpy as np
import pytest

from sitcom_gym.envs.base import WidowXEnv
from sitcom_gym.envs.expert import PHASES, ScriptedExpert, StateFeedbackExpert
from sitcom_gym.envs.task import task_names


def run(env, act, steps: int) -> dict:
    info = {}
    for _ in range(steps):
        _, _, _, _, info = env.step(act())
    return info


@pytest.mark.parametrize("task", task_names())
def test_state_feedback_expert_succeeds_from_reset(task):
    env = WidowXEnv(task, image_size=32)
    env.reset(seed=40)
    info = run(env, StateFeedbackExpert(env).act, env.task.max_episode_steps)
    assert info["is_success"]


def drop_after_lift(env, seed: int) -> None:
    """The scripted expert until it carries the source, then the gripper opens: the source falls."""
    env.reset(seed=seed)
    expert = ScriptedExpert(env)
    while PHASES[expert.phase] != "carry":
        env.step(expert.act())
    for _ in range(4):
        env.step(np.array([0, 0, 0, 0, 0, 0, 1.0], np.float32))
    assert not env.measurements()[0].is_grasped


@pytest.mark.parametrize("task", ["put_carrot_on_plate", "stack_green_on_yellow"])
def test_state_feedback_expert_recovers_a_dropped_object(task):
    env = WidowXEnv(task, image_size=32)
    drop_after_lift(env, seed=41)
    assert run(env, StateFeedbackExpert(env).act, 60)["is_success"]
    # the history-driven expert, in the phase it had reached, carries nothing to the target
    drop_after_lift(env, seed=41)
    stale = ScriptedExpert(env)
    stale.phase = PHASES.index("carry")
    assert not run(env, stale.act, 60)["is_success"]


def test_state_feedback_labels_follow_the_demonstrator():
    env = WidowXEnv("put_spoon_on_towel", image_size=32)
    env.reset(seed=42)
    demonstrator, labeller = ScriptedExpert(env), StateFeedbackExpert(env)
    same, steps = 0, 0
    for _ in range(env.task.max_episode_steps):
        label = labeller.act()
        action = demonstrator.act()
        same += np.allclose(label[:3], action[:3], atol=1e-3) and label[6] == action[6]
        steps += 1
        env.step(action)
    # they differ only on the steps where the demonstrator's timers or arrival tests lag the state
    assert same / steps > 0.85
