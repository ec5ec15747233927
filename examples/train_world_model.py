"""Train a world model on your own recorded episodes.

Records episodes of any policy on a WidowX task (here the scripted expert with noise, on training
seeds) in the project's HDF5 episode format, trains the convolutional world model on them with the
project's dynamics trainer, and loads the result as a ``WorldModelEnv`` ready for planning::

    python examples/train_world_model.py --episodes 20 --steps 2000    # minutes on 2 CPU cores
    python examples/train_world_model.py --episodes 2 --steps 5         # a smoke run

For a recipe of the shipped quality, see ``configs/dynamics_conv.yaml`` and ``make checkpoints``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.data.episodes import episode_path, write_episode
from sitcom_gym.data.record import record_episode
from sitcom_gym.envs.expert import ScriptedExpert


def record(folder: Path, episodes: int, first_seed: int = 0) -> list[Path]:
    """Writes ``episodes`` noisy-expert episodes of the carrot task to ``folder`` (training seeds only)."""
    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64)
    expert = ScriptedExpert(env.unwrapped, noise=0.1)  # any ``obs -> action`` works here, e.g. your policy
    paths = []
    for index in range(episodes):
        episode = record_episode(env, expert.act, seed=first_seed + index, reset=expert.reset)
        paths.append(write_episode(episode_path(folder, index), episode))
    env.close()
    return paths


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/examples/world_model")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=2000, help="training steps")
    parser.add_argument("--channels", type=int, default=32)
    args = parser.parse_args(argv)

    from sitcom_gym.trainers.dynamics import DynamicsTrainConfig, train
    from sitcom_gym.world_model import DynamicsModel, WorldModelEnv

    out = Path(args.out)
    record(out / "episodes", args.episodes)
    config = DynamicsTrainConfig(data_dirs=(str(out / "episodes"),), out_dir=str(out / "run"), steps=args.steps,
                                 holdout_every=max(2, args.episodes), perceptual_weight=0.0)
    config.conv_film.channels = args.channels
    summary = train(config)
    model = DynamicsModel.from_checkpoint(out / "run" / "model.pt")
    world = WorldModelEnv(model)
    print(f"trained {args.steps} steps on {args.episodes} episodes; model: {model.num_parameters()} parameters, "
          f"saved to {out / 'run' / 'model.pt'}")
    return {"summary": summary, "world": world}


if __name__ == "__main__":
    main()
