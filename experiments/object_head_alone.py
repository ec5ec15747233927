"""How precise the VLA's object head gets when trained alone, on held-out frames.

The diagnostic behind the SFT recipe's object-head phase (issue 3): trains only
``CompactVLA.locate`` (first convolutions, keypoints, head) of a starting checkpoint on the
frames of episode folders, labels from the simulator replay, and prints the median source and
target errors on held-out frames every ``--eval-every`` steps, overall, per task and with the
gripper 3-12 cm from the source (the approach, where a grasp is won or lost).

    python -m experiments.object_head_alone --steps 12000 --threads 2
    python -m experiments.object_head_alone --init sft --steps 0      # a checkpoint's head as it is

Held out: every tenth block of 500 consecutive frames (whole stretches of episodes, so no
neighbouring frame of a test frame is trained on). With ``--init sft`` the shipped SFT head has
trained on those frames itself: its figure is a training-set error.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START

FOLDERS = ("outputs/data/sim_scenes", "outputs/data/sim_mixed", "outputs/data/sim_expert", "outputs/data/sim_demos",
           "outputs/data/sim_vla_rollouts", "outputs/data/sim_vla_rollouts_t1")
NEAR = (0.03, 0.12)  # m, gripper-to-source distance of the approach
HELD_OUT_BLOCK = 500  # frames; every tenth block of this many consecutive frames is held out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=",".join(FOLDERS), help="comma-separated episode folders")
    parser.add_argument("--init", default="base", help="checkpoint whose object head to start from ('base', 'sft', path)")
    parser.add_argument("--loss", default="l1", help="'l1' or 'smooth_l1' (the trainer's object_loss)")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.policies.adapters import load_policy
    from sitcom_gym.trainers.vla_sft import OBJECT_LOSSES, load_frames

    if args.loss not in OBJECT_LOSSES:
        parser.error(f"--loss must be one of {sorted(OBJECT_LOSSES)}, got {args.loss!r}")

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    policy = load_policy(args.init)
    model = copy.deepcopy(policy.model)
    frames = load_frames([f for f in args.data.split(",") if f], max_seed=VALIDATION_SEED_START - 1,
                         object_positions=True)
    n = len(frames.images)
    held_out = (np.arange(n) // HELD_OUT_BLOCK) % 10 == 0
    train_idx, test_idx = np.flatnonzero(~held_out), np.flatnonzero(held_out)
    if args.steps > 0 and len(train_idx) == 0:
        parser.error(f"--data has {n} frames, all in the first held-out block of {HELD_OUT_BLOCK}: nothing to train "
                     f"--steps {args.steps} on (use more episodes, or --steps 0)")
    mean, std = np.tile(policy.state_mean[:3], 2), np.tile(policy.state_std[:3], 2)
    images = torch.from_numpy(frames.images)
    targets = torch.from_numpy(((frames.objects - mean) / std).astype(np.float32))
    words = torch.from_numpy(policy.word_tokenizer.encode(frames.instructions))
    tasks = np.array(frames.instructions)
    distance = np.linalg.norm(frames.states[:, :3] - frames.objects[:, :3], axis=1)
    near = (distance[test_idx] > NEAR[0]) & (distance[test_idx] < NEAR[1])
    print(f"{n} frames of {frames.num_episodes} episodes, {len(test_idx)} held out; start: {args.init}, "
          f"{args.loss} loss, batch {args.batch_size}, {args.threads} threads")

    def errors_cm():
        model.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(test_idx), 256):
                j = torch.from_numpy(test_idx[i:i + 256])
                out.append(model.locate(images[j].permute(0, 3, 1, 2).float() / 255, words[j]).numpy())
        model.train()
        error = np.concatenate(out) * std + mean - frames.objects[test_idx]
        return np.linalg.norm(error[:, :3], axis=1) * 100, np.linalg.norm(error[:, 3:], axis=1) * 100

    def report(step, seconds):
        source, target = errors_cm()
        cells = {t.split()[-1]: source[(tasks[test_idx] == t) & near] for t in sorted(set(frames.instructions))}
        per_task = "  ".join(f"{name} {np.median(v):.2f}" if len(v) else f"{name} -" for name, v in cells.items())
        print(f"step {step:6d}: source {np.median(source):.2f} cm, target {np.median(target):.2f} cm, "
              f"approach {np.median(source[near]):.2f} cm ({per_task})  [{seconds:.0f} s]", flush=True)

    params = model.locate_parameters()
    optimizer = torch.optim.AdamW(params, lr=args.lr, weight_decay=0.01)
    loss_fn = getattr(torch.nn.functional, OBJECT_LOSSES[args.loss])
    rng = np.random.default_rng(0)
    tick = time.perf_counter()
    report(0, 0.0)
    for step in range(1, args.steps + 1):
        idx = torch.from_numpy(rng.choice(train_idx, args.batch_size))
        for group in optimizer.param_groups:  # cosine decay to 10%
            group["lr"] = args.lr * (0.1 + 0.45 * (1 + np.cos(np.pi * step / args.steps)))
        loss = loss_fn(model.locate(images[idx].permute(0, 3, 1, 2).float() / 255, words[idx]), targets[idx])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % args.eval_every == 0 or step == args.steps:
            report(step, time.perf_counter() - tick)


if __name__ == "__main__":
    main()
