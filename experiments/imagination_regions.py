"""Which part of imagination moves the policy's actions: the arm, the rest of the scene, or the state.

Held-out windows of the world model's data (every ``--holdout-every``-th episode file, the files
the dynamics trainer holds out) are imagined open loop along their recorded actions. At every
step the policy's greedy translation is read on the rendered frame with the recorded proprio state
(the reference), and with the recorded state on:

* the imagined frame;
* **arm fixed**: the imagined frame with the arm's pixels taken from the rendered frame;
* **scene fixed**: the rendered frame with the arm's pixels taken from the imagined frame (only
  the arm is imagined);

and, with the world model's imagined proprio state in place of the recorded one:

* **state imagined**: the rendered frame (only the state is imagined);
* **frame and state**: the imagined frame, as the planner's follow-up policy reads it.

The arm's pixels are the union of the arm painted (``envs.arm_painter``, on the bare table) at the
recorded state and at the world model's imagined state, so an arm the model draws where its own
state puts it is swapped too. Where a task object stands in front of the arm, its pixels count as
the arm's. Per step ``l`` it reports each view's translation difference from the reference (mm,
with a standard error clustered by episode: windows of one episode overlap), the imagined end
effector's distance from the recorded one (cm), the mean pixel error inside and outside the arm's
pixels (0-255, over the windows that have such pixels) and their share of the frame. The split is
arm against everything else; it does not name which object.

Usage::

    python -m experiments.imagination_regions --threads 2 --out outputs/eval/imagination_regions
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments.imagination_gap import greedy_translation

VIEWS = ("imagined", "arm_fixed", "scene_fixed", "state_imagined", "frame_and_state")
WM_DATA = ["outputs/data/wm_expert_noisy", "outputs/data/wm_sft_t1", "outputs/data/wm_sft_greedy"]


def arm_pixels(painter, *state_sets: np.ndarray) -> np.ndarray:
    """Where the arm painted at any of ``state_sets`` (arrays ``(..., STATE_DIM)`` of one shape) covers the
    frame: bool ``(..., H, W, 1)``."""
    if not state_sets:
        raise ValueError("arm_pixels needs at least one set of states.")
    mask = None
    for arm_states in state_sets:
        painted = painter.paint(arm_states.reshape(-1, arm_states.shape[-1]))[1]
        painted = painted.reshape(arm_states.shape[:-1] + painted.shape[1:]).astype(bool)
        mask = painted if mask is None else mask | painted
    return mask[..., None]


def region_figures(model, policy, painter, images, states, actions, instructions, history=None) -> dict:
    """Per-step figures of ``W`` windows: ``images (W, L+1, H, W, 3)``, ``states (W, L+1, 7)``, ``actions (W, L, 7)``
    and ``history (W, 17)``, the step before each (``EpisodeArrays.history``; ``None``: zeros).

    Returns:
        ``{"<view>_mm": (W, L)}`` per window for each view of :data:`VIEWS`, ``state_error_cm``
        ``(W, L)`` (the imagined end effector's distance from the recorded one), and ``error_arm``,
        ``error_scene``, ``arm_share``: ``(L,)`` means over the windows.
    """
    import torch

    from sitcom_gym.world_model.dynamics import unroll

    n, length = actions.shape[:2]
    with torch.no_grad():
        imagined, imagined_states = unroll(model, model.frames_to_tensor(images[:, 0]),
                                           torch.from_numpy(states[:, 0]), torch.from_numpy(actions),
                                           history=None if history is None else torch.from_numpy(history))
    imagined = np.stack([model.tensor_to_frames(imagined[:, t]) for t in range(length)], 1)
    rendered, true_states, imagined_states = images[:, 1:], states[:, 1:], imagined_states.numpy()
    mask = arm_pixels(painter, true_states, imagined_states)
    views = {"imagined": (imagined, true_states), "arm_fixed": (np.where(mask, rendered, imagined), true_states),
             "scene_fixed": (np.where(mask, imagined, rendered), true_states),
             "state_imagined": (rendered, imagined_states), "frame_and_state": (imagined, imagined_states)}
    moved = {name: np.zeros((n, length)) for name in VIEWS}
    for w in range(n):  # one policy call per window (one instruction): the rendered frames, then each view
        frames = np.concatenate([rendered[w], *(views[name][0][w] for name in VIEWS)])
        frame_states = np.concatenate([true_states[w], *(views[name][1][w] for name in VIEWS)])
        translations = greedy_translation(policy, frames, frame_states, instructions[w]).reshape(
            1 + len(VIEWS), length, -1)
        for i, name in enumerate(VIEWS, start=1):
            moved[name][w] = 1000 * np.linalg.norm(translations[i] - translations[0], axis=-1)
    error = np.abs(imagined.astype(np.float32) - rendered).mean(-1, keepdims=True)  # (W, L, H, W, 1)

    def masked_mean(weights):  # per window over its pixels in ``weights``, then over the windows that have any
        count = weights.sum((2, 3, 4))
        per_window = (error * weights).sum((2, 3, 4)) / np.maximum(count, 1)
        return per_window.sum(0) / np.maximum((count > 0).sum(0), 1)

    return {**{f"{name}_mm": moved[name] for name in VIEWS},
            "state_error_cm": 100 * np.linalg.norm(imagined_states[..., :3] - true_states[..., :3], axis=-1),
            "error_arm": masked_mean(mask), "error_scene": masked_mean(~mask),
            "arm_share": (mask.sum((2, 3, 4)) / mask[0, 0].size).mean(0)}


def clustered_mean(per_window: np.ndarray, episodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over windows ``(W, L)`` per step, and its standard error over episode means (clustered)."""
    groups = [per_window[episodes == e].mean(0) for e in np.unique(episodes)]
    if len(groups) < 2:
        return per_window.mean(0), np.full(per_window.shape[1], np.nan)
    return per_window.mean(0), np.std(groups, axis=0, ddof=1) / np.sqrt(len(groups))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world-model", default="finetuned", help="'finetuned' (shipped) or a dynamics checkpoint")
    parser.add_argument("--policy", default="sft", help="'sft' or a VLA checkpoint")
    parser.add_argument("--data-dirs", nargs="+", default=WM_DATA, help="world-model episode folders")
    parser.add_argument("--holdout-every", type=int, default=10, help="every k-th episode file is held out")
    parser.add_argument("--windows", type=int, default=48, help="held-out windows drawn (>= 1)")
    parser.add_argument("--horizon", type=int, default=10, help="imagined steps per window (>= 1)")
    parser.add_argument("--domain", default="sim", help="visual domain of the painted arm")
    parser.add_argument("--seed", type=int, default=0, help="seed of the window draw")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default="outputs/eval/imagination_regions")
    args = parser.parse_args(argv)
    if args.windows < 1 or args.horizon < 1:
        parser.error(f"--windows and --horizon must be >= 1, got {args.windows} and {args.horizon}.")

    import torch

    from sitcom_gym.envs.arm_painter import ArmPainter
    from sitcom_gym.policies.adapters import load_policy
    from sitcom_gym.planning.imagined import load_world_model
    from sitcom_gym.world_model.data import dataset_files, load_episodes

    torch.set_num_threads(args.threads)
    model, policy = load_world_model(args.world_model), load_policy(args.policy)
    data = load_episodes(dataset_files(args.data_dirs, args.holdout_every, "heldout"), image_size=model.image_size,
                         min_steps=args.horizon)
    pairs = data.windows(args.horizon)
    if len(pairs) == 0:
        raise ValueError(f"No held-out episode of {args.data_dirs} has {args.horizon} steps.")
    pairs = pairs[np.random.default_rng(args.seed).choice(len(pairs), min(args.windows, len(pairs)), replace=False)]
    images, states, actions = data.gather(pairs, args.horizon)
    painter = ArmPainter(args.domain, model.image_size)
    figures = region_figures(model, policy, painter, images, states, actions, [data.instructions[e] for e, _ in pairs],
                             data.history(pairs))
    painter.close()

    for name in (*(f"{view}_mm" for view in VIEWS), "state_error_cm"):
        figures[name], figures[f"{name}_stderr"] = clustered_mean(figures[name], pairs[:, 0])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"world_model": args.world_model, "policy": args.policy, "data_dirs": args.data_dirs,
              "windows": len(pairs), "episodes": int(len(np.unique(pairs[:, 0]))), "horizon": args.horizon,
              "seed": args.seed, **{k: v.tolist() for k, v in figures.items()}}
    from sitcom_gym.atomic import atomic_write_text

    atomic_write_text(out / "results.json", json.dumps(report, indent=1))
    lines = [f"world model {args.world_model}, policy {args.policy}, {len(pairs)} held-out windows of "
             f"{report['episodes']} episodes; translation differences in mm (standard error clustered by episode); "
             f"the first three views read the recorded state, the last two the imagined one",
             "", "| l | imagined | arm fixed | scene fixed | state imagined | frame and state | end-effector error, cm "
             "| pixel error, arm | pixel error, rest | arm share |", "|---|---|---|---|---|---|---|---|---|---|"]
    for t in range(args.horizon):
        cells = " | ".join(f"{figures[n][t]:.2f} ({figures[f'{n}_stderr'][t]:.2f})"
                           for n in (*(f"{view}_mm" for view in VIEWS), "state_error_cm"))
        lines.append(f"| {t + 1} | {cells} | {figures['error_arm'][t]:.2f} | {figures['error_scene'][t]:.2f} | "
                     f"{figures['arm_share'][t]:.3f} |")
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    main()
