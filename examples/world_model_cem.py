"""The learned world model as a TorchRL env, planned on with TorchRL's own CEM planner.

``WorldModelEnv`` is a TorchRL ``EnvBase`` whose transitions are imagined by the shipped dynamics
model. Given a reward on imagined states it is a complete model-based env: here TorchRL's
``CEMPlanner`` plans in it, MPC-style, and the first planned action of every decision is executed
on the real WidowX task. The reward asks for a target gripper height, read from the imagined proprio
state, so no simulator is consulted while planning::

    python examples/world_model_cem.py --steps 8
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs.utils import check_env_specs
from torchrl.modules import CEMPlanner

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.world_model import WorldModelEnv, load_packaged


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8, help="real control steps, one CEM plan each")
    parser.add_argument("--lift", type=float, default=0.05, help="metres to raise the gripper above its start")
    parser.add_argument("--horizon", type=int, default=4)
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--optim-steps", type=int, default=3)
    parser.add_argument("--seed", type=int, default=90_000)
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)

    task = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64)  # the shipped model reads 64-pixel frames
    obs, _ = task.reset(seed=args.seed)
    goal_height = float(obs["state"][2]) + args.lift

    def reward_fn(pixels, state, action):  # higher when the imagined gripper is nearer the goal height
        return -(state[:, 2] - goal_height).abs()

    world = WorldModelEnv.from_gym_env(load_packaged("finetuned"), task, reward_fn=reward_fn)
    check_env_specs(world)
    planner = CEMPlanner(world, planning_horizon=args.horizon, optim_steps=args.optim_steps,
                         num_candidates=args.candidates, top_k=max(2, args.candidates // 4))
    heights = [float(obs["state"][2])]
    for _ in range(args.steps):
        action = planner(world.reset_from_observation(obs, 1))["action"][0].numpy()
        obs, _, terminated, truncated, _ = task.step(np.clip(action, task.action_space.low, task.action_space.high))
        heights.append(float(obs["state"][2]))
        if terminated or truncated:
            break
    task.close()
    print(f"gripper height: start {heights[0]:.3f} m, goal {goal_height:.3f} m, end {heights[-1]:.3f} m")
    return {"heights": heights, "goal": goal_height}


if __name__ == "__main__":
    main()
