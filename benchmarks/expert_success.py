"""Success of the scripted expert per task over seeded episodes (issue target: >= 90% of 50).

    python -m benchmarks.expert_success --episodes 50 [--noise 0.0] [--domain sim]
"""

from __future__ import annotations

import argparse
import time


def main(argv=None):
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.catalog import VALIDATION_SEED_START
    from sitcom_gym.data.record import record_episode
    from sitcom_gym.envs.expert import ScriptedExpert

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--domain", default="sim")
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED_START,
                        help="first reset seed (default: the first validation seed)")
    parser.add_argument("--image-size", type=int, default=64)
    args = parser.parse_args(argv)
    print(f"scripted expert, domain={args.domain}, noise={args.noise}, seeds {args.seed}..{args.seed + args.episodes - 1}")
    print(f"{'task':24s} {'success':>9s} {'partial':>9s} {'time':>7s}")
    rates = []
    for suffix in sitcom_gym.WIDOWX_TASKS:
        env = gym.make(sitcom_gym.widowx_id(suffix), domain=args.domain, image_size=args.image_size)
        t0, success, partial = time.perf_counter(), 0, 0
        for i in range(args.episodes):
            expert = ScriptedExpert(env, noise=args.noise, seed=args.seed + i)
            ep = record_episode(env, expert.act, seed=args.seed + i)
            success += ep.success
            partial += ep.meta["partial_success"]
        rates.append(success / args.episodes)
        print(f"{suffix:24s} {100 * success / args.episodes:8.1f}% {100 * partial / args.episodes:8.1f}% "
              f"{time.perf_counter() - t0:6.0f}s")
        env.close()
    print(f"{'average':24s} {100 * sum(rates) / len(rates):8.1f}%")


if __name__ == "__main__":
    main()
