"""Speed of the WidowX task envs on this machine: rendering, control steps, state snapshots.

Prints, per task and image size, the median and the best (min time) of ``--repeats`` timed
chunks each: renders/s, control steps/s (IK + 100 physics steps + one render), and the cost
of a sim-state save+restore, also as a fraction of a control step. Targets on 2 CPU cores
(checked on the medians): >= 60 control steps/s at 128 px; save+restore < 1% of a step.

    python -m benchmarks.env_speed [--steps 200] [--sizes 64 128] [--repeats 5]
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.timing import check_repeats, median_min, repeat_times
from sitcom_gym.catalog import ACTION_DIM


def measure(task: str, size: int, steps: int, repeats: int = 5, antialias: bool = False) -> dict:
    from sitcom_gym.envs import WidowXEnv

    env = WidowXEnv(task, image_size=size, antialias=antialias)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps, ACTION_DIM)).astype(np.float32) * 0.3
    chunk = max(1, steps // repeats)
    render_s = median_min(repeat_times(lambda i: env.render(), repeats, chunk))
    step_s = median_min(repeat_times(lambda i: env.step(actions[i % steps]), repeats, chunk))
    snap_s = median_min(repeat_times(lambda i: env.set_sim_state(env.get_sim_state()), repeats, 400))
    env.close()
    # (median, best) of each figure; the best rate is the shortest time
    return {"renders_per_s": tuple(1 / t for t in render_s), "steps_per_s": tuple(1 / t for t in step_s),
            "snapshot_us": tuple(t * 1e6 for t in snap_s),
            "snapshot_frac": (snap_s[0] / step_s[0], snap_s[1] / step_s[1])}


def _pair(values, fmt: str) -> str:
    return f"{values[0]:{fmt}} ({values[1]:{fmt}})"


def main(argv=None):
    from sitcom_gym.envs.task import task_names

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="timed steps and renders per task and size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    parser.add_argument("--tasks", nargs="+", default=None, help="task modules (default: all)")
    parser.add_argument("--repeats", type=int, default=5, help="timed chunks per figure (>= 5)")
    parser.add_argument("--antialias", action="store_true", help="render with 4x MSAA (off by default)")
    args = parser.parse_args(argv)
    check_repeats(args.repeats)
    print(f"median (best) of {args.repeats} timed chunks")
    print(f"{'task':26s} {'px':>4s} {'renders/s':>17s} {'steps/s':>15s} {'save+restore us':>17s} {'of a step':>17s}")
    worst = {}
    for task in args.tasks or task_names():
        for size in args.sizes:
            r = measure(task, size, args.steps, args.repeats, antialias=args.antialias)
            frac = tuple(100 * f for f in r["snapshot_frac"])
            print(f"{task:26s} {size:4d} {_pair(r['renders_per_s'], '.1f'):>17s} {_pair(r['steps_per_s'], '.1f'):>15s} "
                  f"{_pair(r['snapshot_us'], '.1f'):>17s} {_pair(frac, '.3f') + '%':>17s}")
            w = worst.setdefault(size, {"steps_per_s": np.inf, "snapshot_frac": 0.0})
            w["steps_per_s"] = min(w["steps_per_s"], r["steps_per_s"][0])
            w["snapshot_frac"] = max(w["snapshot_frac"], r["snapshot_frac"][0])
    for size, w in worst.items():
        print(f"worst median at {size}px: {w['steps_per_s']:.1f} control steps/s, "
              f"save+restore {100 * w['snapshot_frac']:.3f}% of a step")
    if 128 in worst:
        ok = worst[128]["steps_per_s"] >= 60 and worst[128]["snapshot_frac"] < 0.01
        print(f"targets on the medians (>= 60 steps/s at 128px, save+restore < 1%): {'met' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
