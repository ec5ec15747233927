"""Train the learned reward (``reward="learned"``): rank planning candidates like the oracle.

    python -m sitcom_gym.trainers.reward_candidates --out outputs/data/rank_train.npz ...
    python -m sitcom_gym.trainers.reward_ranker --config configs/reward_ranker.yaml

Reads top to bottom: config -> seeding -> data (candidate sets of
``trainers/reward_candidates.py`` on training seeds, rendered and imagined; decisions split
by episode seed into train/validation) -> features (the object head's estimates and the
proprio state, :func:`~sitcom_gym.planning.perceived.perception_features`, computed once)
-> model -> resume -> train loop (listwise cross-entropy against the softmax of the oracle
rewards, a pairwise logistic loss on clear pairs and a small Huber regression; periodic
validation; atomic checkpoints; metrics log) -> export.

A killed run resumes from ``out_dir/checkpoint.pt``; batches are drawn from ``seed + step``,
so a resumed run ends bit-identical to an uninterrupted one. The checkpoint records the
data (files, their SHA-256, decisions, seeds), the steps, the training time and device.
``--device`` and ``--precision`` say where the ranker trains (features and validation: CPU).

``reward="learned"`` scores with the task reward's formula and this ranker's grasp head
(``grasp_weight > 0``, as in ``configs/reward_ranker.yaml``): its validation metrics are
``val_SOURCE_formula_*``; ``val_SOURCE_*`` are those of the MLP's own score
(``RankerReward(scoring="mlp")``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import sys
import time
from pathlib import Path
from typing import ClassVar

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START, check_training_episodes
from sitcom_gym.trainers.common import (MetricsLog, RunConfig, atomic_write_bytes, check_ranges, config_changes,
                                        config_dict, cpu_copy, load_checkpoint, parse_config, progress, run_field,
                                        save_checkpoint, start_run)

RUN_KIND = "reward_ranker_run"
FRAME_SOURCES = ("rendered", "imagined")


@dataclasses.dataclass
class RankerTrainConfig(RunConfig):
    """Train the candidate ranker on planning candidate sets (rendered and imagined final states)."""

    RENAMED: ClassVar[dict[str, str]] = {"data": "data_files", "run_dir": "out_dir", "threads": "num_threads"}

    data_files: tuple[str, ...] = dataclasses.field(default=("outputs/data/rank_train.npz",), metadata={
        "help": "candidate-set files of trainers/reward_candidates.py (comma-separated)"})
    out_dir: str = run_field("out_dir", "outputs/runs/reward_ranker")
    export_path: str = dataclasses.field(default="", metadata={"help": "copy the final ranker checkpoint here"})
    locator: str = dataclasses.field(default="sft-imagination", metadata={
        "help": "VLA whose object head locates the objects"})
    frames: tuple[str, ...] = dataclasses.field(default=FRAME_SOURCES, metadata={
        "help": "which final frames to train on: rendered, imagined (comma-separated)"})
    max_seed: int = dataclasses.field(default=VALIDATION_SEED_START - 1, metadata={
        "help": f"ignore decisions of episodes seeded above this (validation seeds start at {VALIDATION_SEED_START})"})
    val_every_nth_seed: int = dataclasses.field(default=5, metadata={"help": "every n-th episode seed is validation"})
    steps: int = 3000
    sets_per_batch: int = 64
    lr: float = 3e-3
    weight_decay: float = 1e-4
    hidden: int = 64
    layers: int = 2
    set_context: bool = True
    dropout: float = 0.0
    list_temperature: float = dataclasses.field(default=0.05, metadata={
        "help": "temperature (reward units) of the oracle's softmax the listwise loss matches"})
    pair_weight: float = 1.0
    pair_scale: float = dataclasses.field(default=0.05, metadata={"help": "reward gap that counts as a clear order"})
    regression_weight: float = dataclasses.field(default=0.1, metadata={"help": "weight of the Huber regression"})
    grasp_weight: float = dataclasses.field(default=0.0, metadata={
        "help": "weight of an auxiliary grasped-or-not loss (label: the oracle reward holds a grasp bonus); "
                "reward=\"learned\" needs it > 0 (its grasp head)"})
    clear_gap: float = dataclasses.field(default=0.05, metadata={"help": "oracle spread of a clear decision"})
    eval_every: int = 500
    log_every: int = run_field("log_every", 100)
    num_threads: int = run_field("num_threads", 1)

    def validate(self) -> None:
        super().validate()
        if not self.data_files:
            raise ValueError("RankerTrainConfig.data_files needs at least one candidate-set file.")
        bad = [f for f in self.frames if f not in FRAME_SOURCES]
        if bad or not self.frames:
            raise ValueError(f"RankerTrainConfig.frames must be some of {FRAME_SOURCES}, got {list(self.frames)}.")
        if self.max_seed >= VALIDATION_SEED_START:
            raise ValueError(f"RankerTrainConfig.max_seed must stay below {VALIDATION_SEED_START} (validation and "
                             f"evaluation seeds), got {self.max_seed}.")
        check_ranges(self, at_least_one=("steps", "sets_per_batch", "val_every_nth_seed", "eval_every", "hidden",
                                         "layers"),
                     positive=("lr", "list_temperature", "pair_scale"),
                     non_negative=("pair_weight", "regression_weight", "weight_decay", "grasp_weight"))


# ---------------------------------------------------------------------- data
def decision_rollouts(data: dict, i: int, source: str):
    """The :class:`~sitcom_gym.planning.base.Rollouts` of decision ``i`` of a candidate file, as a
    planner hands them to a reward (no simulator): ``source`` ``"rendered"`` or ``"imagined"``."""
    from sitcom_gym.planning.base import Rollouts

    prefix = "wm_" if source == "imagined" else ""
    frames = data[f"{prefix}frames"][i]
    instruction = str(data["instructions"][i])
    trajectories = data.get(f"{prefix}state_trajectories")
    return Rollouts(initial_obs={"image": data["initial_images"][i], "state": data["initial_states"][i],
                                 "instruction": instruction},
                    actions=data[f"{prefix}actions"][i], states=None if trajectories is None else trajectories[i],
                    final_obs={"image": frames, "state": data["wm_states" if prefix else "final_states"][i],
                               "instruction": [instruction] * len(frames)})


def load_candidate_files(paths, max_seed: int, frames, trajectories: bool = False) -> tuple[dict, dict]:
    """Candidate files -> (arrays of the decisions with seed <= max_seed, a summary of the data).

    ``max_seed`` leaves out training seeds above it; a file holding a decision of a validation
    or evaluation seed is refused. With ``trajectories`` the files must also hold every plan
    step's proprio state.

    Raises:
        FileNotFoundError: a file is missing. ValueError: a file lacks what ``frames`` needs, holds
        validation or evaluation seeds, candidate counts differ, or no decision is left.
    """
    need = ["instructions", "seeds", "initial_images", "initial_states", "rewards", "frames", "final_states",
            "actions"] + (["wm_frames", "wm_rewards", "wm_states", "wm_actions"] if "imagined" in frames else [])
    if trajectories:
        need += ["state_trajectories"] + (["wm_state_trajectories"] if "imagined" in frames else [])
    parts, summary = [], {"files": []}
    for path in paths:
        if not Path(path).is_file():
            raise FileNotFoundError(f"Candidate file {path} does not exist (collect it with "
                                    f"python -m sitcom_gym.trainers.reward_candidates).")
        raw = dict(np.load(path))
        missing = [k for k in need if k not in raw]
        if missing:
            raise ValueError(f"Candidate file {path} lacks {missing} (collect it again with this code's "
                             f"trainers/reward_candidates.py; imagined frames need --world-model).")
        check_training_episodes(np.unique(raw["seeds"]), f"candidate file {path}")
        keep = raw["seeds"] <= max_seed
        parts.append({k: raw[k][keep] for k in need})
        summary["files"].append({"path": str(path), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
                                 "decisions": int(len(keep)), "used": int(keep.sum()),
                                 "dropped_above_max_seed": int((~keep).sum())})
    data = {k: np.concatenate([p[k] for p in parts]) for k in need}
    if not len(data["seeds"]):
        raise ValueError(f"No decisions with seed <= {max_seed} in {list(paths)}.")
    summary.update(decisions=int(len(data["seeds"])), candidates=int(data["rewards"].shape[1]),
                   seeds=[int(data["seeds"].min()), int(data["seeds"].max())],
                   tasks=sorted({str(t) for t in data["instructions"]}))
    return data, summary


def featurize(data: dict, locator, frames) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, list]]:
    """The decisions' features and perceptions, by frame source.

    Returns:
        ``(sets, perceptions)``: source -> ((S, n, F) features, (S, n) oracle rewards), and source
        -> the S :class:`~sitcom_gym.planning.perceived.Perception` they were computed from (for
        :func:`evaluate`).
    """
    from sitcom_gym.planning.perceived import perceive, perception_features

    sets, perceptions = {}, {}
    for source in frames:
        rewards = data["wm_rewards" if source == "imagined" else "rewards"]
        seen = [perceive(decision_rollouts(data, i, source), locator) for i in range(len(rewards))]
        sets[source] = (np.stack([perception_features(p) for p in seen]), rewards.astype(np.float32))
        perceptions[source] = seen
    return sets, perceptions


def grasp_bonus_of(instructions) -> np.ndarray:
    """(S,) the grasp bonus of each decision's task."""
    from sitcom_gym.planning.perceived import task_spec

    return np.array([task_spec(str(t)).grasp_bonus for t in instructions], np.float32)


def grasp_labels(rewards, bonus):
    """1 where an oracle reward holds the grasp bonus: grasped rewards lie in (bonus - 1.5, bonus + 1.5]
    (the bonus, minus twice a place distance under 0.75 m, plus 1 for a held grasp); ungrasped ones
    are <= 0 or carry the on-target bonus (>= 8)."""
    b = bonus[:, None]
    return ((rewards > b - 1.5) & (rewards <= b + 1.5)).float()


def listwise_loss(pred, target, temperature: float):
    """Cross-entropy between softmax(target / T) and softmax(pred / T) over each set."""
    import torch

    return -(torch.softmax(target / temperature, -1) * torch.log_softmax(pred / temperature, -1)).sum(-1).mean()


def evaluate(model, sets: dict, clear_gap: float, perceptions: dict | None = None) -> dict:
    """Agreement with the oracle on each frame source's validation sets (``model``: features -> scores).

    With ``perceptions`` (of :func:`featurize`) and a ranker with a grasp head, also the agreement
    of ``reward="learned"``'s scoring (``val_SOURCE_formula_*``: the formula with the grasp head).
    """
    import torch

    from sitcom_gym.planning.reward_ranker import agreement_metrics, formula_scores

    formula = perceptions is not None and model.config.grasp_head  # (the perceived reference passes none)
    metrics, keys = {}, ("clear", "clear_agreement", "gap_closed", "spearman")
    with torch.no_grad():
        for source, (feats, rewards) in sets.items():
            if formula:
                pred, logits = (t.numpy() for t in model.scores_and_grasp_logits(torch.from_numpy(feats)))
            else:
                pred = np.asarray(model(torch.from_numpy(feats)))
            m = agreement_metrics(rewards, pred, clear_gap)
            metrics.update({f"val_{source}_{k}": m[k] for k in keys})
            if formula:
                scores = [formula_scores(p, g) for p, g in zip(perceptions[source], logits, strict=True)]
                m = agreement_metrics(rewards, scores, clear_gap)
                metrics.update({f"val_{source}_formula_{k}": m[k] for k in keys[1:]})  # "clear" is the oracle's
    return metrics


def main(argv=None) -> dict:
    cfg = parse_config(RankerTrainConfig, argv)
    import torch

    from sitcom_gym.planning.perceived import ObjectLocator, feature_names
    from sitcom_gym.planning.reward_ranker import RankerConfig, RewardRanker
    from sitcom_gym.trainers.reward_model import pairwise_rank_loss

    context = start_run(cfg)
    run_dir = Path(cfg.out_dir)
    ckpt_path = run_dir / "checkpoint.pt"
    started = time.perf_counter()

    data, summary = load_candidate_files(cfg.data_files, cfg.max_seed, cfg.frames)
    locator = ObjectLocator.from_policy(cfg.locator)
    is_val = data["seeds"] % cfg.val_every_nth_seed == cfg.val_every_nth_seed - 1
    if is_val.all() or not is_val.any():
        raise ValueError(f"Need episode seeds for both training and validation (every {cfg.val_every_nth_seed}-th); "
                         f"the data has seeds {summary['seeds']}.")
    split = {name: {k: v[mask] for k, v in data.items()} for name, mask in (("train", ~is_val), ("val", is_val))}
    train_sets, _ = featurize(split["train"], locator, cfg.frames)
    val_sets, val_perceptions = featurize(split["val"], locator, cfg.frames)
    feats = np.concatenate([f for f, _ in train_sets.values()])
    rewards = np.concatenate([r for _, r in train_sets.values()])
    summary.update(train_decisions=int((~is_val).sum()), val_decisions=int(is_val.sum()),
                   frames=list(cfg.frames), feature_seconds=round(time.perf_counter() - started, 1))
    # The untrained reference: the perceived task reward (a feature column) on the same validation sets.
    column = feature_names().index("perceived_reward")
    reference = {f"perceived_{k}": v for k, v in evaluate(lambda x: x[..., column], val_sets, cfg.clear_gap).items()}
    summary["perceived_reward_on_validation"] = reference
    print(f"reward ranker: {len(feats)} train sets ({summary['train_decisions']} decisions x {list(cfg.frames)}), "
          f"{summary['val_decisions']} validation decisions", file=sys.stderr)

    instructions = tuple(sorted({str(t) for t in data["instructions"]}))
    model = RewardRanker(RankerConfig(features=feature_names(), instructions=instructions,
                                      image_size=locator.image_size, hidden=cfg.hidden, layers=cfg.layers,
                                      set_context=cfg.set_context, dropout=cfg.dropout,
                                      grasp_head=cfg.grasp_weight > 0))
    flat = feats.reshape(-1, feats.shape[-1])
    model.feature_mean.copy_(torch.from_numpy(flat.mean(0)))
    model.feature_std.copy_(torch.from_numpy(np.maximum(flat.std(0), 1e-3)))
    model.reward_mean.fill_(float(rewards.mean()))
    model.to(context.device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: 0.5 * (1 + math.cos(math.pi * min(s / cfg.steps, 1))))  # cosine decay
    step, elapsed = 0, 0.0
    if cfg.resume and ckpt_path.is_file():
        state = load_checkpoint(ckpt_path, expected_kind=RUN_KIND)
        changed = config_changes(state["config"], cfg, ignore=RunConfig.RESUMABLE | {"steps", "export_path", "eval_every"})
        if changed or state["data"]["files"] != summary["files"]:
            raise ValueError(f"{ckpt_path} belongs to a run with other settings {changed or ['data']}; "
                             f"use another out_dir.")
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        schedule.load_state_dict(state["schedule"])
        step, elapsed = int(state["step"]), float(state["train_seconds"])
        print(f"resumed from {ckpt_path} at step {step}", file=sys.stderr)
    log = MetricsLog(run_dir / "metrics.jsonl", resume_step=step if step else None)
    t0 = time.perf_counter()

    def save(at_step: int):
        save_checkpoint(ckpt_path, {"kind": RUN_KIND, "step": at_step, "config": config_dict(cfg), "data": summary,
                                    **context.record(),
                                    "train_seconds": elapsed + time.perf_counter() - t0,
                                    "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                                    "schedule": schedule.state_dict()})

    feats_t, rewards_t = torch.from_numpy(feats), torch.from_numpy(rewards)
    grasps_t = torch.from_numpy(np.concatenate([grasp_bonus_of(split["train"]["instructions"])] * len(cfg.frames)))
    metrics = {}
    bar = progress(total=cfg.steps, initial=step, desc="reward ranker")
    model.train()
    while step < cfg.steps:
        rng = np.random.default_rng(cfg.seed * 1_000_003 + step)
        torch.manual_seed(cfg.seed * 1_000_003 + step)  # dropout masks, so a resumed run draws the same
        pick = torch.from_numpy(rng.integers(0, len(feats), cfg.sets_per_batch))
        batch, target, grasps = context.to_device(feats_t[pick], rewards_t[pick], grasps_t[pick])
        with context.autocast():
            out = model.outputs(batch)
            pred = out[..., 0] + model.reward_mean
            loss = listwise_loss(pred, target, cfg.list_temperature)
            if cfg.pair_weight:
                loss = loss + cfg.pair_weight * pairwise_rank_loss(pred, target, cfg.pair_scale)
            if cfg.regression_weight:
                loss = loss + cfg.regression_weight * torch.nn.functional.smooth_l1_loss(pred, target, beta=0.1)
            if cfg.grasp_weight:
                grasped = grasp_labels(target, grasps)
                loss = loss + cfg.grasp_weight * torch.nn.functional.binary_cross_entropy_with_logits(out[..., 1],
                                                                                                     grasped)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        step += 1
        bar.update(1)
        if step % cfg.log_every == 0:
            log.log(step=step, loss=loss.item(), lr=schedule.get_last_lr()[0])
        if step % cfg.eval_every == 0 or step == cfg.steps:
            model.eval()
            metrics = evaluate(cpu_copy(model), val_sets, cfg.clear_gap, val_perceptions)
            log.log(step=step, **metrics)
            model.train()
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            save(step)
    bar.close()
    model.eval().cpu()  # the exported ranker holds CPU tensors, whatever the training device
    if not metrics:
        metrics = evaluate(model, val_sets, cfg.clear_gap, val_perceptions)
    train_seconds = elapsed + time.perf_counter() - t0
    final = run_dir / "reward_ranker.pt"
    save_checkpoint(final, model.checkpoint_state(locator.state_dict(), train_config=config_dict(cfg), data=summary,
                                                  steps=step, train_seconds=round(train_seconds, 1), metrics=metrics,
                                                  **context.record()))
    if cfg.export_path:
        atomic_write_bytes(cfg.export_path, final.read_bytes())
    print(f"reward ranker: {step} steps, {train_seconds:.0f} s: {metrics}; perceived reward: {reference}",
          file=sys.stderr)
    return metrics


if __name__ == "__main__":
    main()
