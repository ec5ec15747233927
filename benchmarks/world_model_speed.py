"""Imagined frames per second of the dynamics model, against the device's matmul throughput.

    python -m benchmarks.world_model_speed [--checkpoint PATH] [--threads 2] [--repeats 20]
    python -m benchmarks.world_model_speed --profile            # + where a batch-25 step spends its time
    python -m benchmarks.world_model_speed --device cuda --precision bf16

Prints, for batch sizes 1, 5 and 25 (the n candidates of a SITCOM planning step, stepped
in one forward pass), as median (min) over ``--repeats`` timed calls after 3 warm-up calls:
  * ms per batched step and imagined frames/s;
  * the physical limit frames/s = measured matmul GFLOP/s / (FLOPs per frame), and the
    achieved fraction of it;
  * the time of a horizon-10 imagined rollout through ``WorldModelEnv`` and the ratio
    time(n=25) / time(n=1).
FLOPs per frame are counted with ``torch.utils.flop_counter`` (matmuls, convolutions and
attention; elementwise ops, norms and softmax are not counted).

``--device`` names where the model runs (``sitcom_gym.devices``: ``auto``, ``cpu``, ``cuda``,
``cuda:N``, ``mps``; a device this machine lacks is an error); the matmul throughput is that
device's. ``--precision bf16`` steps under bfloat16 autocast (``WorldModelEnv(precision=...)``;
not bitwise the float32 step: the largest pixel difference is printed). ``--profile`` adds a
table of one batch-25 step per layer (time, counted GFLOP, GFLOP/s; the arm painter's renders
on their own row, everything outside a layer as "(rest)").
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
import torch

from benchmarks.flops import count_flops, layer_profile, matmul_gflops, synchronize
from benchmarks.timing import check_repeats, median_min, repeat_times
from sitcom_gym.catalog import ACTION_DIM, STATE_DIM

BATCHES = (1, 5, 25)


def flops_per_frame(model) -> float:
    s = model.image_size
    device = model.state_mean.device
    return count_flops(model, lambda: model.step(torch.rand(1, 3, s, s, device=device),
                                                 torch.zeros(1, STATE_DIM, device=device),
                                                 torch.zeros(1, ACTION_DIM, device=device)))


def time_call(fn, repeats: int, device=None) -> tuple[float, float]:
    """(median, min) seconds of ``fn()`` over ``repeats`` calls after 3 warm-up calls (``device`` synchronised)."""
    device = torch.device("cpu") if device is None else device

    def call(_):
        fn()
        synchronize(device)

    return median_min(repeat_times(call, repeats, warmup=3))


def print_profile(model, batch: int, repeats: int, precision: str) -> list:
    """Prints the per-layer table of one ``batch`` step (see :func:`benchmarks.flops.layer_profile`)."""
    from sitcom_gym.devices import autocast

    device = model.state_mean.device
    s = model.image_size
    generator = torch.Generator().manual_seed(0)
    frames = torch.rand(batch, 3, s, s, generator=generator).to(device)
    state = (model.state_mean + 0.3 * model.state_std * torch.randn(batch, STATE_DIM, generator=generator).to(device))
    action = torch.full((batch, ACTION_DIM), 0.01, device=device)

    def step():
        with torch.inference_mode(), autocast(device, precision):
            model.step(frames, state, action)

    methods = [("arm painter (envs.arm_painter renders)", model, "_painted_arm")] \
        if getattr(model, "arm_merge", None) is not None else []
    total, rows = layer_profile(model, step, repeats, methods, device)
    counted = sum(row[2] for row in rows)
    print(f"\nOne batch-{batch} step by layer ({precision}, mean of {repeats} calls, wall clock; hooks add a little): "
          f"{total * 1e3:.1f} ms, {counted / 1e9:.2f} GFLOP counted, {counted / total / 1e9:.1f} GFLOP/s\n")
    print("| layer | ms | share | GFLOP | GFLOP/s |")
    print("| --- | --- | --- | --- | --- |")
    for name, seconds, flops in rows:
        rate = f"{flops / seconds / 1e9:.1f}" if flops and seconds > 0 else ""
        print(f"| {name} | {seconds * 1e3:.2f} | {seconds / total:.0%} | {flops / 1e9:.3f} | {rate} |")
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="dynamics checkpoint (default: packaged finetuned)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--device", default="cpu", help="where the model runs: auto, cpu, cuda, cuda:N or mps")
    parser.add_argument("--precision", default="fp32", help="fp32 (default) or bf16 (autocast; not bitwise fp32)")
    parser.add_argument("--profile", action="store_true", help="also print one batch-25 step layer by layer")
    args = parser.parse_args(argv)
    check_repeats(args.repeats)
    from sitcom_gym.devices import autocast, check_precision, resolve_device

    device = resolve_device(args.device)
    check_precision(args.precision, device)
    torch.set_num_threads(args.threads)

    from sitcom_gym.world_model.dynamics import DynamicsModel, load_packaged
    from sitcom_gym.world_model.env import WorldModelEnv

    model = DynamicsModel.from_checkpoint(args.checkpoint) if args.checkpoint else load_packaged("finetuned")
    model = model.to(device)
    s = model.image_size
    gflops = matmul_gflops(device=device)
    fpf = flops_per_frame(model)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch threads "
          f"{args.threads}, load average {os.getloadavg()[0]:.1f}; device {device}, precision {args.precision}")
    print(f"model: {model.num_parameters() / 1e6:.2f} M parameters, {s}x{s} frames, "
          f"{fpf / 1e6:.1f} MFLOP per imagined frame")
    print(f"matmul throughput: {gflops:.1f} GFLOP/s -> physical limit {gflops * 1e9 / fpf:.0f} frames/s")
    print(f"median (min) of {args.repeats} timed calls")
    print("| batch | ms / step | frames/s | limit frames/s | fraction of limit |")
    print("| --- | --- | --- | --- | --- |")
    differences = []
    for b in BATCHES:
        frames = torch.rand(b, 3, s, s, device=device)
        # at the mean state: the arm painter's inverse kinematics converge as they do while planning
        state = model.state_mean.expand(b, STATE_DIM).clone()
        action = torch.full((b, ACTION_DIM), 0.01, device=device)

        def step():
            with torch.no_grad(), autocast(device, args.precision):
                return model.step(frames, state, action)

        sec, best = time_call(step, args.repeats, device)
        if args.precision != "fp32":
            with torch.no_grad():
                reference = model.step(frames, state, action)[0]
            differences.append(float((step()[0].float() - reference).abs().max()) * 255)
        fps = b / sec
        limit = gflops * 1e9 / fpf
        print(f"| {b} | {sec * 1e3:.1f} ({best * 1e3:.1f}) | {fps:.0f} ({b / best:.0f}) | {limit:.0f} | "
              f"{fps / limit:.2f} ({b / best / limit:.2f}) |")
    if differences:
        print(f"{args.precision} against fp32: largest difference {max(differences):.2f} of 255 in a predicted pixel")

    env = WorldModelEnv(model, precision=args.precision)
    obs = {"image": np.zeros((s, s, 3), np.uint8), "state": model.state_mean.cpu().numpy(), "instruction": "benchmark"}
    rollout_times = {}
    for n in BATCHES:
        actions = torch.full((n, ACTION_DIM), 0.01)

        def rollout():
            td = env.reset_from_observation(obs, n)
            for _ in range(args.horizon):
                td = env.step(td.set("action", actions))["next"]

        rollout_times[n] = time_call(rollout, max(5, args.repeats // 4), device)
    print(f"WorldModelEnv horizon-{args.horizon} rollout, median (min): " +
          ", ".join(f"n={n}: {t * 1e3:.0f} ({b * 1e3:.0f}) ms" for n, (t, b) in rollout_times.items()) +
          f"; time(n=25)/time(n=1) of the medians = {rollout_times[25][0] / rollout_times[1][0]:.2f}")
    if args.profile:
        print_profile(model, BATCHES[-1], args.repeats, args.precision)


if __name__ == "__main__":
    main()
