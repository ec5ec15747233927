"""Compact VLA speed: actions/s at batch 1, 5 and 25 (the planner's candidates in one call).

Times ``policy.sample(batch, temperature=1.0)`` on a real 64x64 observation repeated to the
batch size; best of 5 timed chunks per size (the machine is shared: the minimum is the
figure least inflated by other processes). Target on 2 CPU cores: a batch of 25 costs
less than 5x a batch of 1.

    python benchmarks/policy_speed.py [--policy sft] [--threads 2] [--calls 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="sft", help="'base', 'sft' or a checkpoint path")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--calls", type=int, default=20, help="calls per timed chunk")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 5, 25])
    args = parser.parse_args()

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
    for n in args.batches:
        batch = {"image": np.repeat(obs["image"][None], n, 0), "instruction": [obs["instruction"]] * n,
                 "state": np.repeat(obs["state"][None], n, 0)}
        policy.sample(batch, 1.0)  # warm-up
        chunks = []
        for _ in range(5):
            tick = time.perf_counter()
            for _ in range(args.calls):
                policy.sample(batch, 1.0)
            chunks.append((time.perf_counter() - tick) / args.calls)
        seconds[n] = min(chunks)
        print(f"batch {n:3d}: {seconds[n] * 1e3:7.2f} ms/call  {n / seconds[n]:8.1f} actions/s")
    if 1 in seconds and 25 in seconds:
        ratio = seconds[25] / seconds[1]
        print(f"batch 25 / batch 1 time: {ratio:.2f}x (target < 5x: {'met' if ratio < 5 else 'NOT met'})")


if __name__ == "__main__":
    main()
