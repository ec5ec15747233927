"""Data collection: success filter, tagged failures, resume after an interruption, and episodes of a
planner (SITCOM's executed plans)."""

import json

import numpy as np
import pytest

from sitcom_gym.data.episodes import list_episodes, read_episode
from sitcom_gym.trainers import collect
from sitcom_gym.trainers.common import make_config


def config(out, **kw):
    values = dict(out=str(out), tasks=["stack_green_on_yellow"], episodes_per_task=2, max_attempts_per_task=4,
                  noise=0.3, keep_failures=True, seed=7, image_size=32)
    values.update(kw)
    return make_config(collect.CollectConfig, values)


def test_collect_keeps_tagged_failures_and_filters_successes(tmp_path):
    summary = collect.collect(config(tmp_path / "all"))
    eps = [read_episode(p) for p in list_episodes(tmp_path / "all")]
    assert len(eps) == 2 and summary["stack_green_on_yellow"]["kept"] == 2
    assert all(ep.meta["success"] == ep.success and ep.meta["task"] == "stack_green_on_yellow" for ep in eps)
    assert eps[0].images.shape[1:] == (32, 32, 3)
    only_successes = collect.collect(config(tmp_path / "succ", keep_failures=False, noise=0.0))
    assert only_successes["stack_green_on_yellow"]["successes"] == 2
    assert all(read_episode(p).success for p in list_episodes(tmp_path / "succ"))


def test_interrupted_collection_resumes_to_the_same_dataset(tmp_path, monkeypatch):
    full = tmp_path / "full"
    collect.collect(config(full))

    part = tmp_path / "part"
    import sitcom_gym.data.record as record

    real_record, calls = record.record_episode, []

    def crash_on_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as if the run were stopped mid-episode
        return real_record(*args, **kwargs)

    monkeypatch.setattr(record, "record_episode", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        collect.collect(config(part))
    assert len(list_episodes(part)) == 1
    monkeypatch.setattr(record, "record_episode", real_record)
    collect.collect(config(part))

    a, b = list_episodes(full), list_episodes(part)
    assert [p.name for p in a] == [p.name for p in b]
    for pa, pb in zip(a, b):
        np.testing.assert_array_equal(read_episode(pa).images, read_episode(pb).images)
        np.testing.assert_array_equal(read_episode(pa).actions, read_episode(pb).actions)
    attempts = [json.loads(l) for l in (part / "attempts.jsonl").read_text().splitlines()]
    assert len({(r["task"], r["seed"]) for r in attempts}) == len(attempts)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="Unknown task"):
        make_config(collect.CollectConfig, {"tasks": ["fold_laundry"]})
    with pytest.raises(ValueError, match="Unknown config key"):
        make_config(collect.CollectConfig, {"episodes": 3})


class SeededReach:
    """An observation-only policy (toward a point, noisy samples) that SITCOM reseeds at every reset."""

    def __init__(self):
        self.rng = np.random.default_rng(0)

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)

    def sample(self, obs_batch, temperature=1.0):
        states = np.asarray(obs_batch["state"])
        out = np.zeros((len(states), 7), np.float32)
        out[:, :3] = np.clip(np.array([0.3, -0.1, 0.05]) - states[:, :3], -0.05, 0.05)
        out[:, 6] = 1.0
        out[:, :6] += self.rng.normal(0, 0.02 * temperature, (len(out), 6))
        return np.clip(out, -1, 1).astype(np.float32)

    def act(self, obs):
        return self.sample({k: np.asarray(v)[None] for k, v in obs.items() if k != "instruction"}, 0.0)[0]

    def reset(self):
        pass


def seeded_reach(env):
    """The ``import:`` factory of :class:`SeededReach` (the policy factory calls it with the env)."""
    return SeededReach()


def planner_config(out, **kw):
    return config(out, episodes_per_task=1, max_attempts_per_task=1, policy="import:test_collect:seeded_reach",
                  planner="envsim", num_candidates=3, horizon=4, temperature=2.0, **kw)


def test_planner_episodes_record_the_executed_plans(tmp_path):
    import gymnasium as gym

    import sitcom_gym

    collect.collect(planner_config(tmp_path / "a"))
    (path,) = list_episodes(tmp_path / "a")
    episode = read_episode(path)
    assert episode.meta["planner"] == {"backend": "envsim", "num_candidates": 3, "horizon": 4, "temperature": 2.0}
    # the recorded actions, replayed from the seed in a fresh env, give the recorded frames: every real
    # step was recorded, and the planning rollouts left the real env as it was
    env = gym.make(sitcom_gym.widowx_id("StackGreenOnYellow"), image_size=32)
    obs, _ = env.reset(seed=episode.meta["seed"])
    np.testing.assert_array_equal(obs["image"], episode.images[0])
    for t, action in enumerate(episode.actions):
        obs, reward, *_ = env.step(action)
        np.testing.assert_array_equal(obs["image"], episode.images[t + 1])
        assert np.float32(reward) == episode.rewards[t]
    assert len(episode) == env.spec.max_episode_steps
    # the candidates were sampled (temperature 2), not the greedy action at every step
    assert not np.allclose(episode.actions[0], SeededReach().act({"state": episode.states[0]}))
    # seeded at reset: a second collection gives the same episode
    collect.collect(planner_config(tmp_path / "b"))
    np.testing.assert_array_equal(read_episode(list_episodes(tmp_path / "b")[0]).actions, episode.actions)


def test_bad_planner_config_is_rejected():
    with pytest.raises(ValueError, match="planner must be .* got 'cem'"):
        make_config(collect.CollectConfig, {"planner": "cem", "policy": "sft"})
    with pytest.raises(ValueError, match="needs a learned policy .* not policy 'expert'"):
        make_config(collect.CollectConfig, {"planner": "envsim"})
    with pytest.raises(ValueError, match="world_model 'w.pt' is read by planner 'world_model' only"):
        make_config(collect.CollectConfig, {"planner": "envsim", "policy": "sft", "world_model": "w.pt"})
    with pytest.raises(ValueError, match=r"CollectConfig.horizon must be >= 1, got 0"):
        make_config(collect.CollectConfig, {"planner": "envsim", "policy": "sft", "horizon": 0})


def test_dagger_episodes_store_the_executed_actions_and_the_expert_labels(tmp_path):
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.envs.expert import StateFeedbackExpert

    collect.collect(config(tmp_path / "d", episodes_per_task=1, max_attempts_per_task=1,
                           policy="import:test_collect:seeded_reach", temperature=1.0, labeller="expert",
                           label_executed=0.5))
    (path,) = list_episodes(tmp_path / "d")
    episode = read_episode(path)
    assert episode.meta["labeller"] == "state-feedback expert" and episode.meta["label_executed"] == 0.5
    # replaying the executed actions gives the frames, and the labeller, asked in each replayed state,
    # gives the stored labels
    env = gym.make(sitcom_gym.widowx_id("StackGreenOnYellow"), image_size=32)
    env.reset(seed=episode.meta["seed"])
    labeller = StateFeedbackExpert(env)
    executed_label = 0
    for t, action in enumerate(episode.actions):
        np.testing.assert_array_equal(labeller.act(), episode.expert_actions[t])
        executed_label += np.array_equal(action, episode.expert_actions[t])
        obs, *_ = env.step(action)
        np.testing.assert_array_equal(obs["image"], episode.images[t + 1])
    # about half the steps executed the label (beta = 0.5), the others the policy's action
    assert 0.2 < executed_label / len(episode) < 0.8


def test_bad_labeller_config_is_rejected():
    with pytest.raises(ValueError, match="labeller must be '' or 'expert', got 'human'"):
        make_config(collect.CollectConfig, {"labeller": "human", "policy": "sft"})
    with pytest.raises(ValueError, match="needs a policy other than 'expert'"):
        make_config(collect.CollectConfig, {"labeller": "expert"})
    with pytest.raises(ValueError, match="and no planner"):
        make_config(collect.CollectConfig, {"labeller": "expert", "policy": "sft", "planner": "envsim"})
    with pytest.raises(ValueError, match="label_executed must be in .* got 1.5"):
        make_config(collect.CollectConfig, {"labeller": "expert", "policy": "sft", "label_executed": 1.5})
    with pytest.raises(ValueError, match="needs a labeller"):
        make_config(collect.CollectConfig, {"policy": "sft", "label_executed": 0.5})
