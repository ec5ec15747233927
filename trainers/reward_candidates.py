"""Collect SITCOM candidate sets: what a reward must rank at planning time.

    python -m sitcom_gym.trainers.reward_candidates --out outputs/data/reward_candidates.npz

Runs SITCOM with EnvSim planning on training seeds: at every decision the policy proposes
``num_candidates`` first actions and each is rolled out ``horizon`` steps in the simulator.
With a world model (``--world-model``, default the shipped one) the same first actions are
also rolled out in imagination and each imagined plan is scored by replaying it in the
simulator (the oracle), so a reward can be trained on the imagined frames it will score.

Every decision stores the real observation it starts from, and per candidate its action
sequence, final frame, the proprio state of every plan step and the task reward, rendered
and imagined. The episode then executes the oracle-best rendered candidate (a random one
with probability ``explore``, so the data also covers states a weaker scorer leads to).

Each episode is written to its own file under ``<out>.parts/`` as soon as it ends; a killed
run resumes by skipping the episodes already written. The parts are merged into ``out``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np

from sitcom_gym.catalog import TASK_MODULES, check_training_seeds
from sitcom_gym.atomic import atomic_save_npz
from sitcom_gym.trainers.common import check_ranges, config_dict, parse_config, progress, seed_everything

ALL_TASKS = TASK_MODULES
# Keys of a candidate file: per decision (S, ...) and per candidate (S, n, ...).
DECISION_KEYS = ("instructions", "tasks", "seeds", "initial_images", "initial_states")
CANDIDATE_KEYS = ("frames", "rewards", "final_states", "state_trajectories", "actions", "wm_frames", "wm_rewards",
                  "wm_states", "wm_state_trajectories", "wm_actions")


@dataclasses.dataclass
class CandidateConfig:
    """Record planning candidate sets (rendered and imagined final states + oracle rewards)."""

    RENAMED: ClassVar[dict[str, str]] = {"threads": "num_threads"}

    out: str = "outputs/data/reward_candidates.npz"
    policy: str = dataclasses.field(default="sft", metadata={"help": "proposing policy (name or checkpoint)"})
    world_model: str = dataclasses.field(default="finetuned", metadata={
        "help": "world model (name or checkpoint) for imagined candidates; empty: rendered only"})
    tasks: tuple[str, ...] = ALL_TASKS
    episodes_per_task: int = 6
    first_seed: int = dataclasses.field(default=50_000, metadata={"help": "first seed (training seeds: all < 90000)"})
    num_candidates: int = 5
    horizon: int = 10
    temperature: float = 1.0
    max_decisions: int = dataclasses.field(default=0, metadata={
        "help": "decisions per episode at most (0: the whole episode, episode length // horizon)"})
    explore: float = dataclasses.field(default=0.0, metadata={
        "help": "probability of executing a random candidate instead of the oracle's best"})
    seed: int = 0
    num_threads: int = 1

    def validate(self) -> None:
        check_training_seeds(self.first_seed, self.first_seed + self.episodes_per_task - 1,
                             f"reward_candidates --first-seed {self.first_seed} ({self.episodes_per_task} episodes)")
        check_ranges(self, at_least_one=("episodes_per_task", "num_candidates", "horizon", "num_threads"),
                     non_negative=("max_decisions",))
        if not 0 <= self.explore <= 1:
            raise ValueError(f"CandidateConfig.explore must be in [0, 1], got {self.explore}.")
        unknown = [t for t in self.tasks if t not in ALL_TASKS]
        if unknown or not self.tasks:
            raise ValueError(f"CandidateConfig.tasks must name some of {ALL_TASKS}, got {list(self.tasks)}.")


def collect_episode(cfg: CandidateConfig, env, policy, planner, wm_planner, task: str, seed: int) -> dict:
    """The candidate sets of one SITCOM-EnvSim episode (arrays stacked over its decisions)."""
    from sitcom_gym.planning.base import replicate_observation

    rows = {k: [] for k in DECISION_KEYS + CANDIDATE_KEYS}
    rng = np.random.default_rng([cfg.seed, seed])
    obs, _ = env.reset(seed=seed)
    policy.reset()
    policy.seed(seed)
    decisions = env.task.max_episode_steps // cfg.horizon
    for _ in range(min(decisions, cfg.max_decisions) if cfg.max_decisions else decisions):
        first = policy.sample(replicate_observation(obs, cfg.num_candidates), temperature=cfg.temperature)
        sim = planner.plan_first_actions(env, obs, first, policy, cfg.horizon, return_rollouts=True)
        rows["instructions"].append(obs["instruction"])
        rows["tasks"].append(task)
        rows["seeds"].append(seed)
        rows["initial_images"].append(obs["image"])
        rows["initial_states"].append(obs["state"])
        rows["frames"].append(sim.frames[:, -1])
        rows["rewards"].append(sim.scores.astype(np.float32))
        rows["final_states"].append(np.asarray(planner.reward.last.final_obs["state"], np.float32))
        rows["state_trajectories"].append(planner.reward.last.states)
        rows["actions"].append(sim.actions)
        if wm_planner is not None:
            # (a world model that reads history starts from the env's robot_feedback(): its last step)
            wm = wm_planner.plan_first_actions(env, obs, first, policy, cfg.horizon, return_rollouts=True)
            rows["wm_frames"].append(wm.frames[:, -1])
            rows["wm_rewards"].append(wm.scores.astype(np.float32))
            rows["wm_states"].append(wm.info["final_states"].astype(np.float32))
            rows["wm_state_trajectories"].append(wm_planner.reward.last.states)
            rows["wm_actions"].append(wm.actions)
        chosen = int(rng.integers(cfg.num_candidates)) if rng.random() < cfg.explore else sim.best_index
        for a in sim.actions[chosen]:
            obs, *_ = env.step(a)
    return {k: np.stack(v) if k not in ("instructions", "tasks") else np.array(v) for k, v in rows.items() if v}


def main(argv=None) -> dict:
    cfg = parse_config(CandidateConfig, argv)
    import torch

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.factory import EnvSimPlanner
    from sitcom_gym.planning.rewards import RecordingReward
    from sitcom_gym.policies.adapters import load_policy

    seed_everything(cfg.seed)
    torch.set_num_threads(cfg.num_threads)
    policy = load_policy(cfg.policy, seed=cfg.seed)
    planner = EnvSimPlanner(reward=RecordingReward("task"))
    # What an episode file depends on: a resumed run must not mix in episodes of other settings.
    unrecorded = ("out", "tasks", "episodes_per_task", "first_seed", "num_threads")
    recipe = json.dumps({k: v for k, v in config_dict(cfg).items() if k not in unrecorded}, sort_keys=True)
    parts = Path(str(cfg.out) + ".parts")
    parts.mkdir(parents=True, exist_ok=True)
    bar = progress(total=len(cfg.tasks) * cfg.episodes_per_task, desc="candidate episodes")
    files = []
    for task in cfg.tasks:
        env = WidowXEnv(task, image_size=policy.model.config.image_size)
        wm_planner = None
        for seed in range(cfg.first_seed, cfg.first_seed + cfg.episodes_per_task):
            path = parts / f"{task}_{seed}.npz"
            files.append(path)
            if path.is_file():  # written atomically: a file that exists is complete
                with np.load(path) as part:
                    made_with = str(part["config"]) if "config" in part else "unrecorded"
                if made_with != recipe:
                    raise ValueError(f"{path} was collected with other settings ({made_with}, now {recipe}); "
                                     f"use another --out.")
            else:
                if cfg.world_model and wm_planner is None:
                    from sitcom_gym.planning.factory import WorldModelPlanner
                    from sitcom_gym.planning.imagined import make_world_model_env

                    wm_planner = WorldModelPlanner(make_world_model_env(env, cfg.world_model),
                                                   reward=RecordingReward("oracle"))
                episode = collect_episode(cfg, env, policy, planner, wm_planner, task, seed)
                atomic_save_npz(path, dict(episode, config=np.array(recipe)))
            bar.update(1)
        env.close()
    bar.close()
    merged = merge_parts(files)
    atomic_save_npz(cfg.out, dict(merged, config=np.array(recipe)))
    print(f"{len(merged['rewards'])} candidate sets of {cfg.num_candidates} -> {cfg.out}", file=sys.stderr)
    return {"sets": len(merged["rewards"])}


def merge_parts(files) -> dict:
    """Concatenates episode files along the decision axis (keys every file has, but ``config``)."""
    loaded = [dict(np.load(f)) for f in files]
    keys = [k for k in loaded[0] if k != "config" and all(k in d for d in loaded)]
    return {k: np.concatenate([d[k] for d in loaded]) for k in keys}


if __name__ == "__main__":
    main()
