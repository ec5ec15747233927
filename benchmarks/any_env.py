"""SITCOM around someone else's env and policy: an SB3 policy on Reacher-v5 and on dm_control.

For each env, trains a Stable-Baselines3 policy briefly (or loads the one trained before),
then runs evaluation episodes with the policy alone (greedy) and wrapped in
``SITCOM(env, model, planner="envsim", reward="env")`` (candidates from the policy's own
action distribution, rolled out in simulator snapshots, scored by the env's own summed
reward), once as it is and once with ``greedy_candidate=True`` (the policy's deterministic
action is one of the n candidates). Prints mean episode return +- standard error, each
SITCOM arm's paired difference to the policy alone, and planning seconds per decision.

    python -m benchmarks.any_env                                  # Reacher-v5 and DMC reacher-easy
    python -m benchmarks.any_env --envs Reacher-v5 --train-steps 2000 --episodes 3

Episodes use evaluation seeds 100000 + i by default (``--seed 90000`` for validation
seeds); the SITCOM settings are fixed in advance (no choice is made on evaluation seeds).
torch's generator is seeded per episode (SB3 samples with it), so an episode is reproducible. Policies and per-env results go to ``--out`` (written
atomically; a rerun reuses trained policies and finished results with the same settings).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import EVALUATION_SEED_START as EVAL_SEED_START  # evaluation seeds: nothing is chosen on them
from sitcom_gym.catalog import seed_split
TRAIN_SEED = 0


@dataclasses.dataclass(frozen=True)
class Settings:
    """Everything a result depends on (stored with it; a result with other settings is redone)."""

    env_id: str
    algo: str
    train_steps: int
    episodes: int
    num_candidates: int
    horizon: int
    execute: int
    temperature: float
    discount: float
    first_seed: int = EVAL_SEED_START


def train_policy(env_id: str, algo: str, steps: int, path: Path):
    """An SB3 model for ``env_id``: loaded from ``path`` if trained before, else trained and saved there."""
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    import sitcom_gym  # noqa: F401  (registers the DMC ids)
    from sitcom_gym.atomic import atomic_path

    algos = {"sac": SAC, "ppo": PPO}
    if algo not in algos:
        raise ValueError(f"algo must be one of {sorted(algos)}, got {algo!r}.")
    if path.is_file():
        return algos[algo].load(path, device="cpu"), 0.0
    env = gym.make(env_id)
    env.reset(seed=TRAIN_SEED)
    kwargs = {"learning_starts": min(1000, steps // 2)} if algo == "sac" else {"n_steps": min(2048, steps)}
    model = algos[algo]("MlpPolicy", env, seed=TRAIN_SEED, device="cpu", verbose=0, **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - t0
    with atomic_path(path, suffix=".zip") as tmp:
        model.save(tmp)
    env.close()
    return model, seconds


def run_episode(env_id: str, model, seed: int, settings: Settings | None, greedy_candidate: bool = False) -> dict:
    """One episode: the model alone (``settings`` None) or wrapped in SITCOM; its return and planning time."""
    import gymnasium as gym
    import torch

    import sitcom_gym
    from sitcom_gym.planning.rewards import EnvReward

    env = gym.make(env_id)
    if settings is not None:
        env = sitcom_gym.SITCOM(env, model, planner="envsim", reward=EnvReward(settings.discount),
                                num_candidates=settings.num_candidates, horizon=settings.horizon,
                                execute=settings.execute, temperature=settings.temperature, record_timings=True,
                                greedy_candidate=greedy_candidate)
    torch.manual_seed(seed)
    obs, _ = env.reset(seed=seed)
    total, steps, planning, done = 0.0, 0, [], False
    while not done:
        if settings is None:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
        else:
            obs, reward, terminated, truncated, info = env.step(None)
            steps += len(info["sitcom"]["executed_actions"])
            planning.append(info["sitcom"]["timings"]["planning"])
        total += float(reward)
        done = terminated or truncated
    env.close()
    return {"seed": seed, "return": total, "steps": steps, "decisions": len(planning),
            "planning_s": float(np.mean(planning)) if planning else None}


def summarise(returns) -> tuple[float, float]:
    """Mean and standard error of the mean."""
    r = np.asarray(returns, float)
    return float(r.mean()), float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else float("nan")


def evaluate_env(settings: Settings, out: Path) -> dict:
    """Trains (or loads) the policy and runs both arms on the evaluation seeds; resumable per env."""
    from sitcom_gym.atomic import atomic_path

    slug = settings.env_id.replace("/", "_")
    result_file = out / f"{slug}.json"
    if result_file.is_file():
        stored = json.loads(result_file.read_text())
        if stored.get("settings") == dataclasses.asdict(settings):
            return stored
    model, train_s = train_policy(settings.env_id, settings.algo, settings.train_steps,
                                  out / f"{slug}_{settings.algo}_{settings.train_steps}.zip")
    seeds = [settings.first_seed + i for i in range(settings.episodes)]
    t0 = time.perf_counter()
    alone = [run_episode(settings.env_id, model, s, None) for s in seeds]
    t1 = time.perf_counter()
    planned = [run_episode(settings.env_id, model, s, settings) for s in seeds]
    t2 = time.perf_counter()
    greedy = [run_episode(settings.env_id, model, s, settings, greedy_candidate=True) for s in seeds]
    result = {"settings": dataclasses.asdict(settings), "train_seconds": train_s,
              "policy": alone, "sitcom": planned, "sitcom_greedy_candidate": greedy,
              "eval_seconds": {"policy": t1 - t0, "sitcom": t2 - t1, "sitcom_greedy_candidate": time.perf_counter() - t2}}
    with atomic_path(result_file) as tmp:
        tmp.write_text(json.dumps(result, indent=1))
    return result


def print_table(results: list[dict]) -> None:
    print("\n| env | SB3 policy | policy alone: return | + SITCOM (envsim, env reward): return, paired gap | "
          "+ SITCOM, greedy candidate: return, paired gap | planning s / decision | decisions / episode |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        s = r["settings"]
        alone = np.array([e["return"] for e in r["policy"]])
        cells = []
        for arm in ("sitcom", "sitcom_greedy_candidate"):
            returns = np.array([e["return"] for e in r[arm]])
            (m, e), (dm, de) = summarise(returns), summarise(returns - alone)
            cells.append(f"{m:.2f} +- {e:.2f}, {dm:+.2f} +- {de:.2f}")
        m0, e0 = summarise(alone)
        plan_s = np.mean([e["planning_s"] for e in r["sitcom"]])
        decisions = np.mean([e["decisions"] for e in r["sitcom"]])
        print(f"| {s['env_id']} | {s['algo'].upper()} {s['train_steps']} steps | {m0:.2f} +- {e0:.2f} | "
              f"{cells[0]} | {cells[1]} | {plan_s:.3f} | {decisions:.0f} |")
    first = results[0]["settings"] if results else {}
    print(f"\nn={first.get('num_candidates')}, horizon {first.get('horizon')}, execute {first.get('execute')}, "
          f"temperature {first.get('temperature')} (SB3: the policy's own sampling), discount "
          f"{first.get('discount')}; {first.get('episodes')} episodes each, seeds {first.get('first_seed')}+; "
          f"mean +- standard error.")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="Reacher-v5,DMC-reacher-easy-v0")
    parser.add_argument("--algo", default="sac", help="sac or ppo")
    parser.add_argument("--train-steps", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--execute", type=int, default=1, help="actions executed per decision before replanning")
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--discount", type=float, default=1.0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=EVAL_SEED_START,
                        help="first episode's seed (100000+: evaluation seeds, 90000-99999: validation seeds)")
    parser.add_argument("--out", default="outputs/any_env")
    args = parser.parse_args(argv)
    splits = {seed_split(args.seed), seed_split(args.seed + max(args.episodes, 1) - 1)}
    if splits - {"validation", "evaluation"} or len(splits) > 1:
        parser.error(f"--seed {args.seed} with --episodes {args.episodes} spans the {' and '.join(sorted(splits))} "
                     f"seeds; use validation (90000-99999) or evaluation (100000+) seeds, not both.")

    import torch

    torch.set_num_threads(args.threads)
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = Path(args.out)
    results = []
    for env_id in filter(None, args.envs.split(",")):
        settings = Settings(env_id, args.algo, args.train_steps, args.episodes, args.num_candidates, args.horizon,
                            args.execute, args.temperature, args.discount, args.seed)
        result = evaluate_env(settings, out)
        print(f"{env_id}: trained in {result['train_seconds']:.0f} s (0: loaded), evaluated in "
              f"{result['eval_seconds']['policy']:.0f} s alone + {result['eval_seconds']['sitcom']:.0f} s with SITCOM",
              flush=True)
        results.append(result)
    print_table(results)
    return results


if __name__ == "__main__":
    main()
