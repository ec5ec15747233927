"""Planning success of SITCOM methods on validation seeds (a small-scale check before Table 1).

    python -m experiments.reward_planning --methods sitcom-envsim,sitcom-envsim-learned --episodes 4

Runs each method's episodes exactly as ``sitcom-eval`` does (``eval.runner.run_episode``),
but on validation seeds (``--first-seed``, default 90000), which ``sitcom-eval`` refuses:
choices such as which reward to ship are made here, never on evaluation seeds. The
same seeds serve every method, so the rows differ only by the method.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sitcom_gym.catalog import EVALUATION_SEED_START, VALIDATION_SEED_START, WIDOWX_TASKS

ALL_TASKS = ",".join(WIDOWX_TASKS)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="sitcom-envsim,sitcom-envsim-learned")
    parser.add_argument("--tasks", default=ALL_TASKS)
    parser.add_argument("--episodes", type=int, default=4, help="episodes per task")
    parser.add_argument("--first-seed", type=int, default=VALIDATION_SEED_START)
    parser.add_argument("--policy", default="sft")
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--world-model", default="", help="world model for sitcom-wm* (empty: shipped)")
    args = parser.parse_args(argv)
    if not (VALIDATION_SEED_START <= args.first_seed and args.first_seed + args.episodes <= EVALUATION_SEED_START):
        raise SystemExit(f"Use validation seeds ({VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1}), "
                         f"got {args.first_seed}.")

    from sitcom_gym.eval.methods import EpisodeSpec, check_method, method_plans, task_suffix
    from sitcom_gym.eval.runner import run_episode

    methods = [check_method(m) for m in args.methods.split(",")]
    tasks = [task_suffix(t) for t in args.tasks.split(",")]
    success = {m: {t: [] for t in tasks} for m in methods}
    seconds = {m: [] for m in methods}
    for method in methods:
        plans = method_plans(method)
        for task in tasks:
            for i in range(args.episodes):
                spec = EpisodeSpec(task=task, method=method, seed=args.first_seed + i,
                                   **(dict(policy=args.policy, num_candidates=args.num_candidates,
                                           horizon=args.horizon, temperature=1.0, execute="plan",
                                           world_model=(args.world_model or None) if "wm" in method else None)
                                      if plans else {}))
                t0 = time.perf_counter()
                result, _ = run_episode(spec)
                seconds[method].append(time.perf_counter() - t0)
                success[method][task].append(bool(result["success"]))
            print(f"  {method} {task}: {np.mean(success[method][task]):.0%}", flush=True)

    print(f"\nSuccess on validation seeds {args.first_seed}..{args.first_seed + args.episodes - 1}, "
          f"{args.episodes} episodes per task, n={args.num_candidates}, l={args.horizon}, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}\n")
    print("| method | " + " | ".join(tasks) + " | all | s per episode |")
    print("|---|" + "---|" * (len(tasks) + 2))
    for method in methods:
        cells = [f"{np.mean(success[method][t]):.1%}" for t in tasks]
        total = np.mean([s for t in tasks for s in success[method][t]])
        print(f"| {method} | " + " | ".join(cells) + f" | {total:.1%} | {np.mean(seconds[method]):.1f} |")
    return success


if __name__ == "__main__":
    main()
