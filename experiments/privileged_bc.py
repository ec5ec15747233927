"""Behaviour cloning from privileged object positions: how far the demonstrations take a policy
that does not have to find the objects in the image.

A diagnostic for the compact VLA (issue 3): the same demos, frame filters and 256-bin action
tokens as the SFT config (``--config``, read through ``trainers/vla_sft.py``), but the input is the proprio state, the true source and target
positions (replayed in the simulator), the offsets from the end effector to both and the task,
through an MLP. Its greedy success is a reference for what the VLA loses to localisation.

    python -m experiments.privileged_bc --config configs/vla_sft.yaml --steps 4000 --episodes 6
    python -m experiments.privileged_bc --seeds 91000 --episodes 8 --objects-from sft   # estimated positions
"""

from __future__ import annotations

import argparse

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START


def features(states, objects, instructions, tasks):
    onehot = np.zeros((len(states), len(tasks)), np.float32)
    onehot[np.arange(len(states)), [tasks.index(i) for i in instructions]] = 1
    ee = states[:, :3]
    return np.concatenate([states, objects, objects[:, :3] - ee, objects[:, 3:] - ee, onehot], 1).astype(np.float32)


class PrivilegedPolicy:
    """Greedy MLP policy reading the object positions from the env it acts in, or, with
    ``locator`` (a VLA policy with an object head), its estimates from the camera image."""

    def __init__(self, net, tokenizer, mean, std, tasks, locator=None):
        self.net, self.tokenizer, self.mean, self.std, self.tasks, self.env = net, tokenizer, mean, std, tasks, None
        self.locator = locator

    def reset(self):
        pass

    def objects(self, obs):
        import torch

        from sitcom_gym.data.replay import current_object_positions
        from sitcom_gym.planning.base import replicate_observation

        if self.locator is None:
            return current_object_positions(self.env)[None]
        images, words, _ = self.locator.encode_observations(replicate_observation(obs, 1))
        with torch.no_grad():
            estimate = self.locator.model.locate(images, words).numpy()
        return estimate * np.tile(self.locator.state_std[:3], 2) + np.tile(self.locator.state_mean[:3], 2)

    def act(self, obs):
        import torch

        objects = self.objects(obs)
        x = (features(obs["state"][None], objects, [obs["instruction"]], self.tasks) - self.mean) / self.std
        with torch.no_grad():
            tokens = self.net(torch.from_numpy(x)).reshape(1, 7, -1).argmax(-1).numpy()
        return self.tokenizer.decode(tokens)[0]


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/vla_sft.yaml", help="SFT config whose data and filters to use")
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--episodes", type=int, default=6, help="evaluation episodes per task and seed range")
    parser.add_argument("--seeds", type=int, nargs="+", default=[20000, VALIDATION_SEED_START],
                        help=f"first seeds of the evaluations (20000: the first training episodes' scenes; "
                             f"{VALIDATION_SEED_START}: validation seeds)")
    parser.add_argument("--objects-from", default=None,
                        help="evaluate with this VLA checkpoint's object-head estimates instead of the true positions")
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.policies.tokenizer import ActionTokenizer
    from sitcom_gym.trainers.common import parse_config
    from sitcom_gym.trainers.vla_sft import VLASFTConfig, evaluate_policy, load_frames, token_loss

    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = parse_config(VLASFTConfig, ["--config", args.config])
    frames = load_frames(cfg.data_dirs, cfg.episodes_per_task, cfg.max_seed, cfg.drop_noops, cfg.trim_idle_tail,
                         cfg.noop_translation, cfg.noop_rotation, cfg.gripper_lookahead, object_positions=True)
    tokenizer = ActionTokenizer.fit(frames.actions)
    tasks = sorted(set(frames.instructions))
    x = features(frames.states, frames.objects, frames.instructions, tasks)
    mean, std = x.mean(0), x.std(0) + 1e-3
    inputs, targets = torch.from_numpy((x - mean) / std), torch.from_numpy(tokenizer.encode(frames.actions))
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], 256), torch.nn.GELU(), torch.nn.Linear(256, 256),
                              torch.nn.GELU(), torch.nn.Linear(256, 7 * tokenizer.num_bins))
    optimizer = torch.optim.AdamW(net.parameters(), 1e-3)
    rng = np.random.default_rng(0)
    for step in range(args.steps):
        idx = torch.from_numpy(rng.integers(0, len(targets), 64))
        loss = token_loss(net(inputs[idx]).reshape(-1, 7, tokenizer.num_bins), targets[idx], cfg.label_sigma_bins)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    print(f"{len(targets)} frames of {frames.num_episodes} episodes, {args.steps} steps, final loss {loss.item():.3f}")

    locator = None
    if args.objects_from:
        from sitcom_gym.policies.adapters import load_policy

        locator = load_policy(args.objects_from)
    policy = PrivilegedPolicy(net.eval(), tokenizer, mean, std, tasks, locator)
    original_reset = WidowXEnv.reset

    def reset(env, *a, **k):  # the policy reads privileged positions from the env being evaluated
        policy.env = env
        return original_reset(env, *a, **k)

    WidowXEnv.reset = reset
    results = {}
    try:
        for first in args.seeds:
            result = results[first] = evaluate_policy(policy, episodes_per_task=args.episodes, first_seed=first,
                                                      show_progress=False)
            cells = "  ".join(f"{t}: {100 * result[t]['success']:.0f}% / {100 * result[t]['partial_success']:.0f}%"
                              for t in result if t != "mean")
            print(f"seeds {first}..: {cells}  mean: {100 * result['mean']['success']:.1f}% / "
                  f"{100 * result['mean']['partial_success']:.1f}% (success / partial)")
    finally:
        WidowXEnv.reset = original_reset
    return results


if __name__ == "__main__":
    main()
