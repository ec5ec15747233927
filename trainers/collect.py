"""Collect episodes of a policy on WidowX tasks into an HDF5 (robomimic layout) dataset.

Runs the scripted expert (optionally noisy) or any loadable policy on chosen tasks,
one visual domain and a deterministic seed schedule. Episodes pass SimplerEnv's
success filter (source on target at the final step); failures are dropped, or kept and
tagged (``meta["success"] = False``) for the dynamics model. With ``planner`` set, the
policy plans every decision with SITCOM (EnvSim or the world model) and the executed plans
are recorded: episodes from the states a planner visits, for a world model that plans.
Each episode is written atomically; an attempts log makes an interrupted run resume where it stopped and give
the same dataset as an uninterrupted one.

Example::

    python -m sitcom_gym.trainers.collect --out outputs/data/sim_expert --domain sim \
        --episodes-per-task 25 --seed 0
    python -m sitcom_gym.trainers.collect --out outputs/data/wm_envsim_t2 --policy sft \
        --planner envsim --temperature 2.0 --keep-failures true --seed 8600
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import PLANNING_BACKENDS, TASK_MODULES, check_training_seeds
from sitcom_gym.trainers.common import atomic_write_text, check_ranges, config_dict, parse_config, progress

ALL_TASKS = TASK_MODULES
TASK_SEED_STRIDE = 10_000  # episodes of the k-th task use seeds seed + k * TASK_SEED_STRIDE + i


@dataclasses.dataclass
class CollectConfig:
    """Collect WidowX episodes into a dataset folder."""

    out: str = "outputs/data/sim_expert"
    tasks: tuple[str, ...] = ALL_TASKS
    domain: str = "sim"
    policy: str = "expert"  # "expert", or what sitcom_gym.policies.factory.make_policy takes (name, path, import:)
    noise: float = 0.0  # expert action noise (fraction of the action bound)
    expert_max_step: float = 0.02  # expert's largest move per step (m); datasets before this field used 0.05
    temperature: float = 0.0  # a learned policy's sampling temperature (0 = greedy); with a planner, its first actions
    # "": the policy acts alone; "envsim" | "world_model": SITCOM plans each decision (the world model: oracle scoring)
    planner: str = ""
    # DAgger: "expert" labels every visited state with the state-feedback expert (stored as expert_actions;
    # actions stay the executed ones); label_executed: the chance that a step executes the label (beta)
    labeller: str = ""
    label_executed: float = 0.0
    num_candidates: int = 5  # the planner's n
    horizon: int = 10  # the planner's l (the whole chosen plan is executed)
    world_model: str = ""  # checkpoint of planner "world_model" ("": the shipped one)
    episodes_per_task: int = 25
    max_attempts_per_task: int = 100
    keep_failures: bool = False
    seed: int = 0  # episodes of task k use seeds seed + k * 10000 + i (all must be training seeds, < 90000)
    image_size: int = 64

    def validate(self):
        from sitcom_gym.envs.task import task_names

        bad = [t for t in self.tasks if t not in task_names()]
        if bad:
            raise ValueError(f"Unknown task(s) {bad}; choose from {task_names()}.")
        if self.episodes_per_task < 1 or self.max_attempts_per_task < self.episodes_per_task:
            raise ValueError(f"Need 1 <= episodes_per_task ({self.episodes_per_task}) <= max_attempts_per_task "
                             f"({self.max_attempts_per_task}).")
        if not np.isfinite(self.noise) or self.noise < 0:
            raise ValueError(f"noise must be >= 0, got {self.noise}.")
        if self.planner not in ("", *PLANNING_BACKENDS):
            raise ValueError(f"planner must be '' or one of {PLANNING_BACKENDS}, got {self.planner!r}.")
        if self.planner and self.policy == "expert":
            raise ValueError(f"planner {self.planner!r} needs a learned policy to propose, not policy 'expert'.")
        if self.labeller not in ("", "expert"):
            raise ValueError(f"labeller must be '' or 'expert', got {self.labeller!r}.")
        if self.labeller and (self.policy == "expert" or self.planner):
            raise ValueError(f"labeller {self.labeller!r} relabels a learned policy's own rollouts: it needs a policy "
                             f"other than 'expert' (got {self.policy!r}) and no planner (got {self.planner!r}).")
        if not 0.0 <= self.label_executed <= 1.0 or (self.label_executed > 0 and not self.labeller):
            raise ValueError(f"label_executed must be in [0, 1] and needs a labeller, got {self.label_executed!r} "
                             f"with labeller {self.labeller!r}.")
        if self.world_model and self.planner != "world_model":
            raise ValueError(f"world_model {self.world_model!r} is read by planner 'world_model' only, "
                             f"not planner {self.planner!r}.")
        check_ranges(self, at_least_one=("num_candidates", "horizon"))
        check_training_seeds(self.seed, self.seed + (len(self.tasks) - 1) * TASK_SEED_STRIDE
                             + self.max_attempts_per_task - 1,
                             f"collect --seed {self.seed} ({len(self.tasks)} tasks x {self.max_attempts_per_task} "
                             f"attempts)")


def episode_file(out: Path, task: str, seed: int) -> Path:
    return out / f"episode_{task}_{seed:06d}.hdf5"


def read_attempts(log: Path) -> dict[tuple[str, int], dict]:
    """(task, seed) -> attempt record; a line cut short by a kill is ignored (redone)."""
    attempts = {}
    if log.exists():
        for line in log.read_text().splitlines():
            try:
                rec = json.loads(line)
                attempts[(rec["task"], rec["seed"])] = rec
            except (json.JSONDecodeError, KeyError):
                continue
    return attempts


def make_actor(cfg: CollectConfig, env, seed: int):
    """The acting callable and its reset for one episode."""
    if cfg.policy == "expert":
        from sitcom_gym.envs.expert import ScriptedExpert

        expert = ScriptedExpert(env, noise=cfg.noise, seed=seed, max_step=cfg.expert_max_step)
        return expert.act, expert.reset
    from sitcom_gym.policies.factory import make_policy

    policy = make_policy(cfg.policy, env)
    if cfg.temperature > 0:
        from sitcom_gym.policies.protocol import stack_observations

        return (lambda obs: policy.sample(stack_observations([obs]), cfg.temperature)[0]), policy.reset
    return policy.act, policy.reset


def make_planning_env(cfg: CollectConfig, env):
    """SITCOM over an :class:`EpisodeRecorder` of ``env``: ``record_planned_episode`` runs it."""
    from sitcom_gym.data.record import EpisodeRecorder
    from sitcom_gym.wrapper import SITCOM

    return SITCOM(EpisodeRecorder(env), cfg.policy, planner=cfg.planner, num_candidates=cfg.num_candidates,
                  horizon=cfg.horizon, temperature=cfg.temperature, world_model=cfg.world_model or None)


def collect(cfg: CollectConfig) -> dict:
    """Runs the collection described by ``cfg``; returns kept/attempted counts per task."""
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.data.episodes import write_episode
    from sitcom_gym.data import record

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "collect_config.json", json.dumps(config_dict(cfg), indent=1))
    log = out / "attempts.jsonl"
    attempts = read_attempts(log)
    ids = {task: sitcom_gym.widowx_id(suffix) for suffix, (task, _) in sitcom_gym.WIDOWX_TASKS.items()}
    summary = {}
    for k, task in enumerate(cfg.tasks):
        env = gym.make(ids[task], domain=cfg.domain, image_size=cfg.image_size)
        planning_env = make_planning_env(cfg, env) if cfg.planner else None
        seeds = [cfg.seed + k * TASK_SEED_STRIDE + i for i in range(cfg.max_attempts_per_task)]
        kept = sum(1 for s in seeds if (task, s) in attempts and attempts[(task, s)]["kept"])
        bar = progress(total=cfg.episodes_per_task, initial=kept, desc=f"{task} ({cfg.domain})")
        for seed in seeds:
            if kept >= cfg.episodes_per_task:
                break
            if (task, seed) in attempts:
                continue
            meta = {"task": task, "domain": cfg.domain, "policy": cfg.policy, "noise": cfg.noise,
                    "expert_max_step": cfg.expert_max_step if cfg.policy == "expert" or cfg.labeller else None,
                    "image_size": cfg.image_size, "env_id": ids[task]}
            if planning_env is not None:
                meta["planner"] = {"backend": cfg.planner, "num_candidates": cfg.num_candidates,
                                   "horizon": cfg.horizon, "temperature": cfg.temperature}
                episode = record.record_planned_episode(planning_env, seed, meta=meta)
            elif cfg.labeller:
                from sitcom_gym.envs.expert import StateFeedbackExpert

                meta.update(labeller="state-feedback expert", label_executed=cfg.label_executed,
                            temperature=cfg.temperature)
                act, reset = make_actor(cfg, env, seed)
                episode = record.record_episode(env, act, seed, meta=meta, reset=reset,
                                                label=StateFeedbackExpert(env, max_step=cfg.expert_max_step).act,
                                                label_executed=cfg.label_executed, rng=np.random.default_rng(seed))
            else:
                act, reset = make_actor(cfg, env, seed)
                episode = record.record_episode(env, act, seed, meta=meta, reset=reset)
            keep = episode.success or cfg.keep_failures
            if keep:
                write_episode(episode_file(out, task, seed), episode)
                kept += 1
                bar.update(1)
            rec = {"task": task, "seed": seed, "success": episode.success, "kept": keep}
            with open(log, "a") as fh:  # after the episode file: a kill in between only redoes it
                fh.write(json.dumps(rec) + "\n")
            attempts[(task, seed)] = rec
        bar.close()
        (planning_env or env).close()
        tried = [r for (t, _), r in attempts.items() if t == task]
        summary[task] = {"kept": kept, "attempted": len(tried), "successes": sum(r["success"] for r in tried)}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    return summary


def main(argv=None):
    cfg = parse_config(CollectConfig, argv)
    summary = collect(cfg)
    for task, s in summary.items():
        print(f"{task:28s} kept {s['kept']:4d}  successes {s['successes']}/{s['attempted']}")


if __name__ == "__main__":
    main()
