"""The README's figures that are facts of the shipped package rather than measurements of a policy:
the SITCOM envs' defaults, the control and physics rates, the VLA's size, Table 1's setting and the
simulator snapshot's cost. Each test fails when the package stops matching the README's sentence.
"""

import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym


def test_sitcom_envs_plan_five_candidates_ten_steps_ahead_by_default():
    """README example 1: ``gym.make("SITCOM-PutCarrot-v0")`` plans n=5 x l=10 with the shipped SFT VLA."""
    env = gym.make("SITCOM-PutCarrot-v0")
    try:
        assert (env.get_wrapper_attr("num_candidates"), env.get_wrapper_attr("horizon")) == (5, 10)
    finally:
        env.close()


def test_actions_are_7d_at_5_hz_over_500_hz_physics():
    """README: a 7-D end-effector delta pose and gripper command, 5 Hz control over 500 Hz physics."""
    env = gym.make(sitcom_gym.widowx_id("PutCarrotOnPlate"), image_size=64)
    try:
        env.reset(seed=90000)
        assert env.action_space.shape == (7,)
        base = env.unwrapped
        assert base.model.opt.timestep == pytest.approx(1 / 500)
        start = base.data.time
        env.step(np.zeros(7, np.float32))
        assert base.data.time - start == pytest.approx(1 / 5)
    finally:
        env.close()


def test_shipped_vla_has_1_7_million_parameters():
    """README's Results table: a 1.7 M-parameter VLA (RESULTS: 1.68 M)."""
    from sitcom_gym.policies.adapters import load_policy

    assert 1.65e6 <= load_policy("sft").num_parameters() < 1.75e6


def test_table1_config_is_the_readmes_setting():
    """README's Results: Table 1 with n=5, l=10, 24 episodes per task, on evaluation seeds, the five
    columns (base, SFT, SITCOM-EnvSim, SITCOM-World-Model, World Model with the learned reward)."""
    from sitcom_gym.catalog import WIDOWX_TASKS, seed_split
    from sitcom_gym.eval.cli import episode_specs, parse_args

    config = Path(__file__).resolve().parents[2] / "configs" / "eval_table1.yaml"
    specs = episode_specs(parse_args(["--config", str(config)]))
    assert {s.task for s in specs} == set(WIDOWX_TASKS)
    assert {"base", "sft", "sitcom-envsim", "sitcom-wm", "sitcom-wm-learned"} <= {s.method for s in specs}
    for cell in {(s.task, s.method) for s in specs}:
        seeds = sorted(s.seed for s in specs if (s.task, s.method) == cell)
        assert len(seeds) == 24 and {seed_split(s) for s in seeds} == {"evaluation"}
    from sitcom_gym.eval.methods import default_proposal_policy

    planning = [s for s in specs if s.plans]
    assert planning and all((s.num_candidates, s.horizon) == (5, 10) for s in planning)
    # README: EnvSim proposes with the DAgger VLA, the world model with the imagination-tolerant one
    assert all(s.policy == default_proposal_policy(s.method) for s in planning)
    assert {s.policy for s in planning if s.method == "sitcom-envsim"} == {"sft"}
    assert {s.policy for s in planning if s.method == "sitcom-wm"} == {"sft-imagination"}


def test_sim_state_snapshot_and_restore_take_microseconds():
    """README: ``get_sim_state()`` / ``set_sim_state(s)`` snapshot and restore the whole simulator in
    microseconds (RESULTS: 0.156% of a control step); the median pair is held under 1 ms."""
    env = gym.make(sitcom_gym.widowx_id("PutCarrotOnPlate"), image_size=64)
    try:
        env.reset(seed=90000)
        base = env.unwrapped
        times = []
        for _ in range(50):
            t0 = time.perf_counter()
            base.set_sim_state(base.get_sim_state())
            times.append(time.perf_counter() - t0)
        assert np.median(times) < 1e-3
    finally:
        env.close()
