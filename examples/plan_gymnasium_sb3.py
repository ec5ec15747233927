"""SITCOM around a Stable-Baselines3 policy on a Gymnasium MuJoCo env.

Any Gymnasium ``MujocoEnv`` (``Reacher-v5``, ``Hopper-v5``, ...) can be copied by the EnvSim
planner, and an SB3 model can propose the candidates: they are draws from its own action
distribution, and with ``greedy_candidate=True`` its deterministic action is always one of them,
so planning can only add options to what the policy would do. The rollouts are scored by the
env's own reward::

    python examples/plan_gymnasium_sb3.py                        # trains SAC briefly, then compares
    python examples/plan_gymnasium_sb3.py --model my_sac.zip     # your own trained model
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sitcom_gym


def load_or_train(env_id: str, model_path: str | None, train_steps: int, seed: int = 0):
    """The SB3 SAC model at ``model_path``, or one trained for ``train_steps`` steps on training seed ``seed``."""
    from stable_baselines3 import SAC

    if model_path:
        return SAC.load(model_path, device="cpu")
    env = gym.make(env_id)
    env.reset(seed=seed)
    model = SAC("MlpPolicy", env, seed=seed, device="cpu", learning_starts=min(1000, train_steps // 2), verbose=0)
    return model.learn(total_timesteps=train_steps)


def episode_return(env: gym.Env, seed: int, model=None) -> float:
    """Return of one episode: the model acting greedily, or (``model=None``) SITCOM planning every step."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = None if model is None else model.predict(obs, deterministic=True)[0]
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="Reacher-v5")
    parser.add_argument("--model", default=None, help="a saved SB3 SAC model (.zip); default: train one")
    parser.add_argument("--train-steps", type=int, default=5_000)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--seed", type=int, default=90_000, help="first evaluation episode's seed")
    parser.add_argument("--max-episode-steps", type=int, default=None, help="shorter episodes (default: the env's)")
    args = parser.parse_args(argv)
    make = lambda: gym.make(args.env_id, max_episode_steps=args.max_episode_steps)  # noqa: E731

    model = load_or_train(args.env_id, args.model, args.train_steps)
    planner = sitcom_gym.SITCOM(make(), model, planner="envsim", reward="env",
                                num_candidates=args.num_candidates, horizon=args.horizon, execute=1,
                                greedy_candidate=True)
    seeds = range(args.seed, args.seed + args.episodes)
    alone = [episode_return(make(), s, model) for s in seeds]
    planned = [episode_return(planner, s) for s in seeds]
    planner.close()
    print(f"{args.env_id}, {args.episodes} episodes: SAC alone {np.mean(alone):.2f}, "
          f"with SITCOM {np.mean(planned):.2f} (mean return)")
    return {"alone": alone, "sitcom": planned}


if __name__ == "__main__":
    main()
