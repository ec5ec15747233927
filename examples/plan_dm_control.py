"""SITCOM around a dm_control suite task, with a plain Python function as the policy.

``sitcom_gym.envs.dmc.DMControlEnv`` (also ``gym.make("DMC-cartpole-swingup-v0")``) is a dm_control
suite task as a Gymnasium env with simulator snapshots, so the EnvSim planner can copy it. A
callable policy proposes its candidates as its action plus Gaussian noise (10% of the action
bounds times ``temperature``); the rollouts are scored by the task's own reward::

    python examples/plan_dm_control.py --steps 100
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sitcom_gym


def null_policy(action_space: gym.spaces.Box):
    """A policy that always proposes the null action: every gain comes from planning."""
    return lambda obs: np.zeros(action_space.shape, np.float32)


def episode_return(env: gym.Env, steps: int, seed: int, planned: bool) -> float:
    """Summed reward of ``steps`` real control steps (SITCOM's ``step(None)`` may execute several)."""
    env.reset(seed=seed)
    total, done, taken = 0.0, False, 0
    while not done and taken < steps:
        if planned:
            _, reward, terminated, truncated, info = env.step(None)
            taken += len(info["sitcom"]["executed_actions"])
        else:
            _, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
            taken += 1
        total += float(reward)
        done = terminated or truncated
    return total


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="DMC-cartpole-swingup-v0")
    parser.add_argument("--steps", type=int, default=200, help="real control steps per episode")
    parser.add_argument("--num-candidates", type=int, default=8)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--temperature", type=float, default=3.0, help="candidate noise: 10%% of bounds x this")
    parser.add_argument("--seed", type=int, default=90_000)
    args = parser.parse_args(argv)

    alone = episode_return(gym.make(args.env_id), args.steps, args.seed, planned=False)
    env = gym.make(args.env_id)
    planner = sitcom_gym.SITCOM(env, null_policy(env.action_space), planner="envsim", reward="env",
                                num_candidates=args.num_candidates, horizon=args.horizon,
                                temperature=args.temperature, execute=1)
    planned = episode_return(planner, args.steps, args.seed, planned=True)
    planner.close()
    print(f"{args.env_id}, {args.steps} steps: policy alone {alone:.2f}, with SITCOM {planned:.2f}")
    return {"alone": alone, "sitcom": planned}


if __name__ == "__main__":
    main()
