"""A sealed WidowX env: every privileged accessor raises, naming the read; what a real robot has stays readable."""

import numpy as np
import pytest

from sitcom_gym.envs import WidowXEnv
from sitcom_gym.envs.base import PRIVILEGED_ACCESSORS, SimulatorSealedError


@pytest.fixture(scope="module")
def env():
    made = WidowXEnv("put_carrot_on_plate", image_size=32)
    yield made
    made.close()


def _use(env, name):
    """One use of a privileged accessor (attribute reads for the physics, calls for the rest)."""
    if name in ("model", "data"):
        return getattr(env, name)
    if name == "set_sim_state":
        return env.set_sim_state(None)
    if name in ("step", "advance"):
        return getattr(env, name)(np.zeros(7, np.float32))
    return getattr(env, name)()


@pytest.mark.parametrize("name", sorted(PRIVILEGED_ACCESSORS))
def test_each_privileged_accessor_raises_while_sealed_and_names_the_read(env, name):
    env.reset(seed=0)
    before = env.get_sim_state()
    with env.sealed("a test of the seal"):
        with pytest.raises(SimulatorSealedError, match=rf"^env\.{name} {PRIVILEGED_ACCESSORS[name]}, but the real env "
                                                       rf"is sealed for a test of the seal\."):
            _use(env, name)
    assert not env.is_sealed and env.get_sim_state().equals(before)
    if name != "set_sim_state":
        _use(env, name)  # unsealed again: it works
    env.set_sim_state(before)


def test_a_sealed_read_is_a_permission_error_and_the_words_name_the_privileged_state():
    assert issubclass(SimulatorSealedError, PermissionError)
    for name, words in {"get_sim_state": "sim state", "object_poses": "object poses",
                        "controller_target": "controller target", "model": "physics", "data": "physics"}.items():
        assert words in PRIVILEGED_ACCESSORS[name]


def test_what_a_real_robot_has_stays_readable_while_sealed(env):
    obs, _ = env.reset(seed=1)
    with env.sealed("world-model planning"):
        feedback = env.robot_feedback()
        np.testing.assert_array_equal(env.proprio_state(), obs["state"])
        np.testing.assert_array_equal(env.render(), obs["image"])
        assert env.action_space.shape == (7,) and env.task.instruction == obs["instruction"]
    assert feedback.last_action is None and feedback.last_action_state is None  # the episode's start
    np.testing.assert_array_equal(feedback.target_position, np.asarray(env.controller_target()[0], np.float32))


def test_robot_feedback_reports_the_last_step_and_the_commanded_target(env):
    obs, _ = env.reset(seed=2)
    action = np.array([0.2, -0.01, 0.02, 0.0, 0.0, 0.1, -1.0], np.float32)  # dx beyond the bound: clipped
    target_before = env.controller_target()[0]
    after, *_ = env.step(action)
    feedback = env.robot_feedback()
    np.testing.assert_array_equal(feedback.last_action, action)  # as sent
    np.testing.assert_array_equal(feedback.last_action_state, obs["state"])  # the state it was taken in
    assert feedback.last_action.dtype == feedback.last_action_state.dtype == feedback.target_position.dtype \
        == np.float32
    np.testing.assert_allclose(feedback.target_position, target_before + [0.05, -0.01, 0.02], atol=1e-6)
    snapshot = env.get_sim_state()
    env.step(np.zeros(7, np.float32))
    env.set_sim_state(snapshot)  # the report is part of the snapshot
    np.testing.assert_array_equal(env.robot_feedback().last_action, action)
    np.testing.assert_array_equal(env.robot_feedback().last_action_state, obs["state"])
    feedback.last_action[:] = 9  # a copy: the env's record is untouched
    assert env.robot_feedback().last_action[0] == action[0]
    env.advance(action)  # a step without its frame reports the same
    np.testing.assert_array_equal(env.robot_feedback().last_action_state, after["state"])


def test_unsealed_is_the_declared_exception_and_seals_nest(env):
    env.reset(seed=3)
    with env.sealed("outer"):
        with env.unsealed("the oracle's scoring replay"):
            state = env.get_sim_state()
            env.set_sim_state(state)
        with pytest.raises(SimulatorSealedError, match="sealed for outer"):
            env.get_sim_state()
        with env.sealed("inner"):
            with pytest.raises(SimulatorSealedError, match="sealed for inner"):
                env.object_poses()
        with pytest.raises(SimulatorSealedError, match="sealed for outer"):  # the outer seal again
            env.object_poses()
    assert not env.is_sealed


def test_an_error_inside_the_block_lifts_the_seal(env):
    env.reset(seed=4)
    with pytest.raises(RuntimeError, match="planning failed"):
        with env.sealed("world-model planning"):
            raise RuntimeError("planning failed")
    assert not env.is_sealed
    env.get_sim_state()


@pytest.mark.parametrize("reason", ["", "  ", None, 3])
def test_a_seal_needs_a_reason(env, reason):
    for block in (env.sealed, env.unsealed):
        with pytest.raises(ValueError, match="needs a reason"):
            with block(reason):
                pass
    assert not env.is_sealed


def test_robot_feedback_needs_a_reset():
    fresh = WidowXEnv("stack_green_on_yellow", image_size=32)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.robot_feedback()
    fresh.close()
