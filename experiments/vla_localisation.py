"""How well the VLA's object head locates the source object, by distance from the gripper.

Runs the VLA greedily on validation seeds (90000 + i) in the sim domain and, at every step,
compares the object head's source and target estimates with the simulator's positions,
binned by the true gripper-to-source distance.

    python -m experiments.vla_localisation --policy sft --episodes 3
"""

from __future__ import annotations

import argparse

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START

BINS = ((0.10, np.inf, "> 10 cm"), (0.05, 0.10, "5-10 cm"), (0.0, 0.05, "< 5 cm"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="sft")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per task")
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED_START)
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym import WIDOWX_TASKS
    from sitcom_gym.data.replay import current_object_positions
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.policies.adapters import load_policy

    torch.set_num_threads(1)
    policy = load_policy(args.policy)
    if policy.model.object_head is None:
        raise SystemExit(f"{args.policy} has no object head.")
    mean, std = np.tile(policy.state_mean[:3], 2), np.tile(policy.state_std[:3], 2)
    rows, tasks, axis_errors = [], [], []  # rows: (gripper-source distance, source error, target error) in m
    for task, steps in WIDOWX_TASKS.values():
        env = WidowXEnv(task, domain="sim", image_size=policy.model.config.image_size)
        for i in range(args.episodes):
            obs, _ = env.reset(seed=args.seed + i)
            for _ in range(steps):
                batch = {"image": obs["image"][None], "instruction": [obs["instruction"]], "state": obs["state"][None]}
                images, words, state = policy.encode_observations(batch)
                with torch.inference_mode():
                    estimate = policy.model.locate(images, words).numpy()[0] * std + mean
                positions = current_object_positions(env)
                source, target = positions[:3], positions[3:]
                rows.append((np.linalg.norm(obs["state"][:3] - source), np.linalg.norm(estimate[:3] - source),
                             np.linalg.norm(estimate[3:] - target)))
                tasks.append(task)
                axis_errors.append(np.abs(estimate[:3] - source))
                obs, *_ = env.step(policy.act(obs))
        env.close()
    rows = np.asarray(rows)
    print(f"policy {args.policy}: {len(rows)} frames, {args.episodes} episodes per task from seed {args.seed}")
    print(f"{'gripper-source':>15s} {'frames':>7s} {'source error cm':>16s} {'target error cm':>16s}")
    for low, high, name in BINS:
        sel = (rows[:, 0] >= low) & (rows[:, 0] < high)
        if sel.any():
            print(f"{name:>15s} {sel.sum():7d} {100 * np.median(rows[sel, 1]):9.2f} (med) "
                  f"{100 * np.median(rows[sel, 2]):9.2f} (med)")
    tasks, axis_errors = np.asarray(tasks), np.asarray(axis_errors)
    print(f"\n{'task':>24s} {'source error cm':>16s} {'|dx|, |dy|, |dz| cm (med)':>28s}")
    for task in dict.fromkeys(tasks):
        sel = tasks == task
        dx, dy, dz = 100 * np.median(axis_errors[sel], 0)
        print(f"{task:>24s} {100 * np.median(rows[sel, 1]):9.2f} (med) {dx:12.2f} {dy:6.2f} {dz:6.2f}")


if __name__ == "__main__":
    main()
