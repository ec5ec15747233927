"""Determinism: the same seed and config give the same episode, planning choices and evaluation table.

Serial vs. Ray equality of an evaluation sweep is tests/eval/test_ray.py; here the serial
sweep is repeated, and planning in worker processes is compared with in-process planning.
"""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.data.record import record_episode
from sitcom_gym.envs.expert import ScriptedExpert

from benchmarks import fault_injection
from benchmarks import no_disturbance as bench


@pytest.mark.parametrize("env_id", ["WidowX-PutSpoonOnTowel-v0", "WidowX-StackGreenOnYellow-v0"])
def test_same_seed_same_episode_on_fresh_envs(env_id):
    episodes = []
    for _ in range(2):
        env = gym.make(env_id, image_size=32, max_episode_steps=25)
        expert = ScriptedExpert(env, noise=0.3, seed=9)
        episodes.append(record_episode(env, expert.act, seed=41, reset=expert.reset))
        env.close()
    a, b = episodes
    for name in ("images", "states", "actions", "rewards"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert all(np.array_equal(a.flags[k], b.flags[k]) for k in a.flags)
    assert a.meta == b.meta
    other = gym.make(env_id, image_size=32, max_episode_steps=25)
    c = record_episode(other, ScriptedExpert(other, noise=0.3, seed=9).act, seed=42)
    assert not np.array_equal(a.images[0], c.images[0])  # the seed matters: equality is not trivial


def _planning_trace(workers: int, steps: int = 3):
    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    policy = bench.NoisyReach([0.3, -0.05, 0.05], seed=0)
    wrapped = sitcom_gym.SITCOM(env, policy, num_candidates=4, horizon=3, execute=2, workers=workers)
    obs, _ = wrapped.reset(seed=17)
    trace = []
    for _ in range(steps):
        obs, reward, _, _, info = wrapped.step()
        out = info["sitcom"]
        trace.append((out["chosen_index"], out["candidate_actions"], out["candidate_scores"], obs["image"], reward))
    wrapped.close()
    return trace


def _assert_same(t1, t2):
    for (i1, a1, s1, o1, r1), (i2, a2, s2, o2, r2) in zip(t1, t2):
        assert i1 == i2 and r1 == r2
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(s1, s2)
        np.testing.assert_array_equal(o1, o2)


def test_same_seed_same_planning_choices_in_process_and_in_workers():
    first = _planning_trace(workers=0)
    _assert_same(first, _planning_trace(workers=0))
    _assert_same(first, _planning_trace(workers=2))
    assert len({float(s) for _, _, scores, _, _ in first for s in scores}) > 1  # candidates really differ


def test_same_config_same_evaluation_table(tmp_path):
    from sitcom_gym.eval import cli

    argv = ["--tasks", "PutCarrotOnPlate", "--methods", "random,sitcom-envsim", "--policy", "random",
            "--num-candidates", "2", "--horizon", "2", "--episodes", "1", "--image-size", "32", "--videos", "0",
            "--plots", "false", "--torch-threads", "1"]
    runs = [cli.run(cli.parse_args([*argv, "--out", str(tmp_path / f"run{i}")])) for i in range(2)]

    def comparable(run):
        return sorted((bench_strip(r) for r in run["results"]), key=lambda r: str(r["spec"]))

    assert comparable(runs[0]) == comparable(runs[1])
    assert [bench_strip(r) for r in runs[0]["rows"]] == [bench_strip(r) for r in runs[1]["rows"]]
    # not equal because constant: the two methods act differently, and another seed acts otherwise
    assert len({r["actions_sha1"] for r in runs[0]["results"]}) == 2
    (other_seed,) = cli.run(cli.parse_args([*argv, "--methods", "random", "--seed", "100001", "--out",
                                            str(tmp_path / "other_seed")]))["results"]
    (random_run,) = [r for r in runs[0]["results"] if r["spec"]["method"] == "random"]
    assert other_seed["spec"]["seed"] == 100001 and other_seed["actions_sha1"] != random_run["actions_sha1"]


def bench_strip(record):
    """A result or table row without wall-clock timings and output folders."""
    return fault_injection._strip(
        {k: v for k, v in record.items() if k not in ("timing", "videos")})
