"""The four WidowX task envs: API conformance, determinism, sim-state snapshots, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sitcom_gym
from sitcom_gym.envs import SimState, WidowXEnv
from sitcom_gym.envs.expert import ScriptedExpert
from sitcom_gym.envs.task import task_names

IDS = [sitcom_gym.widowx_id(s) for s in sitcom_gym.WIDOWX_TASKS]
TASKS = task_names()


@pytest.fixture(scope="module")
def envs():
    made = {t: WidowXEnv(t, image_size=64) for t in TASKS}
    yield made
    for env in made.values():
        env.close()


def test_every_task_module_is_registered():
    assert sorted(task for task, _ in sitcom_gym.WIDOWX_TASKS.values()) == TASKS


@pytest.mark.parametrize("env_id", IDS)
def test_make_and_check_env(env_id):
    env = gym.make(env_id, image_size=64)
    assert env.spec.max_episode_steps == (120 if "Eggplant" in env_id else 60)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    assert obs["state"].shape == (7,) and obs["state"].dtype == np.float32
    assert env.observation_space["instruction"].contains(obs["instruction"])
    env.close()


def test_default_image_size_and_render():
    env = gym.make(IDS[0])
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (128, 128, 3)
    np.testing.assert_array_equal(env.render(), obs["image"])
    env.close()


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_episode(envs, task):
    env = envs[task]
    rng = np.random.default_rng(0)
    actions = [env.action_space.sample() for _ in range(5)]
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=123)
        frames = [obs["image"]]
        for a in actions:
            obs, *_ = env.step(a)
            frames.append(obs["image"])
        runs.append((np.stack(frames), obs["state"]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    other, _ = env.reset(seed=124)
    assert not np.array_equal(other["image"], runs[0][0][0])
    del rng


@pytest.mark.parametrize("task", TASKS)
def test_sim_state_round_trip_is_bit_exact(envs, task):
    env = envs[task]
    env.reset(seed=7)
    expert = ScriptedExpert(env)
    for _ in range(8):  # into the grasp, so contacts and counters are non-trivial
        env.step(expert.act())
    state = env.get_sim_state()
    actions = [expert.act() for _ in range(1)] + [env.action_space.sample() for _ in range(19)]
    first = []
    for a in actions:
        obs, r, *_ , info = env.step(a)
        first.append((obs["image"], obs["state"], r, info["is_grasped"]))
    after_first = env.get_sim_state()

    env.set_sim_state(state)
    assert env.get_sim_state().equals(state)
    for a, (img, st, r, grasped) in zip(actions, first):
        obs, r2, *_, info = env.step(a)
        np.testing.assert_array_equal(obs["image"], img)
        np.testing.assert_array_equal(obs["state"], st)
        assert r2 == r and info["is_grasped"] == grasped
    assert env.get_sim_state().equals(after_first)


def test_set_sim_state_rejects_foreign_state(envs):
    carrot, stack = envs["put_carrot_on_plate"], envs["stack_green_on_yellow"]
    carrot.reset(seed=0)
    stack.reset(seed=0)
    with pytest.raises(ValueError, match="cannot be restored"):
        stack.set_sim_state(carrot.get_sim_state())
    with pytest.raises(TypeError, match="SimState"):
        stack.set_sim_state(np.zeros(10))


def test_snapshot_restores_rng_and_counters(envs):
    env = envs["put_spoon_on_towel"]
    env.reset(seed=3)
    state = env.get_sim_state()
    draw = env.np_random.random()
    env.step(env.action_space.sample())
    env.set_sim_state(state)
    assert env.np_random.random() == draw
    assert env.controller_target()[2] == 1.0 and isinstance(state, SimState)


@pytest.mark.parametrize("bad, match", [
    (np.zeros(6, np.float32), "shape"),
    (np.zeros((1, 7), np.float32), "shape"),
    (np.array([0, 0, np.nan, 0, 0, 0, 1], np.float32), "NaN or inf"),
    (np.array([0, 0, 0, np.inf, 0, 0, 1]), "NaN or inf"),
    (np.array(["a"] * 7), "dtype"),
    ([None] * 7, "dtype"),
])
def test_bad_actions_raise_and_leave_physics_untouched(envs, bad, match):
    env = envs["put_carrot_on_plate"]
    env.reset(seed=0)
    before = env.get_sim_state()
    with pytest.raises(ValueError, match=match):
        env.step(bad)
    assert env.get_sim_state().equals(before)


def test_huge_actions_are_clipped(envs):
    env = envs["put_carrot_on_plate"]
    env.reset(seed=0)
    start = env.controller_target()[0]
    env.step(np.array([1e6, 0, 0, 0, 0, 0, 1], np.float32))
    assert np.isclose(env.controller_target()[0][0] - start[0], 0.05)


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="Unknown domain 'mars'"):
        WidowXEnv("put_carrot_on_plate", domain="mars")
    with pytest.raises(ValueError, match="Unknown task 'fold_laundry'"):
        WidowXEnv("fold_laundry")
    with pytest.raises(ValueError, match="image_size"):
        WidowXEnv("put_carrot_on_plate", image_size=(64, 0))
    with pytest.raises(TypeError, match="colour"):
        gym.make(IDS[0], colour="red")


def test_domains_look_different():
    sim = WidowXEnv("put_carrot_on_plate", domain="sim", image_size=64)
    bridge = WidowXEnv("put_carrot_on_plate", domain="bridge", image_size=64)
    a, _ = sim.reset(seed=5)
    b, _ = bridge.reset(seed=5)
    diff = np.abs(a["image"].astype(float) - b["image"].astype(float)).mean()
    assert diff > 20, diff  # mean absolute pixel difference out of 255
    # Bridge jitters its camera per episode; sim keeps it fixed.
    assert not np.array_equal(bridge.reset(seed=6)[0]["image"], bridge.reset(seed=7)[0]["image"])
    sim.close()
    bridge.close()


def test_terminate_on_success():
    env = WidowXEnv("stack_green_on_yellow", image_size=64, terminate_on_success=True)
    env.reset(seed=2)
    expert = ScriptedExpert(env)
    for step in range(60):
        _, _, terminated, _, info = env.step(expert.act())
        if terminated:
            break
    assert terminated and info["is_success"] and step < 59


@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_and_flags_follow(envs, task):
    env = gym.make(sitcom_gym.widowx_id(next(s for s, (t, _) in sitcom_gym.WIDOWX_TASKS.items() if t == task)),
                   image_size=64)
    successes = 0
    for seed in (11, 12):
        obs, info = env.reset(seed=seed)
        assert not info["partial_success"] and not info["is_success"]
        expert = ScriptedExpert(env)
        done, grasped_ever = False, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(expert.act(obs))
            grasped_ever |= info["is_grasped"]
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
            done = terminated or truncated
        successes += info["is_success"]
        assert info["partial_success"] == grasped_ever and info["moved_correct_obj"]
    assert successes == 2
    env.close()


@pytest.mark.parametrize("max_step", [0.0, -0.01, 0.06, float("nan")])
def test_expert_rejects_bad_max_step(max_step):
    env = WidowXEnv("put_carrot_on_plate", image_size=32)
    with pytest.raises(ValueError, match="max_step"):
        ScriptedExpert(env, max_step=max_step)
    env.close()


def test_expert_moves_at_most_max_step():
    env = WidowXEnv("put_carrot_on_plate", image_size=32)
    env.reset(seed=0)
    expert = ScriptedExpert(env, max_step=0.015)
    moves = []
    for _ in range(20):
        action = expert.act()
        moves.append(np.linalg.norm(action[:3]))
        env.step(action)
    assert 0.014 < max(moves) <= 0.015 + 1e-6
    env.close()


def test_advance_is_step_without_the_render():
    env = WidowXEnv("put_carrot_on_plate", image_size=32)
    env.reset(seed=4)
    start = env.get_sim_state()
    actions = np.random.default_rng(0).uniform(env.action_space.low, env.action_space.high, (5, 7))
    stepped = [(reward, info) for _, reward, _, _, info in map(env.step, actions)]
    after_step = env.get_sim_state()
    env.set_sim_state(start)
    renders = []
    real_render = env._render
    env._render = lambda: renders.append(1) or real_render()
    advanced = [env.advance(a) for a in actions]
    assert renders == []
    assert env.get_sim_state().equals(after_step)
    for (reward, info), (reward2, terminated, info2) in zip(stepped, advanced):
        assert reward == reward2 and not terminated and info["reward_terms"] == info2["reward_terms"]
        assert info["is_success"] == info2["is_success"] and info["is_grasped"] == info2["is_grasped"]
    env.close()
