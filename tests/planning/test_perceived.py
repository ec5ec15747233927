"""The simulator-free rewards: the perceived task reward and the shipped learned ranker."""

import dataclasses

import numpy as np
import pytest


@pytest.fixture(scope="module")
def scene():
    from sitcom_gym.envs import WidowXEnv

    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    obs, info = env.reset(seed=90_123)
    yield env, obs, info
    env.close()


def _rollouts(obs, final_states, gripper=1.0, images=None, states=None):
    from sitcom_gym.planning.base import Rollouts

    n = len(final_states)
    actions = np.zeros((n, 10, 7), np.float32)
    actions[:, :, 6] = gripper
    return Rollouts(initial_obs=obs, actions=actions, states=states, final_obs={
        "image": np.repeat(obs["image"][None], n, 0) if images is None else images,
        "state": np.asarray(final_states, np.float32), "instruction": [obs["instruction"]] * n})


def test_object_head_estimates_are_in_metres(scene):
    from sitcom_gym.planning.perceived import ObjectLocator

    _, obs, info = scene
    located = ObjectLocator.from_policy("sft").locate(obs["image"][None])[0]
    assert np.linalg.norm(located[:3] - info["source_pos"]) < 0.03
    assert np.linalg.norm(located[3:] - info["target_pos"]) < 0.03


def test_perceived_reward_follows_the_reach_term(scene):
    from sitcom_gym.planning.perceived import PerceivedReward

    _, obs, info = scene
    states = np.repeat(obs["state"][None], 3, 0)
    states[0, :3] = info["source_pos"]  # at the carrot, gripper open: not grasped
    states[1, :3] = info["source_pos"] + [0.0, 0.0, 0.10]
    states[2, :3] = info["source_pos"] + [0.0, 0.0, 0.20]
    scores = PerceivedReward().score(_rollouts(obs, states))  # no real_env: nothing but what a robot has
    gaps = np.array([0.0, 0.10, 0.20])
    # reach = -2 x gripper-source distance; the estimate's error (< 3 cm) shifts all three alike
    np.testing.assert_allclose(scores - scores[0], -2 * (gaps - gaps[0]), atol=0.06)
    assert scores[0] > scores[1] > scores[2]


def test_perceived_grasp_needs_a_closing_command_and_the_object(scene):
    from sitcom_gym.planning.perceived import PerceivedReward

    _, obs, info = scene
    states = np.repeat(obs["state"][None], 3, 0)
    states[:, :3] = info["source_pos"]
    states[:, 6] = [0.8, 0.8, 0.0]  # fingers stopped by something, twice; closed on nothing
    reward = PerceivedReward()
    closing = reward.score(_rollouts(obs, states, gripper=-1.0))
    opening = reward.score(_rollouts(obs, states, gripper=1.0))
    assert closing[0] - closing[2] > 2.0  # grasp bonus (2) + held to the end (+1) - place distance
    assert abs(opening[0] - opening[2]) < 0.05  # an open gripper is not a grasp


def test_simulator_free_rewards_reject_what_they_cannot_read(scene):
    from sitcom_gym.planning.perceived import PerceivedReward

    _, obs, _ = scene
    reward = PerceivedReward()
    rollouts = _rollouts(obs, np.repeat(obs["state"][None], 2, 0))
    with pytest.raises(ValueError, match="No task has the instruction 'pick up the mug'"):
        reward.score(dataclasses.replace(rollouts, initial_obs=dict(obs, instruction="pick up the mug")))
    with pytest.raises(ValueError, match=r"\(B, 64, 64, 3\) uint8"):
        reward.score(dataclasses.replace(rollouts, final_obs=dict(rollouts.final_obs,
                                                                  image=np.zeros((2, 32, 32, 3), np.uint8))))
    with pytest.raises(ValueError, match="NaN"):
        reward.score(dataclasses.replace(rollouts, final_obs=dict(rollouts.final_obs,
                                                                  state=np.full((2, 7), np.nan, np.float32))))
    with pytest.raises(ValueError, match="final frames and proprio states"):
        reward.score(dataclasses.replace(rollouts, final_obs={"image": rollouts.final_obs["image"]}))


@pytest.mark.parametrize("name", ["learned", "learned-mlp", "perceived", "perceived-pooled"])
def test_envsim_with_a_simulator_free_reward_leaves_the_real_env_untouched(name, carrot_env, policy):
    from sitcom_gym.planning.factory import EnvSimPlanner
    from sitcom_gym.planning.perceived import PerceivedReward
    from sitcom_gym.planning.reward_ranker import RankerReward

    # the shipped reward="learned", and the scorers the reward-agreement experiment compares it with
    reward = {"learned": RankerReward, "learned-mlp": lambda: RankerReward(scoring="mlp"), "perceived": PerceivedReward,
              "perceived-pooled": lambda: PerceivedReward(pooled=True)}[name]()
    seen = []

    class Spy:  # what the planner hands the reward, and the reward's scores
        def score(self, rollouts):
            seen.append(rollouts)
            return reward.score(rollouts)

    env = carrot_env.unwrapped
    obs, _ = carrot_env.reset(seed=90_001)
    before = env.get_sim_state()
    first = np.tile(policy.act(obs), (3, 1)) + np.linspace(-0.02, 0.02, 3)[:, None] * [1, 1, 0, 0, 0, 0, 0]
    plan = EnvSimPlanner(reward=Spy()).plan_first_actions(carrot_env, obs, first.astype(np.float32), policy, 3)
    after = env.get_sim_state()
    np.testing.assert_array_equal(before.physics, after.physics)
    assert plan.scores.shape == (3,) and np.all(np.isfinite(plan.scores))
    stripped = dataclasses.replace(seen[0], real_env=None, final_infos=None)
    np.testing.assert_array_equal(reward.score(stripped), plan.scores)  # the simulator was never read


def test_shipped_learned_reward_knows_the_four_tasks():
    from sitcom_gym.planning.perceived import task_specs
    from sitcom_gym.planning.reward_ranker import load_reward_ranker
    from sitcom_gym.planning.rewards import REWARDS, make_reward

    reward = make_reward("learned")
    assert reward.scoring == "formula" and reward.model.config.grasp_head
    assert sorted(REWARDS) == ["env", "learned", "learned-frame", "oracle", "task"]  # the shipped settings only
    assert set(reward.model.config.instructions) == set(task_specs())
    _, _, state = load_reward_ranker(reward.checkpoint)
    # trained on training seeds only, to the end of its run, on every decision of its files
    data = state["data"]
    assert data["seeds"][1] < 90_000 and state["steps"] == state["train_config"]["steps"]
    assert data["train_decisions"] + data["val_decisions"] == data["decisions"] == sum(f["used"] for f in data["files"])


def test_feature_names_match_the_feature_columns(scene):
    from sitcom_gym.planning.perceived import ObjectLocator, feature_names, perceive, perception_features
    from sitcom_gym.planning.reward_ranker import DEFAULT_RANKER, load_reward_ranker

    _, obs, _ = scene
    locator = ObjectLocator.from_policy("sft")
    states = np.repeat(obs["state"][None, None], 2, 0).repeat(11, 1)
    features = perception_features(perceive(_rollouts(obs, states[:, -1], states=states), locator))
    assert features.shape == (2, len(feature_names()))
    assert np.all(np.isfinite(features))
    model, _, _ = load_reward_ranker(DEFAULT_RANKER)
    assert tuple(model.config.features) == feature_names()  # the shipped ranker reads exactly these


def _plan(source, moves, gripper, opening, start=(0.0, 0.0, 0.05)):
    """A Perception of one plan: the end effector starts at ``source + start`` and moves by ``moves``
    (l, 3); ``gripper`` (l,) commands, ``opening`` (l + 1,) the fingers' opening along the plan."""
    from sitcom_gym.planning.perceived import Perception, task_spec

    ee = np.asarray(source) + np.asarray(start) + np.concatenate([np.zeros((1, 3)), np.cumsum(moves, 0)])
    states = np.zeros((1, len(ee), 7))
    states[0, :, :3], states[0, :, 6] = ee, opening
    return Perception(spec=task_spec("put carrot on plate"), source_0=np.asarray(source, float),
                      target_0=np.array([0.3, 0.1, 0.0]), source=np.zeros((1, 3)), target=np.zeros((1, 3)),
                      state_0=states[0, 0], state=states[:, -1], gripper_commands=np.asarray(gripper, float)[None],
                      commanded_ee=ee[-1:], sharpness=np.ones(1), states=states)


def test_track_source_carries_what_the_fingers_closed_on():
    from sitcom_gym.planning.perceived import track_source

    source = np.array([0.3, -0.1, 0.02])
    down = [[0, 0, -0.025]] * 2 + [[0, 0, 0]] * 2 + [[0, 0.04, 0.03]] * 6  # descend, close, carry 24 cm in y
    close = [1, 1, -1, -1, -1, -1, -1, -1, -1, -1]
    held = track_source(_plan(source, down, close, [1, 1, 1, 0.6] + [0.55] * 7))
    assert held.holding[0] and held.captured[0]
    np.testing.assert_allclose(held.source[0], source + [0, 0.24, 0.18], atol=1e-9)  # moved with the fingers

    missed = track_source(_plan(source, down, close, [1, 1, 1, 0.6] + [0.0] * 7))  # closed on nothing
    assert not missed.holding[0] and not missed.captured[0]
    np.testing.assert_array_equal(missed.source[0], source)

    far = track_source(_plan(source, down, close, [1, 1, 1, 0.6] + [0.55] * 7, start=(0.06, 0, 0.05)))
    assert not far.captured[0]  # closed 6 cm beside it

    # closing 2 cm beside it: the source keeps that offset from the fingers while carried
    beside = track_source(_plan(source, down, close, [1, 1, 1, 0.6] + [0.55] * 7, start=(0.02, 0, 0.05)))
    np.testing.assert_allclose(beside.source[0], source + [0, 0.24, 0.18], atol=1e-9)

    # only the state after the first "close" action is near it (the arm was still coming down)
    late = [[0, 0, -0.025], [0, 0, -0.025], [0, 0, -0.03]] + [[0, 0, 0]] + [[0, 0.04, 0.03]] * 6
    reached = track_source(_plan(source, late, [1, 1, -1] + [-1] * 7, [1, 1, 1, 1, 0.6] + [0.55] * 6,
                                 start=(0.0, 0.0, 0.10)))  # 5 cm above it when the close begins, 2 cm after
    assert reached.holding[0]

    released = track_source(_plan(source, down, close[:8] + [1, 1], [1, 1, 1, 0.6] + [0.55] * 5 + [1, 1]))
    assert released.captured[0] and not released.holding[0]
    np.testing.assert_allclose(released.source[0], [0.3, -0.1 + 0.16, 0.02], atol=1e-9)  # let go, on the table

    # let go, then closed again ~10 cm above and beside where it was dropped: not a grasp of it
    opening = [1, 1, 1, 0.6] + [0.55] * 3 + [1] + [0.55] * 3
    regrasp = track_source(_plan(source, down, close[:6] + [1, -1, -1, -1], opening))
    assert regrasp.captured[0] and not regrasp.holding[0]
    np.testing.assert_allclose(regrasp.source[0], [0.3, -0.1 + 0.08, 0.02], atol=1e-9)


def test_a_tracked_perception_needs_the_state_trajectory(scene):
    from sitcom_gym.planning.perceived import ObjectLocator, perceive, perceived_state, task_terms

    _, obs, _ = scene
    locator = ObjectLocator.from_policy("sft")
    p = perceive(_rollouts(obs, np.repeat(obs["state"][None], 2, 0)), locator)
    assert set(task_terms(p.spec, perceived_state(p))) == {"reach", "grasp", "place", "consecutive_grasp", "on_target"}
    with pytest.raises(ValueError, match="proprio state of every plan step"):
        perceived_state(p, tracked=True)
    with pytest.raises(ValueError, match=r"Rollouts.states must be finite with shape \(2, 11, 7\)"):
        perceive(_rollouts(obs, np.repeat(obs["state"][None], 2, 0), states=np.zeros((2, 10, 7))), locator)


def test_a_resting_source_is_pooled_over_the_frames_that_see_it_at_rest():
    from sitcom_gym.planning.perceived import pooled_resting_source

    p = _plan([0.3, -0.1, 0.02], np.zeros((3, 3)), [1, 1, 1], [1, 1, 1, 1])
    looks = np.array([[0.31, -0.1, 0.02], [0.29, -0.11, 0.02], [0.3, 0.0, 0.02], [0.305, -0.095, 0.03]])
    p = dataclasses.replace(p, source=looks, state=np.repeat(p.state, 4, 0))
    grasped = np.array([False, False, False, True])
    rest = pooled_resting_source(p, grasped)
    pooled = np.mean([[0.3, -0.1, 0.02], looks[0], looks[1]], 0)  # the start frame and the two close looks
    np.testing.assert_allclose(rest[[0, 1, 3]], np.repeat(pooled[None], 3, 0))
    np.testing.assert_array_equal(rest[2], looks[2])  # 10 cm away: pushed, its own frame says where
    # (the grasped candidate's look, within 2 cm too, is not a look at a resting source: not pooled)


def test_perceived_state_options(scene):
    from sitcom_gym.planning.perceived import ObjectLocator, perceive, perceived_state, task_terms

    _, obs, info = scene
    states = np.repeat(obs["state"][None, None], 3, 0).repeat(11, 1)
    states[:, 1:, :3] = info["source_pos"]
    states[:, 1:, 6] = 0.8  # fingers stopped on something
    p = perceive(_rollouts(obs, states[:, -1], gripper=-1.0, states=states), ObjectLocator.from_policy("sft"))
    assert perceived_state(p).grasped.all() and perceived_state(p, tracked=True).grasped.all()
    told = perceived_state(p, grasped=np.array([True, False, False]))  # a grasp flag from elsewhere
    assert told.grasped.tolist() == [True, False, False] and told.held.tolist() == [True, False, False]
    np.testing.assert_array_equal(told.source[0], told.ee[0])  # grasped: the source is in the fingers
    np.testing.assert_array_equal(told.source[1], p.source_0)  # not: it rests where the start frame saw it
    terms = task_terms(p.spec, told)
    assert terms["grasp"][0] == p.spec.grasp_bonus and terms["grasp"][1] == 0 and terms["reach"][1] < 0
    with pytest.raises(ValueError, match="tracked or pooled, not both"):
        perceived_state(p, tracked=True, pooled=True)
    other = states.copy()
    other[:, -1, 0] += 0.1  # a trajectory that does not end at the final states
    with pytest.raises(ValueError, match="belong to other rollouts"):
        perceive(_rollouts(obs, states[:, -1], states=other), ObjectLocator.from_policy("sft"))


def test_the_grasp_rule_knows_the_thin_spoon_and_where_the_close_began():
    from sitcom_gym.planning.perceived import perceived_state, trailing_closed

    source = np.array([0.3, -0.1, 0.02])
    # 10 cm away, two steps onto the source, then close and carry it away at once (5 cm a step)
    carry = [[-0.05, 0, 0]] * 2 + [[0, 0.04, 0.03]] * 8
    close = [1, 1, -1, -1, -1, -1, -1, -1, -1, -1]
    assert trailing_closed(np.array([close, [1] * 10, [-1] * 10, [-1] * 9 + [1]])).tolist() == [8, 0, 10, 0]
    spoon = _plan(source, carry, close, [1, 1, 1, 0.4] + [0.13] * 7, start=(0.1, 0, 0))  # the spoon stops them at ~0.13
    # only the state before the first "close" action (index 2) is within 4 cm: its neighbours are 5 cm away
    distances = np.linalg.norm(spoon.states[0, :, :3] - source, axis=1)
    assert distances[2] < 1e-9 and distances[1] > 0.04 and distances[3] > 0.04
    assert perceived_state(spoon).grasped[0]
    nothing = _plan(source, carry, close, [1, 1, 1, 0.4] + [0.02] * 7, start=(0.1, 0, 0))
    assert not perceived_state(nothing).grasped[0]
    # the final frame does not see the carried source (its estimate reads 0, 0, 0) and the fingers
    # ended 40 cm from where it rested: only the state where the close began puts them at it
    assert distances[-1] > 0.2
    assert not perceived_state(dataclasses.replace(spoon, states=None)).grasped[0]
    late = _plan(source, carry, [1, 1, 1] + [-1] * 7, [1, 1, 1, 1, 0.4] + [0.5] * 6, start=(0.1, 0, 0))
    assert not perceived_state(late).grasped[0]  # the close began one step after it passed the source
