"""The controller history: the target the env's controller tracks, a step's history, an observation's."""

import numpy as np
import pytest
import torch

from sitcom_gym.catalog import HISTORY_DIM, MAX_TRANSLATION
from sitcom_gym.world_model.history import advance_target, controller_targets, observation_history, previous_step


def test_controller_targets_follow_the_env_through_both_clips():
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.envs.scene import WORKSPACE_LOW

    env = WidowXEnv("put_carrot_on_plate", image_size=16)
    try:
        obs, _ = env.reset(seed=0)
        states, actions, held = [obs["state"]], [], [env.controller_target()[0]]
        # an over-limit step (the action bound clips it), then pushes until the workspace clips the target
        for action in [[0.2, 0, 0, 0, 0, 0, 1]] + [[0, 0, -0.05, 0, 0, 0, 1]] * 6 + [[0.01, -0.02, 0.03, 0, 0, 0, -1]]:
            actions.append(np.array(action, np.float32))
            obs, *_ = env.step(actions[-1])
            states.append(obs["state"])
            held.append(env.controller_target()[0])
    finally:
        env.close()
    assert np.isclose(held[-2][2], WORKSPACE_LOW[2])  # the workspace clip was reached
    np.testing.assert_allclose(controller_targets(states[0], np.stack(actions)), held, atol=1e-6)


def test_previous_step_is_the_action_the_state_change_and_the_moved_target():
    action = torch.full((2, 7), 0.5)
    before = torch.tensor([0.3, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0]).repeat(2, 1)  # inside the workspace
    after = before + 0.01
    history = previous_step(action, before, after)
    torch.testing.assert_close(history[:, :7], action)
    torch.testing.assert_close(history[:, 7:14], after - before)
    # the target starts at the end effector, moves by the clipped translation and is read from `after`
    torch.testing.assert_close(history[:, 14:], advance_target(before[:, :3], action) - after[:, :3])
    assert torch.allclose(advance_target(before[:, :3], action)[:, 0] - before[:, 0], torch.tensor(MAX_TRANSLATION))
    # a previous history carries the target's offset along
    again = previous_step(action, after, after, history)
    torch.testing.assert_close(again[:, 14:], advance_target(after[:, :3] + history[:, 14:], action) - after[:, :3])


def test_observation_history_reads_the_previous_step_and_the_target():
    obs = {"state": np.ones(7), "previous_action": np.full(7, 0.5), "previous_state": np.zeros(7)}
    np.testing.assert_allclose(observation_history(obs).numpy(), np.r_[np.full(7, 0.5), np.ones(7), np.zeros(3)])
    np.testing.assert_array_equal(observation_history({"state": np.ones(7)}).numpy(), np.zeros(HISTORY_DIM))
    # the controller's target, as an offset from the end effector, with or without a previous step
    target = {"controller_target": np.array([1.5, 0.5, 1.0])}
    np.testing.assert_allclose(observation_history({**obs, **target}).numpy()[14:], [0.5, -0.5, 0.0])
    np.testing.assert_allclose(observation_history({"state": np.ones(7), **target}).numpy(),
                               np.r_[np.zeros(14), 0.5, -0.5, 0.0])


def test_observation_history_is_validated():
    obs = {"state": np.ones(7), "previous_action": np.full(7, 0.5), "previous_state": np.zeros(7)}
    with pytest.raises(ValueError, match=r"'controller_target' must be 3 finite numbers, got \[1.0, 2.0\]"):
        observation_history({**obs, "controller_target": np.array([1.0, 2.0])})
    with pytest.raises(ValueError, match="needs both 'previous_action' and 'previous_state'; it has only "
                                         "'previous_action'"):
        observation_history({"state": np.ones(7), "previous_action": np.zeros(7)})
    with pytest.raises(ValueError, match=r"'previous_state' must be 7 finite numbers, got \[nan"):
        observation_history({**obs, "previous_state": np.full(7, np.nan)})
