"""How well the next proprio state follows from the current one: is (state, action) enough?

A world model without ``ConvFiLMConfig.history`` predicts the next proprio state from the current
state and action alone (one with it is handed each held-out transition's previous step). The
task env's controller tracks a commanded pose that the state does not hold, so the arm's
lag depends on what came before. This diagnostic fits the next state's change by least squares
on the training episodes of the world model's data, once from ``(state, action)``, once with
the previous action and the previous state change added, and once with also the position the
controller is told to reach (its target after the action minus the end effector, rebuilt from the
episode's first state and actions as the env integrates them), and reports the one-step error of
each fit, of two fixed rules and of the world model on the held-out episodes (every
``--holdout-every``-th file, the files the dynamics trainer holds out). Every transition with a
previous step counts, so the first step of each episode is left out. Standard errors are clustered
by held-out episode (its transitions are related).

Usage::

    python -m experiments.proprio_history --world-model finetuned --out outputs/eval/proprio_history
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments.imagination_regions import WM_DATA, clustered_mean
from sitcom_gym.world_model.history import controller_targets


def transitions(data, images: bool = True) -> dict:
    """Every step ``t >= 1`` of every episode: its episode index, frame (with ``images``), state, action,
    the previous action and state change, the controller's target minus the end effector before the
    action (the world model's history reads it) and after it (the fits read it;
    :func:`~sitcom_gym.world_model.history.controller_targets`), and the state change it leads to."""
    keys = ("episode", "image", "state", "action", "prev_action", "prev_change", "target_offset", "target_gap",
            "change")
    out = {k: [] for k in keys}
    for e, (frames, states, actions) in enumerate(zip(data.images, data.states, data.actions)):
        t = np.arange(1, len(actions))
        targets = controller_targets(states[0], actions)
        values = (np.full(len(t), e), frames[t] if images else None, states[t], actions[t], actions[t - 1],
                  states[t] - states[t - 1], targets[t] - states[t, :3], targets[t + 1] - states[t, :3],
                  states[t + 1] - states[t])
        for key, value in zip(keys, values):
            out[key].append(value)
    return {k: np.concatenate(v) for k, v in out.items() if images or k != "image"}


def design(rows: dict, history: bool, target: bool = False) -> np.ndarray:
    """Least-squares inputs: ``[state, action, 1]``, with ``history`` also the previous action and state change,
    with ``target`` also the controller's target minus the end effector."""
    parts = [rows["state"], rows["action"]] + ([rows["prev_action"], rows["prev_change"]] if history else [])
    parts += [rows["target_gap"]] if target else []
    return np.concatenate([*parts, np.ones((len(rows["state"]), 1))], axis=1).astype(np.float64)


MARKOV_FIT = "least squares on (state, action)"
HISTORY_FIT = "least squares with the previous action and state change"
TARGET_FIT = "least squares with the previous step and the controller's target"


def ee_errors(predicted_change: np.ndarray, true_change: np.ndarray) -> np.ndarray:
    """Per-transition end-effector position error (mm) of predicted state changes."""
    return 1000 * np.linalg.norm(predicted_change[:, :3] - true_change[:, :3], axis=1)


def errors(predicted_change: np.ndarray, true_change: np.ndarray, episodes: np.ndarray) -> dict:
    """Mean end-effector position error (mm) and finger-opening error of predicted state changes, each
    with its standard error clustered by ``episodes``."""
    out = {}
    for name, per_step in (("ee_mm", ee_errors(predicted_change, true_change)),
                           ("opening", np.abs(predicted_change[:, 6] - true_change[:, 6]))):
        mean, stderr = clustered_mean(per_step[:, None], episodes)
        out[name], out[f"{name}_stderr"] = float(mean[0]), float(stderr[0])
    return out


def predictions(train: dict, heldout: dict) -> dict:
    """Held-out state changes predicted by the fixed rules and by the least-squares fits (fitted on ``train``)."""
    commanded = np.zeros_like(heldout["change"])
    commanded[:, :3] = heldout["action"][:, :3]
    out = {"no change": np.zeros_like(heldout["change"]), "commanded translation": commanded}
    for name, history, target in ((MARKOV_FIT, False, False), (HISTORY_FIT, True, False), (TARGET_FIT, True, True)):
        weights = np.linalg.lstsq(design(train, history, target), train["change"], rcond=None)[0]
        out[name] = design(heldout, history, target) @ weights
    return out


def world_model_change(model, heldout: dict, batch: int = 256) -> np.ndarray:
    """A dynamics model's one-step state change from each held-out frame, state, action and previous step."""
    history = np.concatenate([heldout["prev_action"], heldout["prev_change"], heldout["target_offset"]], axis=1)
    predicted = np.concatenate([model.predict(heldout["image"][i:i + batch], heldout["state"][i:i + batch],
                                              heldout["action"][i:i + batch], history[i:i + batch])[1]
                                for i in range(0, len(heldout["state"]), batch)])
    return predicted - heldout["state"]


def paired_gap(first: np.ndarray, second: np.ndarray, heldout: dict) -> dict:
    """End-effector error of ``first`` minus that of ``second`` (mm), transition by transition, with its
    standard error clustered by episode."""
    difference = ee_errors(first, heldout["change"]) - ee_errors(second, heldout["change"])
    mean, stderr = clustered_mean(difference[:, None], heldout["episode"])
    return {"ee_mm": float(mean[0]), "ee_mm_stderr": float(stderr[0])}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world-model", default="finetuned",
                        help="'finetuned' (shipped), a dynamics checkpoint, or '' for the fits alone")
    parser.add_argument("--data-dirs", nargs="+", default=WM_DATA, help="world-model episode folders")
    parser.add_argument("--holdout-every", type=int, default=10, help="every k-th episode file is held out")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default="outputs/eval/proprio_history")
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.atomic import atomic_write_text
    from sitcom_gym.planning.imagined import load_world_model
    from sitcom_gym.world_model.data import dataset_files, load_episodes

    torch.set_num_threads(args.threads)
    model = load_world_model(args.world_model) if args.world_model else None
    size = model.image_size if model is not None else None
    splits = {split: transitions(load_episodes(dataset_files(args.data_dirs, args.holdout_every, split),
                                               image_size=size, min_steps=2), images=split == "heldout")
              for split in ("train", "heldout")}
    heldout = splits["heldout"]
    predicted = predictions(splits["train"], heldout)
    gaps = {f"{MARKOV_FIT} - {HISTORY_FIT}": paired_gap(predicted[MARKOV_FIT], predicted[HISTORY_FIT], heldout),
            f"{TARGET_FIT} - {HISTORY_FIT}": paired_gap(predicted[TARGET_FIT], predicted[HISTORY_FIT], heldout)}
    if model is not None:
        predicted[f"world model {args.world_model}"] = world_model_change(model, heldout)
        gaps[f"world model - {HISTORY_FIT}"] = paired_gap(predicted[f"world model {args.world_model}"],
                                                          predicted[HISTORY_FIT], heldout)
    rows = {name: errors(change, heldout["change"], heldout["episode"]) for name, change in predicted.items()}
    report = {"world_model": args.world_model, "data_dirs": args.data_dirs,
              "heldout_episodes": int(len(np.unique(heldout["episode"]))),
              "train_transitions": len(splits["train"]["state"]),
              "heldout_transitions": len(heldout["state"]), "rows": rows, "gaps": gaps}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(report, indent=1))
    lines = [f"next proprio state from the current one: {report['heldout_transitions']} held-out transitions of "
             f"{report['heldout_episodes']} episodes (fits on {report['train_transitions']}); standard errors "
             f"clustered by episode", "",
             "| predictor | end-effector error, mm (standard error) | opening error (standard error) |", "|---|---|---|"]
    lines += [f"| {name} | {row['ee_mm']:.2f} ({row['ee_mm_stderr']:.2f}) | {row['opening']:.4f} "
              f"({row['opening_stderr']:.4f}) |" for name, row in rows.items()]
    lines += ["", "| paired, transition by transition | end-effector error difference, mm (standard error) |",
              "|---|---|"] + [f"| {name} | {gap['ee_mm']:+.2f} ({gap['ee_mm_stderr']:.2f}) |" for name, gap in gaps.items()]
    atomic_write_text(out / "results.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    main()
