"""Simulator snapshots of every kind of env: continuing from a restored snapshot is bit-identical."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.planning.snapshots import MujocoEnvSnapshots, OwnSnapshots, snapshots_for

ENV_IDS = ["WidowX-PutCarrotOnPlate-v0", "Reacher-v5", "Hopper-v5", "Ant-v5", "DMC-reacher-easy-v0",
           "DMC-cartpole-swingup-v0"]


def _make(env_id):
    return gym.make(env_id, image_size=32) if env_id.startswith("WidowX") else gym.make(env_id)


def _observations_equal(a, b):
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in ("image", "state"))
    return np.array_equal(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_continuing_from_a_restored_snapshot_is_bit_identical(env_id):
    env = _make(env_id)
    base = env.unwrapped
    snapshots = snapshots_for(base)
    rng = np.random.default_rng(0)
    space = env.action_space

    def actions(k):
        return [rng.uniform(space.low, space.high).astype(np.float32) * 0.5 for _ in range(k)]

    env.reset(seed=3)
    for a in actions(4):
        base.step(a)
    state = snapshots.get(base)
    plan = actions(5)
    reference = [base.step(a) for a in plan]
    after = snapshots.get(base)
    for _ in range(2):  # a snapshot restores any number of times, after any detour
        for a in actions(3):
            base.step(a)
        snapshots.set(base, state)
        assert snapshots.get(base).equals(state)
        replay = [base.step(a) for a in plan]
        for (o1, r1, t1, *_), (o2, r2, t2, *_) in zip(reference, replay):
            assert _observations_equal(o1, o2) and r1 == r2 and t1 == t2
        assert snapshots.get(base).equals(after)
    assert not after.equals(state)
    env.close()


def test_kinds_of_snapshot():
    widowx, reacher, dmc = (_make(i) for i in ("WidowX-PutCarrotOnPlate-v0", "Reacher-v5", "DMC-reacher-easy-v0"))
    assert type(snapshots_for(widowx)) is OwnSnapshots and type(snapshots_for(dmc)) is OwnSnapshots
    assert isinstance(snapshots_for(reacher), MujocoEnvSnapshots)
    reacher.reset(seed=0)
    state = snapshots_for(reacher).get(reacher.unwrapped)
    assert "goal" in state.attributes and state.rng is not None and "xpos" in state.derived
    # the WidowX hold: no motion, same gripper; elsewhere zeros
    held = snapshots_for(widowx).idle_actions(widowx.unwrapped, np.full((2, 7), 0.5, np.float32))
    np.testing.assert_array_equal(held, [[0, 0, 0, 0, 0, 0, 0.5]] * 2)
    assert not snapshots_for(dmc).idle_actions(dmc.unwrapped, np.ones((1, 2))).any()
    for env in (widowx, reacher, dmc):
        env.close()


def test_restoring_a_foreign_snapshot_is_refused():
    reacher, hopper = gym.make("Reacher-v5"), gym.make("Hopper-v5")
    reacher.reset(seed=0)
    hopper.reset(seed=0)
    with pytest.raises(TypeError, match="MujocoEnvState"):
        snapshots_for(hopper).set(hopper.unwrapped, snapshots_for(reacher).get(reacher.unwrapped))
    easy, swingup = gym.make("DMC-reacher-easy-v0"), gym.make("DMC-cartpole-swingup-v0")
    easy.reset(seed=0)
    swingup.reset(seed=0)
    with pytest.raises(ValueError, match="cannot be restored"):
        swingup.unwrapped.set_sim_state(easy.unwrapped.get_sim_state())


def test_an_env_without_snapshots_gets_a_clear_error():
    with pytest.raises(TypeError, match="CartPoleEnv offers none: it lacks get_sim_state/set_sim_state"):
        snapshots_for(gym.make("CartPole-v1"))

    class HalfWay(gym.Env):  # a restore without a snapshot is no snapshot
        def get_sim_state(self):
            return None

    with pytest.raises(TypeError, match="lacks set_sim_state and"):
        snapshots_for(HalfWay())


def test_dm_control_adapter():
    from sitcom_gym.envs.dmc import DMControlEnv

    env = DMControlEnv("cartpole", "swingup", task_kwargs={"time_limit": 0.1})  # 0.1 s: 10 steps
    obs, info = env.reset(seed=4)
    assert obs.shape == env.observation_space.shape and info["observation_keys"] == ("position", "velocity")
    again, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs, again)  # seeded resets repeat
    steps = [env.step(np.zeros(1, np.float32)) for _ in range(10)]
    assert [s[3] for s in steps] == [False] * 9 + [True] and not any(s[2] for s in steps)  # time limit: truncated
    with pytest.raises(ValueError, match="finite action of shape"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match="Unknown dm_control suite task 'cartpole'/'fly'.*reacher-easy"):
        DMControlEnv("cartpole", "fly")
    env.close()
