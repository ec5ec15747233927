"""Imagined frames per second of the dynamics model, against the CPU's matmul throughput.

    python -m benchmarks.world_model_speed [--checkpoint PATH] [--threads 2] [--repeats 20]

Prints, for batch sizes 1, 5 and 25 (the n candidates of a SITCOM planning step, stepped
in one forward pass), as median (min) over ``--repeats`` timed calls after 3 warm-up calls:
  * ms per batched step and imagined frames/s;
  * the physical limit frames/s = measured matmul GFLOP/s / (FLOPs per frame), and the
    achieved fraction of it;
  * the time of a horizon-10 imagined rollout through ``WorldModelEnv`` and the ratio
    time(n=25) / time(n=1).
FLOPs per frame are counted with ``torch.utils.flop_counter`` (matmuls and attention;
elementwise ops, norms and softmax are not counted).
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
import torch

from benchmarks.flops import count_flops, matmul_gflops
from benchmarks.timing import check_repeats, median_min, repeat_times
from sitcom_gym.catalog import ACTION_DIM, STATE_DIM


def flops_per_frame(model) -> float:
    s = model.image_size
    return count_flops(model, lambda: model.step(torch.rand(1, 3, s, s), torch.zeros(1, STATE_DIM),
                                                 torch.zeros(1, ACTION_DIM)))


def time_call(fn, repeats: int) -> tuple[float, float]:
    """(median, min) seconds of ``fn()`` over ``repeats`` calls after 3 warm-up calls."""
    return median_min(repeat_times(lambda i: fn(), repeats, warmup=3))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="dynamics checkpoint (default: packaged finetuned)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--horizon", type=int, default=10)
    args = parser.parse_args(argv)
    check_repeats(args.repeats)
    torch.set_num_threads(args.threads)

    from sitcom_gym.world_model.dynamics import DynamicsModel, load_packaged
    from sitcom_gym.world_model.env import WorldModelEnv

    model = DynamicsModel.from_checkpoint(args.checkpoint) if args.checkpoint else load_packaged("finetuned")
    s = model.image_size
    gflops = matmul_gflops()
    fpf = flops_per_frame(model)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch threads "
          f"{args.threads}, load average {os.getloadavg()[0]:.1f}")
    print(f"model: {model.num_parameters() / 1e6:.2f} M parameters, {s}x{s} frames, "
          f"{fpf / 1e6:.1f} MFLOP per imagined frame")
    print(f"matmul throughput: {gflops:.1f} GFLOP/s -> physical limit {gflops * 1e9 / fpf:.0f} frames/s")
    print(f"median (min) of {args.repeats} timed calls")
    print("| batch | ms / step | frames/s | limit frames/s | fraction of limit |")
    print("| --- | --- | --- | --- | --- |")
    for b in (1, 5, 25):
        frames, state, action = torch.rand(b, 3, s, s), torch.zeros(b, STATE_DIM), torch.full((b, ACTION_DIM), 0.01)
        with torch.no_grad():
            sec, best = time_call(lambda: model.step(frames, state, action), args.repeats)
        fps = b / sec
        limit = gflops * 1e9 / fpf
        print(f"| {b} | {sec * 1e3:.1f} ({best * 1e3:.1f}) | {fps:.0f} ({b / best:.0f}) | {limit:.0f} | "
              f"{fps / limit:.2f} ({b / best / limit:.2f}) |")

    env = WorldModelEnv(model)
    obs = {"image": np.zeros((s, s, 3), np.uint8), "state": np.zeros(STATE_DIM, np.float32), "instruction": "benchmark"}
    rollout_times = {}
    for n in (1, 5, 25):
        actions = torch.full((n, ACTION_DIM), 0.01)

        def rollout():
            td = env.reset_from_observation(obs, n)
            for _ in range(args.horizon):
                td = env.step(td.set("action", actions))["next"]

        rollout_times[n] = time_call(rollout, max(5, args.repeats // 4))
    print(f"WorldModelEnv horizon-{args.horizon} rollout, median (min): " +
          ", ".join(f"n={n}: {t * 1e3:.0f} ({b * 1e3:.0f}) ms" for n, (t, b) in rollout_times.items()) +
          f"; time(n=25)/time(n=1) of the medians = {rollout_times[25][0] / rollout_times[1][0]:.2f}")


if __name__ == "__main__":
    main()
