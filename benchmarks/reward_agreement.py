"""How often the learned reward model picks the same candidate as oracle (simulator) scoring.

    python benchmarks/reward_agreement.py                 # SFT VLA proposals, shipped models
    python benchmarks/reward_agreement.py --episodes 1 --no-world-model

At every planning decision of SITCOM episodes on validation seeds by default (90000-99999;
the reward model trains on seeds < 90000), n first actions are sampled from the policy and rolled
out ``horizon`` steps:

* EnvSim rollouts: the oracle score is the task reward of each real final state; the
  learned reward scores the rendered final frames.
* World-model rollouts (same first actions, same state): the oracle replays each imagined
  plan in the simulator; the learned reward scores the imagined final frames.

Agreement = the learned argmax is one of the oracle's best candidates (ties count). Most
decisions are near-ties (candidates' task rewards differ by thousandths), so the rates are
also given on "clear" decisions (oracle spread > ``--clear-gap``), with the fraction of the
oracle's best-minus-worst gap the learned choice recovers (random choice: ~0.5). The
episode executes EnvSim's oracle-best plan, so decisions cover the states SITCOM visits.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def agrees(oracle: np.ndarray, learned: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(oracle[int(np.argmax(learned))] >= oracle.max() - tol)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="sft")
    parser.add_argument("--tasks", default="put_carrot_on_plate,put_spoon_on_towel,stack_green_on_yellow,"
                                           "put_eggplant_in_basket")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per task")
    parser.add_argument("--decisions", type=int, default=6, help="planning decisions per episode (at most)")
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--reward-checkpoint", default=None)
    parser.add_argument("--world-model", default="finetuned")
    parser.add_argument("--no-world-model", action="store_true")
    parser.add_argument("--first-seed", type=int, default=VALIDATION_SEED_START,
                        help="first reset seed (default: the first validation seed)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--clear-gap", type=float, default=0.05,
                        help="oracle best-minus-worst reward above which a decision counts as clear")
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.base import replicate_observation
    from sitcom_gym.planning.envsim import EnvSimPlanner
    from sitcom_gym.planning.imagined import WorldModelPlanner, make_world_model_env
    from sitcom_gym.planning.rewards import LearnedReward
    from sitcom_gym.policies.adapters import load_policy

    torch.set_num_threads(args.threads)
    policy = load_policy(args.policy, seed=0)
    learned = LearnedReward(args.reward_checkpoint)
    envsim = EnvSimPlanner(reward="task")
    n, horizon = args.num_candidates, args.horizon
    records = {"envsim": [], "world_model": []}
    for task in args.tasks.split(","):
        env = WidowXEnv(task, image_size=64)
        wm_planner = None if args.no_world_model else WorldModelPlanner(
            make_world_model_env(env, args.world_model), reward="oracle")
        for episode in range(args.episodes):
            obs, _ = env.reset(seed=args.first_seed + episode)
            policy.reset()
            for _ in range(args.decisions):
                first = policy.sample(replicate_observation(obs, n), temperature=args.temperature)
                sim = envsim.plan_first_actions(env, obs, first, policy, horizon, return_rollouts=True)
                records["envsim"].append((sim.scores, learned.model.predict(sim.frames[:, -1], obs["instruction"])))
                if wm_planner is not None:
                    wm = wm_planner.plan_first_actions(env, obs, first, policy, horizon, return_rollouts=True)
                    records["world_model"].append(
                        (wm.scores, learned.model.predict(wm.frames[:, -1], obs["instruction"])))
                done = False
                for a in sim.actions[sim.best_index]:
                    obs, _, terminated, truncated, _ = env.step(a)
                    if terminated or truncated:
                        done = True
                        break
                if done:
                    break
            print(f"  {task} episode {episode}: {len(records['envsim'])} decisions so far", flush=True)
        env.close()

    print(f"\nLearned reward vs oracle, n={n}, horizon={horizon}, temperature={args.temperature}, "
          f"policy {args.policy!r}, {os.cpu_count()} CPUs\n")
    print("| rollouts | decisions | median oracle spread | same choice as oracle | chance | clear decisions "
          f"(spread > {args.clear_gap}) | same choice on clear | chance on clear | oracle gap closed on clear "
          "| mean Spearman |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, rows in records.items():
        if not rows:
            continue
        clear = [(o, l) for o, l in rows if o.max() - o.min() > args.clear_gap]
        # Of the oracle's best-minus-worst gap, how much the learned choice recovers (1 = oracle's choice).
        closed = [(o[int(np.argmax(l))] - o.min()) / (o.max() - o.min()) for o, l in clear]
        spread = np.median([o.max() - o.min() for o, _ in rows])
        print(f"| {name} | {len(rows)} | {spread:.4f} | {np.mean([agrees(o, l) for o, l in rows]):.1%} "
              f"| {chance(rows):.1%} "
              f"| {len(clear)} | {np.mean([agrees(o, l) for o, l in clear]) if clear else float('nan'):.1%} "
              f"| {chance(clear):.1%} | {np.mean(closed) if clear else float('nan'):.2f} "
              f"| {np.nanmean([spearman(o, l) for o, l in rows]):.2f} |")
    return records


def chance(rows) -> float:
    """Agreement of a uniformly random choice (ties at the oracle's best count)."""
    return float(np.mean([np.mean(o >= o.max() - 1e-9) for o, _ in rows])) if rows else float("nan")


if __name__ == "__main__":
    main()
