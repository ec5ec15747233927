"""Speed of the WidowX task envs on this machine: rendering, control steps, state snapshots.

Prints, per task and image size (best of 5 timed chunks each): renders/s, control steps/s (IK + 100 physics steps +
one render), and the cost of a sim-state save+restore, also as a fraction of a control
step. Targets on 2 CPU cores: >= 60 control steps/s at 128 px; save+restore < 1% of a step.

    python benchmarks/env_speed.py [--steps 200] [--sizes 64 128]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure(task: str, size: int, steps: int, antialias: bool = False) -> dict:
    from sitcom_gym.envs import WidowXEnv

    env = WidowXEnv(task, image_size=size, antialias=antialias)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps, 7)).astype(np.float32) * 0.3

    # Best of 5 chunks (timeit's convention): the machine is shared, and the minimum is the
    # figure least inflated by other processes.
    def best(fn, reps):
        times = []
        for _ in range(5):
            t = time.perf_counter()
            for i in range(reps):
                fn(i)
            times.append((time.perf_counter() - t) / reps)
        return min(times)

    renders = 1 / best(lambda i: env.render(), steps // 5)
    step_s = best(lambda i: env.step(actions[i]), steps // 5)
    snap_s = best(lambda i: env.set_sim_state(env.get_sim_state()), 400)
    env.close()
    return {"renders_per_s": renders, "steps_per_s": 1 / step_s, "snapshot_us": snap_s * 1e6,
            "snapshot_frac": snap_s / step_s}


def main(argv=None):
    from sitcom_gym.envs.task import task_names

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    parser.add_argument("--tasks", nargs="+", default=None, help="task modules (default: all)")
    parser.add_argument("--antialias", action="store_true", help="render with 4x MSAA (off by default)")
    args = parser.parse_args(argv)
    print(f"{'task':26s} {'px':>4s} {'renders/s':>10s} {'steps/s':>8s} {'save+restore':>13s} {'of a step':>10s}")
    worst = {}
    for task in args.tasks or task_names():
        for size in args.sizes:
            r = measure(task, size, args.steps, antialias=args.antialias)
            print(f"{task:26s} {size:4d} {r['renders_per_s']:10.1f} {r['steps_per_s']:8.1f} "
                  f"{r['snapshot_us']:11.1f}us {100 * r['snapshot_frac']:9.3f}%")
            w = worst.setdefault(size, {"steps_per_s": np.inf, "snapshot_frac": 0.0})
            w["steps_per_s"] = min(w["steps_per_s"], r["steps_per_s"])
            w["snapshot_frac"] = max(w["snapshot_frac"], r["snapshot_frac"])
    for size, w in worst.items():
        print(f"worst at {size}px: {w['steps_per_s']:.1f} control steps/s, "
              f"save+restore {100 * w['snapshot_frac']:.3f}% of a step")
    if 128 in worst:
        ok = worst[128]["steps_per_s"] >= 60 and worst[128]["snapshot_frac"] < 0.01
        print(f"targets (>= 60 steps/s at 128px, save+restore < 1%): {'met' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
