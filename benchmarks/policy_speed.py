"""Compact VLA speed: actions/s at batch 1, 5 and 25 (the planner's candidates in one call).

Times ``policy.sample(batch, temperature=1.0)`` on a real 64x64 observation (validation seed
90000) repeated to the batch size; prints the median (typical) and the min (least disturbed
by the other processes of a shared machine) of ``--repeats`` timed chunks of ``--calls`` calls
per size. Target on 2 CPU cores: a batch of 25 costs less than 5x a batch of 1 (medians).

    python -m benchmarks.policy_speed [--policy sft] [--threads 2] [--calls 20] [--repeats 5]
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.timing import check_repeats, median_min, repeat_times


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="sft", help="'base', 'sft' or a checkpoint path")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--calls", type=int, default=20, help="calls per timed chunk")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 5, 25])
    parser.add_argument("--repeats", type=int, default=5, help="timed chunks per batch size (>= 5)")
    args = parser.parse_args(argv)
    check_repeats(args.repeats)

    import torch

    from sitcom_gym.catalog import VALIDATION_SEED_START
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.policies.adapters import load_policy

    torch.set_num_threads(args.threads)
    policy = load_policy(args.policy, seed=0)
    env = WidowXEnv("put_carrot_on_plate", image_size=policy.model.config.image_size)
    obs, _ = env.reset(seed=VALIDATION_SEED_START)
    env.close()
    print(f"policy {args.policy}: {policy.num_parameters() / 1e6:.2f} M parameters, {args.threads} threads")

    seconds = {}
    print(f"median (min) of {args.repeats} chunks of {args.calls} calls")
    for n in args.batches:
        batch = {"image": np.repeat(obs["image"][None], n, 0), "instruction": [obs["instruction"]] * n,
                 "state": np.repeat(obs["state"][None], n, 0)}
        median, best = median_min(repeat_times(lambda i: policy.sample(batch, 1.0), args.repeats, args.calls))
        seconds[n] = median
        print(f"batch {n:3d}: {median * 1e3:7.2f} ({best * 1e3:.2f}) ms/call  {n / median:8.1f} ({n / best:.1f}) "
              f"actions/s")
    if 1 in seconds and 25 in seconds:
        ratio = seconds[25] / seconds[1]
        print(f"batch 25 / batch 1 time (medians): {ratio:.2f}x (target < 5x: {'met' if ratio < 5 else 'NOT met'})")


if __name__ == "__main__":
    main()
