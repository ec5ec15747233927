"""Demo: the scripted expert on each WidowX task, success per task and one mp4 per task.

    python -m sitcom_gym.demo --out outputs/demo --episodes 3
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def main(argv=None) -> dict:
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.catalog import EVALUATION_SEED_START
    from sitcom_gym.data.record import record_episode
    from sitcom_gym.envs.expert import ScriptedExpert
    from sitcom_gym.video import write_mp4

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs/demo")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--domain", default="sim", choices=["sim", "bridge"])
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--seed", type=int, default=EVALUATION_SEED_START)
    args = parser.parse_args(argv)

    results = {}
    print(f"{'task':30s} {'success':>8s} {'partial':>8s}  video")
    for suffix in sitcom_gym.WIDOWX_TASKS:
        env = gym.make(sitcom_gym.widowx_id(suffix), domain=args.domain, image_size=args.image_size)
        expert = ScriptedExpert(env)
        t0, successes, partial, first = time.perf_counter(), 0, 0, None
        for i in range(args.episodes):
            ep = record_episode(env, expert.act, seed=args.seed + i, reset=expert.reset)
            successes += ep.success
            partial += ep.meta["partial_success"]
            first = first or ep
        video = write_mp4(Path(args.out) / f"{suffix}.mp4", first.images, fps=5, scale=2)
        results[suffix] = successes / args.episodes
        print(f"{suffix:30s} {successes:4d}/{args.episodes:<3d} {partial:4d}/{args.episodes:<3d}  {video}"
              f"  ({time.perf_counter() - t0:.1f}s)")
        env.close()
    return results


if __name__ == "__main__":
    main()
