"""How SITCOM methods hold the source object, per method and receding-horizon k, on validation seeds.

    python -m experiments.grasp_holding --methods sitcom-wm,sitcom-wm-learned --execute 1,5

Runs each episode exactly as ``sitcom-eval`` does (``eval.runner.run_episode``), on validation
seeds (``--first-seed``, default 91000, the seeds of the receding-horizon sweep), and reads each
episode's grasp statistics: whether the gripper ever held the source, for how many steps, how
often it let go, and how often the executed gripper command changed sign. A planner whose
choices change from one decision to the next shows it as fewer steps held and more flips.
"""

from __future__ import annotations

import argparse

import numpy as np

from sitcom_gym.catalog import EVALUATION_SEED_START, VALIDATION_SEED_START, WIDOWX_TASKS

RECEDING_HORIZON_SEED = 91_000  # configs/eval_execute.yaml's validation seeds


def summarise(results: list[dict]) -> dict:
    """Success and grasp figures over episode results (each with ``success`` and ``grasp``)."""
    grasp = [r["grasp"] for r in results]
    held = [g["steps_held"] for g in grasp if g["ever_grasped"]]
    return {"episodes": len(results), "success": float(np.mean([r["success"] for r in results])),
            "ever_grasped": float(np.mean([g["ever_grasped"] for g in grasp])),
            "steps_held_when_grasped": float(np.mean(held)) if held else float("nan"),
            "releases": float(np.mean([g["releases"] for g in grasp])),
            "gripper_flips": float(np.mean([g["gripper_flips"] for g in grasp]))}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="sitcom-wm,sitcom-wm-learned")
    parser.add_argument("--execute", default="1,5", help="comma-separated k values or 'plan'")
    parser.add_argument("--tasks", default=",".join(WIDOWX_TASKS))
    parser.add_argument("--episodes", type=int, default=4, help="episodes per task")
    parser.add_argument("--first-seed", type=int, default=RECEDING_HORIZON_SEED)
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}.")
    if not (VALIDATION_SEED_START <= args.first_seed and args.first_seed + args.episodes <= EVALUATION_SEED_START):
        raise ValueError(f"--first-seed {args.first_seed} with {args.episodes} episodes leaves the validation seeds "
                         f"{VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1}.")
    executes = args.execute.split(",")
    bad = [k for k in executes if k != "plan" and not (k.isdigit() and int(k) >= 1)]
    if bad:
        raise ValueError(f"--execute {bad[0]!r} is neither 'plan' nor an int >= 1.")

    from sitcom_gym.eval.methods import EpisodeSpec, check_method, method_plans, task_suffix
    from sitcom_gym.eval.runner import run_episode

    methods = [check_method(m) for m in args.methods.split(",")]
    not_planning = [m for m in methods if not method_plans(m)]
    if not_planning:
        raise ValueError(f"--methods {not_planning[0]!r} does not plan, so it has no receding horizon.")
    from sitcom_gym.trainers.common import progress

    tasks = [task_suffix(t) for t in args.tasks.split(",")]
    bar = progress(total=len(methods) * len(executes) * len(tasks) * args.episodes, desc="grasp holding", unit="ep")
    rows = {}
    for method in methods:
        for k in executes:
            results = []
            for task in tasks:
                for i in range(args.episodes):
                    spec = EpisodeSpec(task=task, method=method, seed=args.first_seed + i, policy="sft",
                                       num_candidates=args.num_candidates, horizon=args.horizon, temperature=1.0,
                                       execute=k)
                    results.append(run_episode(spec)[0])
                    bar.update(1)
            rows[(method, k)] = summarise(results)
            print(f"  {method} k={k}: {rows[(method, k)]}", flush=True)
    bar.close()
    print(f"\nValidation seeds {args.first_seed}..{args.first_seed + args.episodes - 1}, {len(tasks)} tasks, "
          f"n={args.num_candidates}, l={args.horizon}\n")
    print("| method | k | success | ever grasped | steps held (grasped episodes) | releases | gripper flips |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for (method, k), r in rows.items():
        print(f"| {method} | {k} | {r['success']:.1%} | {r['ever_grasped']:.1%} | {r['steps_held_when_grasped']:.1f} | "
              f"{r['releases']:.2f} | {r['gripper_flips']:.2f} |")
    return rows


if __name__ == "__main__":
    main()
