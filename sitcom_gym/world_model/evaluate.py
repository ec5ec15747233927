"""Evaluate dynamics models on held-out sim episodes: Table 2, multi-step drift, true-vs-imagined strips.

Usage::

    python -m sitcom_gym.world_model.evaluate \\
        --model base=sitcom_gym/checkpoints/dynamics_base.pt \\
        --model finetuned=sitcom_gym/checkpoints/dynamics_finetuned.pt \\
        --model conv=outputs/runs/dynamics_conv/model.pt \\
        --data-dirs outputs/data/sim_mixed outputs/data/sim_expert --out outputs/eval/world_model

Writes to ``--out``: ``results.json``, ``results.md`` (Table 2 + drift table), ``drift.png``,
``strip.png`` (rows: true, then each model; columns: steps) and ``strip.mp4`` (true | imagined).

* **Table 2** (paper): FID and OFL of one-step predictions on ``--transitions`` held-out
  transitions, plus pixel L1. A "copy input frame" row (predict no change) is the floor
  any useful model must beat on OFL/L1.
* **Drift**: mean absolute pixel error (0-255) at step l = 1..``--horizon`` of open-loop
  rollouts (the model fed its own predictions and the recorded actions) from
  ``--drift-windows`` held-out windows.
* **Grasp resolution**: at every held-out step where the gripper command turns from open to
  close, each model is unrolled from that step's true frame along the recorded actions. At
  each of the next ``--grasp-steps`` steps its predicted finger opening says "closed on
  something" or "closed on nothing" (the perceived reward's rule,
  ``planning.perceived.closes_on_something``), and so does the recorded opening. Whether an
  imagined grasp holds is what both the planner's follow-up actions and the learned reward
  hinge on.

Held-out episodes follow the trainer's rule (every ``--holdout-every``-th file of each folder).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from sitcom_gym.world_model.data import dataset_files, load_episodes
from sitcom_gym.world_model.dynamics import DynamicsModel, unroll

COPY = "copy_input_frame"


def _parse_models(items: list[str]) -> dict[str, str]:
    models = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--model expects name=path, got {item!r}.")
        models[name] = path
    if not models:
        raise ValueError("Give at least one --model name=path.")
    return models


def _frames(imgs: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(imgs).permute(0, 3, 1, 2).float().div_(255.0)


def _to_uint8(frames: torch.Tensor) -> np.ndarray:
    return DynamicsModel.tensor_to_frames(frames)


@torch.no_grad()
def one_step_predictions(model: DynamicsModel, imgs, states, actions, history,
                         chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Next-frame and next-state predictions for a batch of held-out transitions (``history``: their
    previous steps): uint8 frames ``(N, H, W, 3)`` and proprio states ``(N, STATE_DIM)``."""
    frames, next_states = [], []
    for i in range(0, len(imgs), chunk):
        nxt, nxt_state = model.step(_frames(imgs[i:i + chunk]), torch.from_numpy(states[i:i + chunk]),
                                    torch.from_numpy(actions[i:i + chunk]), torch.from_numpy(history[i:i + chunk]))
        frames.append(_to_uint8(nxt))
        next_states.append(nxt_state.numpy())
    return np.concatenate(frames), np.concatenate(next_states)


def heldout_transitions(data, n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` one-step transitions drawn from ``data`` as Table 2 draws them: ``(pairs, imgs, states, actions)``,
    the frames and states ``(N, 2, ...)`` of each transition's two steps."""
    windows = data.windows(1)
    pairs = windows[rng.choice(len(windows), min(n, len(windows)), replace=False)]
    return (pairs, *data.gather(pairs, 1))


@torch.no_grad()
def open_loop(model: DynamicsModel, imgs0, states0, actions, history) -> np.ndarray:
    """uint8 frames (B, L, H, W, 3) of an open-loop rollout from the first frames (``history``: the step before)."""
    frames, _ = unroll(model, _frames(imgs0), torch.from_numpy(states0), torch.from_numpy(actions),
                       history=torch.from_numpy(history))
    b, l = frames.shape[:2]
    return _to_uint8(frames.reshape(b * l, *frames.shape[2:])).reshape(b, l, *imgs0.shape[1:])


def table2(models: dict, data, n: int, rng) -> dict:
    """FID, OFL and L1 of one-step predictions on ``n`` held-out transitions."""
    from sitcom_gym.world_model.metrics import InceptionFeatures, frechet_distance, optical_flow_loss

    pairs, imgs, states, actions = heldout_transitions(data, n, rng)
    start, true_next = imgs[:, 0], imgs[:, 1]
    features = InceptionFeatures(batch_size=32)
    real_feats = features(true_next)
    rows = {}
    preds = {COPY: start}
    for name, model in models.items():
        preds[name] = one_step_predictions(model, start, states[:, 0], actions[:, 0], data.history(pairs))[0]
    for name, pred in preds.items():
        t0 = time.perf_counter()
        rows[name] = {
            "fid": frechet_distance(real_feats, features(pred)),
            "ofl": optical_flow_loss(start, true_next, pred),
            "l1_255": float(np.abs(pred.astype(np.float32) - true_next).mean()),
            "seconds": time.perf_counter() - t0,
        }
        print(f"table2 {name}: {rows[name]}", flush=True)
    return {"transitions": len(pairs), "rows": rows}


def drift(models: dict, data, horizon: int, n_windows: int, rng) -> tuple[dict, dict]:
    """Per-step mean abs pixel error (0-255) of open-loop rollouts; also returns the rollouts."""
    windows = data.windows(horizon)
    if not len(windows):
        raise ValueError(f"No held-out episode has {horizon} steps for the drift evaluation.")
    pairs = windows[rng.choice(len(windows), min(n_windows, len(windows)), replace=False)]
    imgs, states, actions = data.gather(pairs, horizon)
    history = data.history(pairs)
    truth = imgs[:, 1:]
    errors, rollouts = {}, {"true": imgs}
    copy = np.repeat(imgs[:, :1], horizon, axis=1)
    for name, pred in [(COPY, copy)] + [(n, open_loop(m, imgs[:, 0], states[:, 0], actions, history)) for n, m in models.items()]:
        errors[name] = np.abs(pred.astype(np.float32) - truth).mean(axis=(0, 2, 3, 4)).tolist()
        rollouts[name] = pred
    return {"windows": len(pairs), "horizon": horizon, "per_step_l1_255": errors}, rollouts


@torch.no_grad()
def grasp_resolution(models: dict, data, steps: int) -> dict:
    """How often each model's imagined opening agrees with the recorded one after the gripper closes.

    Args:
        models: name -> dynamics model.
        data: held-out :class:`~sitcom_gym.world_model.data.EpisodeArrays`.
        steps: steps after each close command that are compared (the close's own result is step 0).

    Returns:
        ``{"events", "holds" (per step, the recorded share closed on something), "rows": {name:
        {"agreement", "false_grasp", "missed_grasp"}}}``, each a list over the steps.
    """
    from sitcom_gym.catalog import GRIPPER, OPENING
    from sitcom_gym.planning.perceived import closes_on_something

    events = [(e, t) for e, a in enumerate(data.actions) for t in range(1, len(a) - steps)
              if a[t, GRIPPER] < 0 <= a[t - 1, GRIPPER]]
    if not events:
        raise ValueError(f"No held-out episode closes its gripper with {steps} steps left to compare.")
    imgs = np.stack([data.images[e][t] for e, t in events])
    states0 = np.stack([data.states[e][t] for e, t in events]).astype(np.float32)
    actions = np.stack([data.actions[e][t:t + steps + 1] for e, t in events]).astype(np.float32)
    history = data.history(np.asarray(events).reshape(-1, 2))
    held = closes_on_something(np.stack([data.states[e][t + 1:t + steps + 2, OPENING] for e, t in events]))
    rows = {}
    for name, model in models.items():
        _, states = unroll(model, _frames(imgs), torch.from_numpy(states0), torch.from_numpy(actions),
                           history=torch.from_numpy(history))
        imagined = closes_on_something(states[..., OPENING].numpy())
        rows[name] = {"agreement": (imagined == held).mean(0).tolist(),
                      "false_grasp": (imagined & ~held).mean(0).tolist(),
                      "missed_grasp": (~imagined & held).mean(0).tolist()}
    return {"events": len(events), "holds": held.mean(0).tolist(), "rows": rows}


def save_drift_plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, errs in result["per_step_l1_255"].items():
        ax.plot(range(1, len(errs) + 1), errs, marker="o", ms=3, label=name,
                linestyle="--" if name == COPY else "-")
    ax.set_xlabel("rollout step l (open loop)")
    ax.set_ylabel("mean |pixel error| (0-255)")
    ax.set_title(f"World-model drift on {result['windows']} held-out sim windows")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def save_strip(rollouts: dict, path_png: Path, path_mp4: Path, window: int = 0, every: int = 2, scale: int = 2) -> None:
    """Rows: true frames then each model's imagined frames; columns: steps 0, every, 2*every..."""
    import cv2

    true = rollouts["true"][window]  # (L+1, H, W, 3), includes the start frame
    names = [n for n in rollouts if n not in ("true", COPY)]
    steps = list(range(0, len(true), every))
    rows = [np.concatenate([true[t] for t in steps], axis=1)]
    for name in names:
        imagined = np.concatenate([true[:1], rollouts[name][window]])  # step 0 is the given frame
        rows.append(np.concatenate([imagined[t] for t in steps], axis=1))
    strip = np.concatenate(rows, axis=0)
    strip = cv2.resize(strip, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(path_png), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    h, w = true.shape[1:3]
    writer = cv2.VideoWriter(str(path_mp4), cv2.VideoWriter_fourcc(*"mp4v"), 5,
                             (w * scale * (1 + len(names)), h * scale))
    for t in range(len(true)):
        frame = [true[t]] + [true[0] if t == 0 else rollouts[n][window][t - 1] for n in names]
        frame = cv2.resize(np.concatenate(frame, axis=1), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()


def to_markdown(result: dict) -> str:
    lines = [f"Table 2 ({result['table2']['transitions']} held-out one-step transitions)", "",
             "| model | FID | OFL (px) | L1 (0-255) |", "| --- | --- | --- | --- |"]
    for name, row in result["table2"]["rows"].items():
        lines.append(f"| {name} | {row['fid']:.2f} | {row['ofl']:.3f} | {row['l1_255']:.2f} |")
    d = result["drift"]
    names = list(d["per_step_l1_255"])
    lines += ["", f"Drift: mean |pixel error| (0-255) at open-loop step l ({d['windows']} held-out windows)", "",
              "| l | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for step in range(d["horizon"]):
        lines.append(f"| {step + 1} | " + " | ".join(f"{d['per_step_l1_255'][n][step]:.2f}" for n in names) + " |")
    g = result.get("grasp")
    if g:
        names = list(g["rows"])
        lines += ["", f"Grasp resolution: imagined vs recorded 'closed on something' after {g['events']} held-out "
                  f"close commands (agreement / false grasps / missed grasps)", "",
                  "| steps after the close | recorded holds | " + " | ".join(names) + " |",
                  "| --- | --- |" + " --- |" * len(names)]
        for step, holds in enumerate(g["holds"]):
            cells = [f"{r['agreement'][step]:.3f} / {r['false_grasp'][step]:.3f} / {r['missed_grasp'][step]:.3f}"
                     for r in g["rows"].values()]
            lines.append(f"| {step} | {holds:.3f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", action="append", default=[], help="name=checkpoint path (repeatable)")
    parser.add_argument("--data-dirs", nargs="+", default=["outputs/data/sim_mixed", "outputs/data/sim_expert"])
    parser.add_argument("--holdout-every", type=int, default=10)
    parser.add_argument("--transitions", type=int, default=256, help="held-out transitions for Table 2")
    parser.add_argument("--horizon", type=int, default=20, help="drift rollout length")
    parser.add_argument("--drift-windows", type=int, default=48)
    parser.add_argument("--grasp-steps", type=int, default=8,
                        help="steps after each held-out close command compared for grasp resolution (0: skip)")
    parser.add_argument("--strip-model", default=None, help="only this model in the strip (default: all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="outputs/eval/world_model")
    args = parser.parse_args(argv)
    if args.grasp_steps < 0:
        parser.error(f"--grasp-steps must be >= 0, got {args.grasp_steps}.")
    torch.set_num_threads(args.threads)

    paths = _parse_models(args.model)
    models = {name: DynamicsModel.from_checkpoint(path) for name, path in paths.items()}
    sizes = {m.image_size for m in models.values()}
    if len(sizes) != 1:
        raise ValueError(f"Models take different frame sizes {sorted(sizes)}; evaluate them separately.")
    files = dataset_files(args.data_dirs, args.holdout_every, "heldout")
    data = load_episodes(files, image_size=sizes.pop())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    result = {"models": paths, "heldout_episodes": len(data), "heldout_failures": int(sum(not s for s in data.success)),
              "data_dirs": args.data_dirs, "seed": args.seed}
    result["table2"] = table2(models, data, args.transitions, rng)
    result["drift"], rollouts = drift(models, data, args.horizon, args.drift_windows, rng)
    if args.grasp_steps > 0:
        result["grasp"] = grasp_resolution(models, data, args.grasp_steps)
    result["seconds"] = time.perf_counter() - t0
    save_drift_plot(result["drift"], out / "drift.png")
    strip_rollouts = rollouts if args.strip_model is None else \
        {k: v for k, v in rollouts.items() if k in ("true", args.strip_model)}
    save_strip(strip_rollouts, out / "strip.png", out / "strip.mp4")
    (out / "results.json").write_text(json.dumps(result, indent=1))
    (out / "results.md").write_text(to_markdown(result))
    print(to_markdown(result))
    return result


if __name__ == "__main__":
    main()
