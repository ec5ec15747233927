"""SITCOM-* ids: made through gym.make, overridable, time limit counted in real steps."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.registration import SITCOM_TASKS

SFT = Path(sitcom_gym.__file__).parent / "checkpoints" / "vla_sft.pt"


def test_dm_control_ids():
    import warnings

    from gymnasium.utils.env_checker import check_env

    from sitcom_gym.registration import DM_CONTROL_TASKS, dm_control_id

    for domain, task in DM_CONTROL_TASKS:
        assert gym.spec(dm_control_id(domain, task)).kwargs == {"domain": domain, "task": task}
    env = gym.make("DMC-cartpole-swingup-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
    env.close()


def test_ids_are_registered():
    for name, suffix in SITCOM_TASKS.items():
        spec = gym.spec(f"SITCOM-{name}-v0")
        assert spec.entry_point == "sitcom_gym.wrapper:make_sitcom_env" and spec.kwargs["task"] == suffix
        assert spec.max_episode_steps is None  # the limit is on the inner env, in real steps


def test_make_with_overrides(policy):
    env = gym.make("SITCOM-StackBlock-v0", policy=policy, num_candidates=2, horizon=3, task_max_steps=4,
                   execute=2)
    base = env.unwrapped
    assert base.task.name == "stack_green_on_yellow" and base.image_size == (64, 64)
    sitcom = env
    while not isinstance(sitcom, sitcom_gym.SITCOM):
        sitcom = sitcom.env
    assert (sitcom.num_candidates, sitcom.horizon, sitcom.execute) == (2, 3, 2)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (64, 64, 3)
    _, _, _, truncated, info = env.step(None)
    assert not truncated and info["sitcom"]["executed_actions"].shape == (2, 7)
    _, _, _, truncated, info = env.step(None)
    assert truncated and info["sitcom"]["executed_actions"].shape == (2, 7)
    env.close()
    with pytest.raises(ValueError, match="Unknown WidowX task"):
        from sitcom_gym.wrapper import make_sitcom_env
        make_sitcom_env("PutCat", policy=policy)


@pytest.mark.skipif(not SFT.is_file(), reason="shipped SFT VLA (issue 3) not in this checkout yet")
def test_make_out_of_the_box_with_the_sft_vla():
    import warnings

    from gymnasium.utils.env_checker import check_env

    small = gym.make("SITCOM-PutCarrot-v0", num_candidates=2, horizon=2)
    with warnings.catch_warnings():  # unbounded state space, a wrapped env: warnings, not failures
        warnings.simplefilter("ignore")
        check_env(small)  # among others: two identical steps give identical infos (no wall-clock times)
    small.close()
    env = gym.make("SITCOM-PutCarrot-v0")
    obs, _ = env.reset(seed=100_000)
    obs, reward, terminated, truncated, info = env.step(None)
    out = info["sitcom"]
    assert out["candidate_actions"].shape == (5, 10, 7) and out["executed_actions"].shape == (10, 7)
    assert out["chosen_index"] == int(np.argmax(out["candidate_scores"])) and np.isfinite(reward)
    env.close()
