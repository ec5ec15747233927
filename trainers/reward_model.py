"""Train the learned reward model: frame + instruction -> the privileged task reward.

    python -m sitcom_gym.trainers.reward_model --config configs/reward_model.yaml

Reads top to bottom: config -> seeding -> data (every post-action frame of the episode
folders, labelled by the simulator's task reward; episodes split into train/validation)
-> model -> resume -> train loop (Huber loss on centred rewards, periodic validation,
atomic checkpoints, metrics log) -> export. A killed run resumes from
``out_dir/checkpoint.pt``; batches are drawn from ``seed + step`` so a resumed run sees
the same batches. Frames are blurred at random so imagined (world-model) frames, which
are smoother than rendered ones, stay in distribution. ``--device`` and ``--precision`` say
where the model trains (validation runs a CPU copy).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import VALIDATION_SEED_START, check_training_episodes
from sitcom_gym.planning.reward_model import RewardModelConfig
from sitcom_gym.trainers.common import (MetricsLog, RunConfig, atomic_write_bytes, check_ranges, config_dict,
                                        cpu_copy, load_checkpoint, parse_config, progress, run_field, save_checkpoint,
                                        start_run)

RUN_KIND = "reward_model_run"


def _model_defaults() -> RewardModelConfig:
    return RewardModelConfig(channels=24)


@dataclasses.dataclass
class RewardTrainConfig(RunConfig):
    """Train the image + instruction reward model on simulator-labelled frames of collected episodes."""

    data_dirs: tuple[str, ...] = dataclasses.field(default=("outputs/data/sim_mixed", "outputs/data/sim_expert"),
                                                   metadata={"help": "episode folders (comma-separated)"})
    out_dir: str = run_field("out_dir", "outputs/runs/reward_model")
    export_path: str = dataclasses.field(default="", metadata={"help": "copy the final model checkpoint here"})
    model: RewardModelConfig = dataclasses.field(default_factory=_model_defaults, metadata={
        "help": "architecture (image_size comes from the data)"})
    max_seed: int = dataclasses.field(default=VALIDATION_SEED_START - 1, metadata={
        "help": f"ignore episodes with a seed above this (< {VALIDATION_SEED_START}: validation and evaluation seeds "
                f"start there)"})
    val_every_nth_episode: int = dataclasses.field(default=10, metadata={"help": "every n-th episode is validation"})
    steps: int = 1500
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    blur_prob: float = dataclasses.field(default=0.5, metadata={"help": "probability of a random Gaussian blur"})
    candidate_data: str = dataclasses.field(default="", metadata={
        "help": "npz of planning candidate sets (trainers/reward_candidates.py) for a pairwise ranking loss"})
    rank_weight: float = dataclasses.field(default=1.0, metadata={"help": "weight of the ranking loss"})
    rank_sets: int = dataclasses.field(default=8, metadata={"help": "candidate sets per batch"})
    rank_scale: float = dataclasses.field(default=0.05, metadata={"help": "reward gap that counts as a clear order"})
    init_from: str = dataclasses.field(default="", metadata={"help": "reward-model checkpoint to fine-tune"})
    huber_beta: float = dataclasses.field(default=0.05, metadata={
        "help": "Huber transition in reward units: small, so fine differences before the grasp still count"})
    eval_every: int = 500

    def validate(self) -> None:
        super().validate()
        if not self.data_dirs:
            raise ValueError("RewardTrainConfig.data_dirs needs at least one episode folder.")
        if self.max_seed >= VALIDATION_SEED_START:
            raise ValueError(f"RewardTrainConfig.max_seed must be < {VALIDATION_SEED_START} (validation and "
                             f"evaluation seeds), got {self.max_seed}.")
        check_ranges(self, at_least_one=("steps", "batch_size", "val_every_nth_episode", "eval_every"),
                     positive=("lr", "huber_beta"))
        if not 0 <= self.blur_prob <= 1:
            raise ValueError(f"RewardTrainConfig.blur_prob must be in [0, 1], got {self.blur_prob}.")


@dataclasses.dataclass
class LabelledFrames:
    images: np.ndarray  # (N, H, W, 3) uint8, the frame after each action
    rewards: np.ndarray  # (N,) float32, the task reward of that frame's state
    instructions: list[str]
    episode: np.ndarray  # (N,) episode index of each frame


def load_labelled_frames(folders, max_seed: int, val_every: int) -> tuple[LabelledFrames, LabelledFrames]:
    """Post-action frames and their task rewards, split by episode into (train, validation).

    Episodes seeded above ``max_seed`` (a training seed) are left out; a folder holding an
    episode of a validation or evaluation seed is refused.

    Raises:
        FileNotFoundError: a folder is missing. ValueError: no episodes, mixed image sizes, or an
        episode from a validation or evaluation seed.
    """
    from sitcom_gym.data.episodes import list_episodes, read_episode, read_meta

    splits = {True: ([], [], [], []), False: ([], [], [], [])}
    count = 0
    for folder in folders:
        if not Path(folder).is_dir():
            raise FileNotFoundError(f"Episode folder {folder} does not exist.")
        paths = list_episodes(folder)
        check_training_episodes([read_meta(path).get("seed") for path in paths], f"episode folder {folder}")
        for path in paths:
            ep = read_episode(path)
            if int(ep.meta.get("seed", 0)) > max_seed or len(ep) == 0:
                continue
            images, rewards, texts, index = splits[count % val_every == val_every - 1]
            if images and ep.images.shape[1:] != images[0].shape[1:]:
                raise ValueError(f"Episode {path} has {ep.images.shape[1:]} images, others {images[0].shape[1:]}.")
            images.append(ep.images[1:])
            rewards.append(ep.rewards.astype(np.float32))
            texts += [ep.instruction] * len(ep)
            index.append(np.full(len(ep), count))
            count += 1
    if not splits[False][0] or not splits[True][0]:
        raise ValueError(f"Need episodes for both training and validation in {list(folders)} (found {count}).")
    return tuple(LabelledFrames(np.concatenate(i), np.concatenate(r), t, np.concatenate(e))
                 for i, r, t, e in (splits[False], splits[True]))


def augment(frames, blur_prob: float, rng: np.random.Generator):
    """Random Gaussian blur (sigma 0.3-1.2 px) on a fraction of a float (B, 3, H, W) batch."""
    import torchvision.transforms.functional as TF

    mask = rng.random(len(frames)) < blur_prob
    if mask.any():
        sigma = float(rng.uniform(0.3, 1.2))
        frames = frames.clone()
        frames[mask] = TF.gaussian_blur(frames[mask], kernel_size=5, sigma=sigma)
    return frames


@dataclasses.dataclass
class CandidateSets:
    frames: np.ndarray  # (S, n, H, W, 3) uint8 final frames of each decision's candidates
    rewards: np.ndarray  # (S, n) simulator task rewards
    instructions: list[str]


def load_candidate_sets(path: str, val_every: int) -> tuple[CandidateSets, CandidateSets]:
    """Candidate sets from ``trainers/reward_candidates.py``, split into (train, validation).

    Raises:
        FileNotFoundError: the file is missing. ValueError: it records no episode seeds, or some
        come from validation or evaluation seeds.
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"Candidate data {path} does not exist (collect it with "
                                f"python -m sitcom_gym.trainers.reward_candidates).")
    data = np.load(path)
    if "seeds" not in data:
        raise ValueError(f"Candidate data {path} records no episode seeds, so its seed split cannot be checked "
                         f"(collect it again with python -m sitcom_gym.trainers.reward_candidates).")
    check_training_episodes(np.unique(data["seeds"]), f"candidate data {path}")
    val = np.arange(len(data["rewards"])) % val_every == val_every - 1
    return tuple(CandidateSets(data["frames"][m], data["rewards"][m], [str(t) for t in data["instructions"][m]])
                 for m in (~val, val))


def pairwise_rank_loss(pred, target, scale: float):
    """Logistic loss on every pair of a set whose true rewards differ by more than ``scale`` / 5."""
    import torch

    dp = pred.unsqueeze(-1) - pred.unsqueeze(-2)  # (S, n, n)
    dt = target.unsqueeze(-1) - target.unsqueeze(-2)
    clear = dt > scale / 5
    if not clear.any():
        return pred.sum() * 0
    return torch.nn.functional.softplus(-dp[clear] / scale).mean()


def candidate_agreement(model, sets: CandidateSets) -> float:
    """Fraction of sets where the model's best candidate is one of the simulator's best."""
    hits = []
    for frames, rewards, text in zip(sets.frames, sets.rewards, sets.instructions):
        pred = model.predict(frames, text)
        hits.append(rewards[int(np.argmax(pred))] >= rewards.max() - 1e-9)
    return float(np.mean(hits)) if hits else float("nan")


def evaluate(model, data: LabelledFrames, rng_seed: int = 0, max_pairs: int = 4000) -> dict:
    """Validation error, and how often the model orders two frames of one episode like the task reward."""
    pred = np.concatenate([model.predict(data.images[i:i + 512], data.instructions[i:i + 512])
                           for i in range(0, len(data.images), 512)])
    rng = np.random.default_rng(rng_seed)
    a = rng.integers(0, len(pred), max_pairs * 4)
    b = np.clip(a + rng.integers(-20, 21, len(a)), 0, len(pred) - 1)
    keep = (data.episode[a] == data.episode[b]) & (np.abs(data.rewards[a] - data.rewards[b]) > 0.05)
    a, b = a[keep][:max_pairs], b[keep][:max_pairs]
    same_sign = np.sign(pred[a] - pred[b]) == np.sign(data.rewards[a] - data.rewards[b])
    order = float(np.mean(same_sign)) if len(a) else float("nan")
    return {"val_mae": float(np.mean(np.abs(pred - data.rewards))), "val_pair_order_accuracy": float(order),
            "val_pairs": int(len(a))}


def main(argv=None) -> dict:
    cfg = parse_config(RewardTrainConfig, argv)
    import torch

    from sitcom_gym.planning.reward_model import RewardModel, hash_words

    context = start_run(cfg)
    run_dir = Path(cfg.out_dir)
    ckpt_path = run_dir / "checkpoint.pt"

    train, val = load_labelled_frames(cfg.data_dirs, cfg.max_seed, cfg.val_every_nth_episode)
    print(f"reward model: {len(train.images)} train / {len(val.images)} val frames", file=sys.stderr)

    model = RewardModel(dataclasses.replace(cfg.model, image_size=int(train.images.shape[1])))
    # Centred but not rescaled: rescaling by the std (~5, from the on-target bonus) would make the
    # pre-grasp differences (tenths of a unit), which rank most candidates, vanish from the loss.
    model.reward_mean.fill_(float(train.rewards.mean()))
    if cfg.init_from:
        from sitcom_gym.planning.reward_model import load_reward_model

        model.load_state_dict(load_reward_model(cfg.init_from).state_dict())
    model.to(context.device)
    sets, val_sets = load_candidate_sets(cfg.candidate_data, 5) if cfg.candidate_data else (None, None)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: 0.5 * (1 + math.cos(math.pi * min(s / cfg.steps, 1))))  # cosine decay
    step = 0
    if cfg.resume and ckpt_path.is_file():
        state = load_checkpoint(ckpt_path, expected_kind=RUN_KIND)
        saved = state["config"]
        if saved.get("data_dirs") != list(cfg.data_dirs) or saved.get("model") != config_dict(cfg)["model"]:
            raise ValueError(f"{ckpt_path} belongs to a run on other data/architecture; use another out_dir.")
        model.load_state_dict(state["model"])  # the checkpoint was loaded to the CPU, whatever its device
        optimizer.load_state_dict(state["optimizer"])
        schedule.load_state_dict(state["schedule"])
        step = int(state["step"])
        print(f"resumed from {ckpt_path} at step {step}", file=sys.stderr)
    log = MetricsLog(run_dir / "metrics.jsonl", resume_step=step if step else None)

    def save(at_step: int):
        save_checkpoint(ckpt_path, {"kind": RUN_KIND, "step": at_step, "config": config_dict(cfg), **context.record(),
                                    "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                                    "schedule": schedule.state_dict()})

    metrics = {}
    bar = progress(total=cfg.steps, initial=step, desc="reward model")
    model.train()
    while step < cfg.steps:
        rng = np.random.default_rng(cfg.seed * 1_000_003 + step)
        idx = rng.integers(0, len(train.images), cfg.batch_size)
        frames = augment(model.frames_to_tensor(train.images[idx]), cfg.blur_prob, rng)
        ids, offsets = hash_words([train.instructions[i] for i in idx], model.config.text_buckets)
        frames, ids, offsets, rewards = context.to_device(frames, ids, offsets, torch.as_tensor(train.rewards[idx]))
        with context.autocast():
            target = (rewards - model.reward_mean) / model.reward_std
            loss = torch.nn.functional.smooth_l1_loss(model(frames, ids, offsets), target, beta=cfg.huber_beta)
        if sets is not None:  # rank the candidates of whole planning decisions
            pick = rng.integers(0, len(sets.rewards), cfg.rank_sets)
            k = sets.frames.shape[1]
            cand = augment(model.frames_to_tensor(sets.frames[pick].reshape(-1, *sets.frames.shape[2:])),
                           cfg.blur_prob, rng)
            cids, coffsets = hash_words([sets.instructions[i] for i in pick for _ in range(k)],
                                        model.config.text_buckets)
            cand, cids, coffsets, cand_rewards = context.to_device(cand, cids, coffsets,
                                                                   torch.as_tensor(sets.rewards[pick]))
            with context.autocast():
                pred = model(cand, cids, coffsets).reshape(len(pick), k)
                loss = loss + cfg.rank_weight * pairwise_rank_loss(pred, cand_rewards, cfg.rank_scale)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        schedule.step()
        step += 1
        bar.update(1)
        if step % cfg.log_every == 0:
            log.log(step=step, loss=loss.item(), lr=schedule.get_last_lr()[0])
            bar.set_postfix(loss=f"{loss.item():.4f}")
        if step % cfg.eval_every == 0 or step == cfg.steps:
            metrics = evaluate(cpu_copy(model), val)
            if val_sets is not None:
                metrics["val_candidate_agreement"] = candidate_agreement(cpu_copy(model), val_sets)
            log.log(step=step, **metrics)
            model.train()
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            save(step)
    bar.close()
    model.cpu()  # the exported model holds CPU tensors, whatever the training device
    if not metrics:
        metrics = evaluate(model, val)
    final = run_dir / "reward_model.pt"
    save_checkpoint(final, model.checkpoint_state(train_config=config_dict(cfg), metrics=metrics,
                                                  train_frames=len(train.images), val_frames=len(val.images),
                                                  **context.record()))
    if cfg.export_path:
        atomic_write_bytes(cfg.export_path, final.read_bytes())
    print(f"reward model: {metrics}", file=sys.stderr)
    return metrics


if __name__ == "__main__":
    main()
