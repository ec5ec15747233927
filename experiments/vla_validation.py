"""Greedy success of VLA checkpoints on validation seeds: how SFT recipes are chosen.

    python -m experiments.vla_validation sft outputs/runs/vla_sft_noshift6k/policy.pt --episodes 16

Seeds 91000 + i (validation: never used for training data, nor the trainer's periodic checks
on 90000-90002, nor the evaluation tables on 100000+), sim domain, the same greedy rollouts
and success reading as the trainer's evaluation (`trainers.vla_sft.evaluate_policy`).
"""

from __future__ import annotations

import argparse

VALIDATION_SEED = 91_000


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="'base', 'sft' or checkpoint paths")
    parser.add_argument("--episodes", type=int, default=16, help="episodes per task")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.policies.adapters import load_policy
    from sitcom_gym.trainers.vla_sft import ALL_TASKS, evaluate_policy

    torch.set_num_threads(args.threads)
    print(f"greedy, sim domain, {args.episodes} episodes per task from seed {VALIDATION_SEED}; "
          "success % (partial success %)\n")
    print("| policy | " + " | ".join(ALL_TASKS) + " | mean |")
    print("|---|" + "---|" * (len(ALL_TASKS) + 1))
    results = {}
    for name in args.policies:
        result = results[name] = evaluate_policy(load_policy(name), episodes_per_task=args.episodes,
                                                 first_seed=VALIDATION_SEED, show_progress=True)
        cells = [f"{100 * result[k]['success']:.1f} ({100 * result[k]['partial_success']:.1f})"
                 for k in (*ALL_TASKS, "mean")]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    return results


if __name__ == "__main__":
    main()
