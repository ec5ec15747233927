"""Collect SITCOM candidate sets for the reward model's ranking loss.

    python -m sitcom_gym.trainers.reward_candidates --out outputs/data/reward_candidates.npz

Runs SITCOM with EnvSim planning (the policy proposes ``num_candidates`` first actions,
rolls each out ``horizon`` steps) on training seeds, and stores every decision's final
frames with their simulator task rewards: exactly the sets a reward model must rank at
planning time. Frame regression alone learns coarse reward levels; these sets teach the
fine differences between candidates of one decision. The episode executes the best
candidate, so the decisions follow the states SITCOM visits.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from sitcom_gym.catalog import TASK_MODULES, check_training_seeds
from sitcom_gym.trainers.common import atomic_write_bytes, parse_config, progress, seed_everything

ALL_TASKS = TASK_MODULES


@dataclasses.dataclass
class CandidateConfig:
    """Record planning candidate sets (final frames + task rewards) on training seeds."""

    out: str = "outputs/data/reward_candidates.npz"
    policy: str = dataclasses.field(default="sft", metadata={"help": "proposing policy (name or checkpoint)"})
    tasks: tuple[str, ...] = ALL_TASKS
    episodes_per_task: int = 6
    first_seed: int = dataclasses.field(default=50_000, metadata={"help": "first seed (training seeds: all < 90000)"})
    num_candidates: int = 5
    horizon: int = 10
    temperature: float = 1.0
    seed: int = 0
    threads: int = 1

    def validate(self) -> None:
        for name in ("episodes_per_task", "num_candidates", "horizon"):
            if getattr(self, name) < 1:
                raise ValueError(f"CandidateConfig.{name} must be >= 1, got {getattr(self, name)}.")
        check_training_seeds(self.first_seed, self.first_seed + self.episodes_per_task - 1,
                             f"reward_candidates --first-seed {self.first_seed} ({self.episodes_per_task} episodes)")


def main(argv=None) -> dict:
    cfg = parse_config(CandidateConfig, argv)
    import io

    import torch

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.base import replicate_observation
    from sitcom_gym.planning.envsim import EnvSimPlanner
    from sitcom_gym.policies.adapters import load_policy

    seed_everything(cfg.seed)
    torch.set_num_threads(cfg.threads)
    policy = load_policy(cfg.policy, seed=cfg.seed)
    planner = EnvSimPlanner(reward="task")
    frames, rewards, instructions = [], [], []
    bar = progress(total=len(cfg.tasks) * cfg.episodes_per_task, desc="candidate sets")
    for task in cfg.tasks:
        env = WidowXEnv(task, image_size=policy.model.config.image_size)
        for episode in range(cfg.episodes_per_task):
            obs, _ = env.reset(seed=cfg.first_seed + episode)
            policy.reset()
            for _ in range(env.task.max_episode_steps // cfg.horizon):
                first = policy.sample(replicate_observation(obs, cfg.num_candidates), temperature=cfg.temperature)
                plan = planner.plan_first_actions(env, obs, first, policy, cfg.horizon, return_rollouts=True)
                frames.append(plan.frames[:, -1])
                rewards.append(plan.scores.astype(np.float32))
                instructions.append(obs["instruction"])
                for a in plan.actions[plan.best_index]:
                    obs, *_ = env.step(a)
            bar.update(1)
        env.close()
    bar.close()
    buffer = io.BytesIO()
    np.savez_compressed(buffer, frames=np.stack(frames), rewards=np.stack(rewards), instructions=np.array(instructions))
    atomic_write_bytes(cfg.out, buffer.getvalue())
    print(f"{len(frames)} candidate sets of {cfg.num_candidates} -> {cfg.out}", file=sys.stderr)
    return {"sets": len(frames)}


if __name__ == "__main__":
    main()
