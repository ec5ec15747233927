"""Where a world model's one-step FID gap to copying lies: which pixels, and how near the arm's state must be.

Table 2 (``python -m sitcom_gym.world_model.evaluate``) compares the Inception statistics of a world
model's one-step predictions, and of the input frames (copying), with those of the true next frames.
This diagnostic draws the same held-out transitions (same folders, ``--holdout-every``,
``--transitions`` and ``--seed``) and reports the FID of:

* copying, and the model's prediction (Table 2's two figures);
* **the prediction with one region taken from the true frame**, for each of four disjoint regions:
  the arm (painted at the true and at the predicted next state, their union), its edge (the pixels
  one step around it), the rest of what moved (pixels whose true change exceeds 6/255 in a channel,
  grown by 2 px) and the static rest. How far the FID falls says how much of the gap lies there
  (FID is not additive: the falls need not sum to the gap);
* **the arm pasted** over the prediction, painted at the state ``true + alpha * (predicted - true)``
  for each of ``--alphas`` (every state dimension scaled alike: position, orientation and opening):
  1 is the model's own next state, 0 the true one. It says how much nearer the predicted state must
  be for a pasted arm to beat copying (the end effector's error at each alpha is reported);
* the true frame with the arm pasted at the true state: the painter's own mismatch with the rendered
  arm, the floor of any pasted arm.

Usage::

    python -m experiments.fid_regions --world-model finetuned --threads 2 --out outputs/eval/fid_regions
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments.imagination_regions import WM_DATA, arm_pixels

REGIONS = ("arm", "arm_edge", "moved_rest", "static")
MOVED_THRESHOLD = 6  # 0-255: a true change above this, in any channel, counts as motion


def _grow(mask: np.ndarray, pixels: int) -> np.ndarray:
    """``mask (N, H, W, 1)`` grown by ``pixels`` in every direction (a square structuring element)."""
    import cv2

    kernel = np.ones((2 * pixels + 1, 2 * pixels + 1), np.uint8)
    return np.stack([cv2.dilate(m[..., 0].astype(np.uint8), kernel) for m in mask]).astype(bool)[..., None]


def regions(painter, start, truth, true_states, predicted_states) -> dict[str, np.ndarray]:
    """The four disjoint regions of :data:`REGIONS`, bool ``(N, H, W, 1)`` each."""
    arm = arm_pixels(painter, true_states, predicted_states)
    edge = _grow(arm, 1) & ~arm
    changed = (np.abs(truth.astype(np.int16) - start.astype(np.int16)).max(-1, keepdims=True) > MOVED_THRESHOLD)
    moved = _grow(changed, 2) & ~arm & ~edge
    return {"arm": arm, "arm_edge": edge, "moved_rest": moved, "static": ~(arm | edge | moved)}


def paste_arm(painter, frames: np.ndarray, states: np.ndarray) -> np.ndarray:
    """``frames`` with the arm painted at ``states`` pasted over them."""
    rgb, mask = painter.paint(states)
    return np.where(mask.astype(bool)[..., None], rgb, frames)


def fid_rows(start, truth, predicted, true_states, predicted_states, painter, features,
             alphas=(0.0, 0.5, 1.0)) -> dict:
    """FID against ``truth`` of every row described in the module docstring.

    Args:
        start, truth, predicted: uint8 frames ``(N, H, W, 3)``: each transition's input frame, true next
            frame and the model's next frame.
        true_states, predicted_states: next proprio states ``(N, STATE_DIM)``, recorded and predicted.
        painter: paints the arm, ``paint(states) -> (rgb (N, H, W, 3), mask (N, H, W))``.
        features: frames -> ``(N, D)`` features (``metrics.InceptionFeatures`` for FID).
        alphas: where between the true (0) and the predicted (1) state the pasted arm is painted.

    Returns:
        ``{"rows": {name: {"fid", "l1_255"}}, "region_share": {region: share of the pixels}}``; the rows of
        a pasted arm also hold ``ee_error_mm``, the mean end-effector error of the state it is painted at.
    """
    from sitcom_gym.trainers.common import progress
    from sitcom_gym.world_model.metrics import frechet_distance

    masks = regions(painter, start, truth, true_states, predicted_states)
    frames = {"copy_input_frame": start, "model": predicted}
    for name, mask in masks.items():
        frames[f"model, true {name}"] = np.where(mask, truth, predicted)
    ee_error = {}
    for alpha in alphas:
        states = (true_states + alpha * (predicted_states - true_states)).astype(np.float32)
        name = f"model, arm pasted at alpha {alpha:g}"
        frames[name] = paste_arm(painter, predicted, states)
        ee_error[name] = float(1000 * np.linalg.norm(states[:, :3] - true_states[:, :3], axis=-1).mean())
    frames["true frame, arm pasted at the true state"] = paste_arm(painter, truth, true_states)
    real = features(truth)
    rows = {}
    for name, f in progress(frames.items(), total=len(frames), desc="FID of the composites"):
        rows[name] = {"fid": frechet_distance(real, features(f)),
                      "l1_255": float(np.abs(f.astype(np.float32) - truth).mean())}
        if name in ee_error:
            rows[name]["ee_error_mm"] = ee_error[name]
    return {"rows": rows, "region_share": {k: float(v.mean()) for k, v in masks.items()}}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world-model", default="finetuned", help="'finetuned' (shipped) or a dynamics checkpoint")
    parser.add_argument("--data-dirs", nargs="+", default=WM_DATA, help="world-model episode folders")
    parser.add_argument("--holdout-every", type=int, default=10, help="every k-th episode file is held out")
    parser.add_argument("--transitions", type=int, default=256, help="held-out transitions (Table 2's default)")
    parser.add_argument("--alphas", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0],
                        help="pasted arm's state between the true (0) and the predicted (1) next state")
    parser.add_argument("--domain", default="sim", help="visual domain of the painted arm")
    parser.add_argument("--seed", type=int, default=0, help="seed of the transition draw (Table 2's)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default="outputs/eval/fid_regions")
    args = parser.parse_args(argv)
    if args.transitions < 2:
        parser.error(f"--transitions must be >= 2 (FID needs two samples), got {args.transitions}.")
    bad = [alpha for alpha in args.alphas if not 0.0 <= alpha <= 1.0]
    if bad:
        parser.error(f"--alphas {bad[0]:g} is not between 0 (the true state) and 1 (the predicted one).")

    import torch

    from sitcom_gym.atomic import atomic_write_text
    from sitcom_gym.envs.arm_painter import ArmPainter
    from sitcom_gym.planning.imagined import load_world_model
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.evaluate import heldout_transitions, one_step_predictions
    from sitcom_gym.world_model.metrics import InceptionFeatures

    torch.set_num_threads(args.threads)
    model = load_world_model(args.world_model)
    data = load_episodes(dataset_files(args.data_dirs, args.holdout_every, "heldout"), image_size=model.image_size)
    pairs, imgs, states, actions = heldout_transitions(data, args.transitions, np.random.default_rng(args.seed))
    predicted, predicted_states = one_step_predictions(model, imgs[:, 0], states[:, 0], actions[:, 0],
                                                       data.history(pairs))
    painter = ArmPainter(args.domain, model.image_size)
    try:
        result = fid_rows(imgs[:, 0], imgs[:, 1], predicted, states[:, 1], predicted_states, painter,
                          InceptionFeatures(batch_size=32), args.alphas)
    finally:
        painter.close()

    report = {"world_model": args.world_model, "data_dirs": args.data_dirs, "transitions": len(pairs),
              "seed": args.seed, **result}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(report, indent=1))
    copy_fid = result["rows"]["copy_input_frame"]["fid"]
    lines = [f"world model {args.world_model}, {len(pairs)} held-out one-step transitions (seed {args.seed}); "
             f"region shares of the pixels: " + ", ".join(f"{k} {v:.3f}" for k, v in result["region_share"].items()),
             "", "| frames | FID | minus copying's | L1 (0-255) | end-effector error of the pasted arm, mm |",
             "|---|---:|---:|---:|---:|"]
    for name, row in result["rows"].items():
        error = f"{row['ee_error_mm']:.2f}" if "ee_error_mm" in row else ""
        lines.append(f"| {name} | {row['fid']:.2f} | {row['fid'] - copy_fid:+.2f} | {row['l1_255']:.3f} | {error} |")
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    main()
