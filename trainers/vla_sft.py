"""Supervised fine-tuning of the compact VLA: cross-entropy over the 7 discretised action tokens.

The paper's two baselines, one config each::

    python -m sitcom_gym.trainers.vla_sft --config configs/vla_base.yaml   # bridge-domain demos only
    python -m sitcom_gym.trainers.vla_sft --config configs/vla_sft.yaml    # base fine-tuned on 100 sim demos

Reads top to bottom: config -> seeding -> data (episodes -> frames, tokenizers, statistics)
-> model (fresh from ``model``, or ``init_from``) -> resume -> model inputs -> train loop
(periodic env evaluation, atomic checkpoints, metrics log) -> export of the policy checkpoint.
A killed run resumes from ``out_dir/checkpoint.pt``; batches are drawn from ``seed + step`` so
a resumed run sees the same batches as an uninterrupted one. ``--evaluate-checkpoint X`` only
evaluates. The architecture is the nested ``model`` config (``--model.d-model 128``).

``--device`` and ``--precision`` say where the model trains (the env evaluations run a CPU copy).
Data parallel: ``torchrun --nproc_per_node N -m sitcom_gym.trainers.vla_sft ...`` splits every
global batch of ``batch_size`` frames into N shards, one per process, so N processes follow the
data order of one and a run may resume with another N; process 0 evaluates and writes the files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import (EPISODE_STEPS, EVALUATION_SEED_START, TASK_MODULES, VALIDATION_SEED_START,
                                check_training_episodes, check_training_seeds)
from sitcom_gym.policies.vla import VLAConfig
from sitcom_gym.trainers.common import (MetricsLog, RunConfig, RunContext, atomic_write_bytes, atomic_write_text,
                                        check_ranges, config_changes, config_dict, cpu_copy, load_checkpoint,
                                        main_process, optimizer_step, parse_config, progress, run_field,
                                        save_checkpoint, start_run)

ALL_TASKS = TASK_MODULES
RUN_KIND = "vla_sft_run"
OBJECT_LOSSES = {"smooth_l1": "smooth_l1_loss", "l1": "l1_loss"}  # names in torch.nn.functional
# Fields a resumed run may change; any other difference means a different run.
RESUMABLE_CHANGES = RunConfig.RESUMABLE | {"steps", "eval_every", "eval_episodes_per_task", "eval_tasks", "export_path",
                                           "evaluate_checkpoint", "final_eval_episodes", "eval_seed"}


def _model_defaults() -> VLAConfig:
    return VLAConfig(max_words=12)


@dataclasses.dataclass
class VLASFTConfig(RunConfig):
    """Train (or fine-tune) the compact VLA on episode folders with cross-entropy over action tokens."""

    # -- what to train on, where to write
    data_dirs: tuple[str, ...] = dataclasses.field(default=("outputs/data/bridge_expert",),
                                                   metadata={"help": "episode folders (comma-separated)"})
    out_dir: str = run_field("out_dir", "outputs/runs/vla_base")
    export_path: str = dataclasses.field(default="", metadata={"help": "copy the final policy checkpoint here"})
    init_from: str = dataclasses.field(default="", metadata={"help": "policy checkpoint to fine-tune (SFT)"})
    refit_action_stats: bool = dataclasses.field(default=True, metadata={
        "help": "with init_from: recompute the action 1st/99th percentiles on this data (OpenVLA per-dataset stats)"})
    # -- the model (a fresh policy; image_size, vocab_size and object_head come from the data and object_loss_weight)
    model: VLAConfig = dataclasses.field(default_factory=_model_defaults, metadata={
        "help": "architecture of a fresh policy (ignored with init_from)"})
    # -- which frames
    episodes_per_task: int = dataclasses.field(default=0, metadata={"help": "use at most this many episodes per task (0: all)"})
    drop_noops: bool = dataclasses.field(default=False, metadata={
        "help": "drop no-op transitions (robot still, gripper command unchanged), as OpenVLA filters its data"})
    noop_translation: float = dataclasses.field(default=1e-3, metadata={
        "help": "with drop_noops: translation (m) below which a step counts as still (raise it above action noise)"})
    noop_rotation: float = dataclasses.field(default=1e-2, metadata={
        "help": "with drop_noops: rotation (rad) below which a step counts as still"})
    trim_idle_tail: bool = dataclasses.field(default=False, metadata={
        "help": "drop each episode's idle tail (after its last move > 1 cm or gripper change)"})
    gripper_lookahead: int = dataclasses.field(default=0, metadata={
        "help": "label each step's gripper with the demonstrator's command this many steps later"})
    max_seed: int = dataclasses.field(default=VALIDATION_SEED_START - 1, metadata={
        "help": f"ignore episodes with a seed above this ({VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1} "
                f"validate, >= {EVALUATION_SEED_START} evaluate)"})
    # -- optimisation
    steps: int = dataclasses.field(default=3000, metadata={"help": "optimizer steps"})
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 0.01
    label_sigma_bins: float = dataclasses.field(default=0.0, metadata={
        "help": "std (in bins) of a Gaussian soft target around the true action bin; 0: one-hot"})
    warmup_steps: int = 100
    grad_clip: float = 1.0
    shift_augment: int = dataclasses.field(default=4, metadata={"help": "random-shift augmentation in pixels"})
    # -- the auxiliary object head
    object_loss_weight: float = dataclasses.field(default=0.0, metadata={
        "help": "weight of the auxiliary loss on the object head (source/target positions from a simulator "
                "replay of each episode); > 0 adds the head (needs model.keypoints), 0: no head"})
    object_data_dirs: tuple[str, ...] = dataclasses.field(default=(), metadata={
        "help": "with object_loss_weight: extra episode folders whose frames train only the object head (their "
                "actions are not imitated), e.g. policy rollouts"})
    object_batch_size: int = dataclasses.field(default=32, metadata={"help": "frames of object_data_dirs per step"})
    object_pretrain_steps: int = dataclasses.field(default=0, metadata={
        "help": "with object_loss_weight: first train the object head alone (locate: the two first convolutions, "
                "keypoints and head) for this many steps of batch_size demo + object_batch_size object_data_dirs "
                "frames; then the SFT steps"})
    object_loss: str = dataclasses.field(default="smooth_l1", metadata={
        "help": "'smooth_l1' or 'l1', in normalised-state units"})
    # -- evaluation in the env
    eval_every: int = dataclasses.field(default=1000, metadata={"help": "evaluate in the env every N steps (0: never)"})
    eval_episodes_per_task: int = 2
    eval_tasks: tuple[str, ...] = ALL_TASKS
    eval_domain: str = "sim"
    eval_seed: int = dataclasses.field(default=EVALUATION_SEED_START, metadata={
        "help": f"first seed of the final evaluation (>= {EVALUATION_SEED_START}, the project's evaluation seeds)"})
    val_seed: int = dataclasses.field(default=VALIDATION_SEED_START, metadata={
        "help": f"first seed of the periodic evaluation during training ({VALIDATION_SEED_START}-"
                f"{EVALUATION_SEED_START - 1}: validation, so choices made while training never see the evaluation "
                f"seeds)"})
    final_eval_episodes: int = dataclasses.field(default=0, metadata={"help": "episodes per task of a final evaluation"})
    # -- bookkeeping (and RunConfig's run fields)
    evaluate_checkpoint: str = dataclasses.field(default="", metadata={
        "help": "only evaluate this policy checkpoint (or 'base'/'sft') for final_eval_episodes per task"})

    def validate(self) -> None:
        super().validate()
        if not self.data_dirs and not self.evaluate_checkpoint:
            raise ValueError("VLASFTConfig.data_dirs needs at least one episode folder.")
        check_ranges(self, at_least_one=("steps", "batch_size"), positive=("lr",))
        unknown = sorted(set(self.eval_tasks) - set(ALL_TASKS))
        if unknown:
            raise ValueError(f"Unknown eval task(s) {unknown}; choose from {list(ALL_TASKS)}.")
        if self.eval_seed < EVALUATION_SEED_START:
            raise ValueError(f"eval_seed must be >= {EVALUATION_SEED_START} (training data uses seeds < "
                             f"{EVALUATION_SEED_START}), got {self.eval_seed}.")
        if not VALIDATION_SEED_START <= self.val_seed < EVALUATION_SEED_START - self.eval_episodes_per_task:
            raise ValueError(f"val_seed must leave its episodes within {VALIDATION_SEED_START}-"
                             f"{EVALUATION_SEED_START - 1}, got {self.val_seed}.")
        if self.object_loss not in OBJECT_LOSSES:
            raise ValueError(f"VLASFTConfig.object_loss must be one of {sorted(OBJECT_LOSSES)}, got {self.object_loss!r}.")
        if self.object_pretrain_steps and self.object_loss_weight <= 0:
            raise ValueError("object_pretrain_steps trains the object head: set object_loss_weight > 0.")
        if self.object_data_dirs and self.object_loss_weight <= 0:
            raise ValueError("object_data_dirs is only used by the object loss: set object_loss_weight > 0.")
        if self.model.object_head:
            raise ValueError("model.object_head is set from object_loss_weight > 0; leave it unset.")
        if self.max_seed >= VALIDATION_SEED_START:
            raise ValueError(f"max_seed must be < {VALIDATION_SEED_START} (validation and evaluation seeds), "
                             f"got {self.max_seed}.")


# ---------------------------------------------------------------------- data
@dataclasses.dataclass
class Frames:
    """Every (observation, action) pair of a dataset, in memory."""

    images: np.ndarray  # (N, H, W, 3) uint8
    states: np.ndarray  # (N, 7) float32
    actions: np.ndarray  # (N, 7) float32
    instructions: list[str]  # one per frame
    num_episodes: int
    objects: np.ndarray | None = None  # (N, 6) source and target positions, with object_positions=True


NOOP_GRIPPER_MOTION = 1e-2  # change of the gripper opening (fraction) below which the fingers are still


def noop_mask(episode, translation: float = 1e-3, rotation: float = 1e-2) -> np.ndarray:
    """True for transitions that change nothing: a move below ``translation`` (m) and ``rotation``
    (rad), the same gripper command as the step before, and fingers that do not move. An expert
    idles or inches like this while it waits (arrival tests, the end of the task); kept in the data,
    such frames are a fixed point where a greedy imitator stands still (OpenVLA drops no-ops)."""
    a, s = episode.actions, episode.states
    previous_gripper = np.concatenate([[np.nan], a[:-1, 6]])
    return ((np.linalg.norm(a[:, :3], axis=1) < translation) & (np.linalg.norm(a[:, 3:6], axis=1) < rotation)
            & (a[:, 6] == previous_gripper) & (np.abs(np.diff(s[:, 6])) < NOOP_GRIPPER_MOTION))


IDLE_TAIL_TRANSLATION = 0.01  # m: well above the noisy expert's per-step noise (2.5 mm per axis)


def idle_tail_mask(episode) -> np.ndarray:
    """True for the transitions after an episode's last real move (translation > 1 cm or a gripper
    command change): the demonstrator waiting for the episode to end. Unlike :func:`noop_mask` this
    also finds the idle tail of demonstrations with action noise."""
    a = episode.actions
    gripper_change = np.concatenate([[True], a[1:, 6] != a[:-1, 6]])
    active = np.flatnonzero((np.linalg.norm(a[:, :3], axis=1) > IDLE_TAIL_TRANSLATION) | gripper_change)
    mask = np.zeros(len(a), bool)
    mask[(active[-1] + 1 if len(active) else 0):] = True
    return mask


def gripper_lookahead_actions(actions: np.ndarray, steps: int) -> np.ndarray:
    """Actions whose gripper entry is the command ``steps`` later (the last one at the end).

    A demonstrator closes (or opens) its gripper when an arrival test passes; the frames just
    before look the same, so a greedy imitator waits there forever. Labelling them with the
    coming command makes the imitator act on arrival (like predicting an action chunk)."""
    if steps <= 0 or len(actions) == 0:
        return actions
    relabeled = actions.copy()
    ahead = np.minimum(np.arange(len(actions)) + steps, len(actions) - 1)
    relabeled[:, 6] = actions[ahead, 6]
    return relabeled


def load_frames(folders, episodes_per_task: int = 0, max_seed: int = VALIDATION_SEED_START - 1,
                drop_noops: bool = False, trim_idle_tail: bool = False, noop_translation: float = 1e-3,
                noop_rotation: float = 1e-2, gripper_lookahead: int = 0, object_positions: bool = False,
                replay_workers: int = 1) -> Frames:
    """Reads episode folders into frames (the observation before each action).

    The imitated action is the recorded one, or the labeller's where an episode has
    ``expert_actions`` (DAgger); the no-op, idle-tail and lookahead rules apply to it alike.

    With ``object_positions`` each frame also gets the objects' positions, replayed in the
    simulator (:func:`sitcom_gym.data.replay.cached_object_positions`) where the folders'
    caches lack them, first in ``replay_workers`` processes (:func:`~sitcom_gym.data.replay.fill_caches`).

    Episodes seeded above ``max_seed`` are left out; ``max_seed`` itself must be a training
    seed, and a folder holding an episode of a validation or evaluation seed is refused.

    Raises:
        FileNotFoundError: a folder is missing.
        ValueError: no episodes, episodes of different image sizes, ``max_seed`` >= 90000, or an
            episode from a validation or evaluation seed.
    """
    from sitcom_gym.data.episodes import list_episodes, read_episode, read_meta
    from sitcom_gym.data.replay import cached_object_positions, fill_caches

    check_training_seeds(0, max_seed, f"load_frames(max_seed={max_seed})")
    selected, per_task = [], {}
    for folder in folders:
        paths = list_episodes(folder)
        metas = [read_meta(path) for path in paths]
        check_training_episodes([meta.get("seed") for meta in metas], f"episode folder {folder}")
        for path, meta in zip(paths, metas):
            task = meta["task"] if "task" in meta else read_episode(path).instruction
            if int(meta.get("seed", 0)) > max_seed:
                continue
            if episodes_per_task and per_task.get(task, 0) >= episodes_per_task:
                continue
            per_task[task] = per_task.get(task, 0) + 1
            selected.append(path)
    if object_positions:  # only the selected episodes are replayed
        fill_caches(folders, workers=replay_workers, episodes=selected)
    images, states, actions, instructions, objects = [], [], [], [], []
    for path in selected:
        ep = read_episode(path)
        if ep.expert_actions is not None:  # a DAgger episode: imitate its labels, under the demos' conventions
            ep = dataclasses.replace(ep, actions=ep.expert_actions)
        if images and ep.images.shape[1:] != images[0].shape[1:]:
            raise ValueError(f"Episode {path} has {ep.images.shape[1:]} images, others {images[0].shape[1:]}.")
        keep = np.ones(len(ep), bool)
        if drop_noops:
            keep &= ~noop_mask(ep, noop_translation, noop_rotation)
        if trim_idle_tail:
            keep &= ~idle_tail_mask(ep)
        images.append(ep.images[:-1][keep])
        states.append(ep.states[:-1][keep])
        actions.append(gripper_lookahead_actions(ep.actions, gripper_lookahead)[keep])
        instructions += [ep.instruction] * int(keep.sum())
        if object_positions:
            objects.append(cached_object_positions(path, ep)[:-1][keep])
    if not images:
        raise ValueError(f"No episodes found in {list(folders)}.")
    return Frames(np.concatenate(images), np.concatenate(states).astype(np.float32),
                  np.concatenate(actions).astype(np.float32), instructions, sum(per_task.values()),
                  np.concatenate(objects) if object_positions else None)


def random_shift(images, pad: int, rng: np.random.Generator):
    """DrQ-style augmentation: replicate-pad by ``pad`` pixels and crop back at a random offset."""
    import torch

    if pad <= 0:
        return images
    b, _, h, w = images.shape
    padded = torch.nn.functional.pad(images, (pad, pad, pad, pad), mode="replicate")
    dx, dy = rng.integers(0, 2 * pad + 1, size=(2, b))
    return torch.stack([padded[i, :, dy[i]:dy[i] + h, dx[i]:dx[i] + w] for i in range(b)])


# ---------------------------------------------------------------------- model
def build_policy(cfg: VLASFTConfig, frames: Frames):
    """A fresh policy sized by ``cfg``, or ``cfg.init_from`` with (optionally) refitted action stats."""
    from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer
    from sitcom_gym.policies.vla import CompactVLA, VLAPolicy

    if cfg.init_from:
        from sitcom_gym.policies.adapters import load_policy

        policy = load_policy(cfg.init_from)
        if frames.images.shape[1] != policy.model.config.image_size:
            raise ValueError(f"init_from {cfg.init_from} was trained on {policy.model.config.image_size} px images; "
                             f"the data has {frames.images.shape[1]} px.")
        if cfg.refit_action_stats:
            policy.action_tokenizer = ActionTokenizer.fit(frames.actions, policy.action_tokenizer.num_bins)
        return policy
    if frames.images.shape[1] != frames.images.shape[2]:
        raise ValueError(f"The VLA takes square images, the data has {frames.images.shape[1:3]}.")
    words = WordTokenizer.build(sorted(set(frames.instructions)), max_length=cfg.model.max_words)
    config = dataclasses.replace(cfg.model, image_size=int(frames.images.shape[1]), vocab_size=max(len(words), 2),
                                 max_words=words.max_length, object_head=cfg.object_loss_weight > 0)
    config.validate()
    return VLAPolicy(CompactVLA(config), ActionTokenizer.fit(frames.actions, config.num_bins), words,
                     state_mean=frames.states.mean(0), state_std=frames.states.std(0) + 1e-3, name="compact-vla")


def token_loss(logits, targets, sigma_bins: float = 0.0):
    """Cross-entropy over the 7 action tokens, mean over tokens.

    With ``sigma_bins > 0`` the target is a discretised Gaussian around the true bin (std in
    bins) instead of a one-hot: neighbouring bins are near-equally right for a continuous
    action, and a one-hot over 256 fine bins makes noisy demonstrations hard to learn from.
    """
    import torch

    flat_logits, flat_targets = logits.reshape(-1, logits.shape[-1]), targets.reshape(-1)
    if sigma_bins <= 0:
        return torch.nn.functional.cross_entropy(flat_logits, flat_targets)
    bins = torch.arange(logits.shape[-1], dtype=torch.float32, device=logits.device)
    soft = torch.softmax(-0.5 * ((bins[None] - flat_targets[:, None].float()) / sigma_bins) ** 2, -1)
    return -(soft * torch.log_softmax(flat_logits, -1)).sum(-1).mean()


def learning_rate(cfg: VLASFTConfig, step: int) -> float:
    """Linear warm-up, then cosine decay to 10% of ``lr``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress_frac = (step - cfg.warmup_steps) / max(cfg.steps - cfg.warmup_steps, 1)
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(progress_frac, 1.0))))


def _check_resumable(saved: dict, cfg: VLASFTConfig, path: Path) -> None:
    now = config_dict(cfg)
    changed = config_changes(saved, cfg, ignore=RESUMABLE_CHANGES)
    if changed:
        raise ValueError(f"Run checkpoint {path} was written with a different config ({changed}: "
                         f"{[saved.get(k) for k in changed]} -> {[now[k] for k in changed]}); "
                         f"use another out_dir or --resume false.")


def object_data_loss(cfg: VLASFTConfig, model, object_data, rng: np.random.Generator, loss_fn,
                     context: RunContext | None = None, shard: bool = True):
    """Object-head loss on ``cfg.object_batch_size`` random frames of ``object_data`` ((images,
    objects, words) of the object_data_dirs folders), drawn from ``rng``; on ``context``'s device
    and, with ``shard``, on this process's shard of them."""
    import torch

    context = context or RunContext(torch.device("cpu"))
    take = context.shard if shard else (lambda batch: batch)
    images, objects, words = object_data
    idx = torch.from_numpy(rng.integers(0, len(objects), size=cfg.object_batch_size))
    batch = random_shift(images[idx].permute(0, 3, 1, 2).float().div_(255.0), cfg.shift_augment, rng)
    batch, words, objects = context.to_device(take(batch), words[take(idx)], objects[take(idx)])
    return loss_fn(model.locate(batch, words), objects)


def pretrain_object_head(cfg: VLASFTConfig, model, images, objects, words, extra, loss_fn,
                         context: RunContext | None = None) -> float:
    """Trains the object head alone (``model.locate``) for ``cfg.object_pretrain_steps``: localisation
    to a few millimetres needs many more steps than imitation does, and a locate step is cheap.

    Each step: ``batch_size`` demo frames plus, when ``extra`` (see :func:`object_data_loss`) is
    given, ``object_batch_size`` object_data_dirs frames, weighted half and half as in the SFT steps. Batches are
    drawn from ``(seed, 1, step)``. Returns the seconds spent. Several processes (``context``) each
    compute the whole batch (no gradients to exchange; they start the SFT steps from equal weights).
    """
    import torch

    context = context or RunContext(torch.device("cpu"))
    params = model.locate_parameters()
    optimizer = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = dataclasses.replace(cfg, steps=cfg.object_pretrain_steps)
    model.train()
    tick = time.perf_counter()
    bar = progress(range(cfg.object_pretrain_steps), enabled=context.is_main, desc="object head")
    for step in bar:
        rng = np.random.default_rng([cfg.seed, 1, step])  # the SFT steps draw from [seed, step]
        idx = torch.from_numpy(rng.integers(0, len(objects), size=cfg.batch_size))
        batch = random_shift(images[idx].permute(0, 3, 1, 2).float().div_(255.0), cfg.shift_augment, rng)
        with context.autocast():
            loss = loss_fn(model.locate(*context.to_device(batch, words[idx])), context.to_device(objects[idx]))
            if extra is not None:
                loss = 0.5 * (loss + object_data_loss(cfg, model, extra, rng, loss_fn, context, shard=False))
        optimizer_step(optimizer, loss, params, learning_rate(schedule, step), cfg.grad_clip)
        if step % cfg.log_every == 0:
            bar.set_postfix(object_loss=f"{loss.item():.4f}")
    model.eval()
    return time.perf_counter() - tick


# ---------------------------------------------------------------------- training state
@dataclasses.dataclass
class Inputs:
    """Model inputs for every frame, encoded once (images stay uint8 until batched)."""

    words: object
    states: object
    targets: object
    images: object
    objects: object = None  # normalised source/target positions, with the object loss
    object_data: tuple | None = None  # (images, objects, words) of the object_data_dirs frames


def encode_inputs(cfg: VLASFTConfig, policy, frames: Frames) -> Inputs:
    """Tokenises the instructions and actions, normalises states and object positions."""
    import torch

    inputs = Inputs(words=torch.from_numpy(policy.word_tokenizer.encode(frames.instructions)),
                    states=torch.from_numpy((frames.states - policy.state_mean) / policy.state_std),
                    targets=torch.from_numpy(policy.action_tokenizer.encode(frames.actions)),
                    images=torch.from_numpy(frames.images))
    if frames.objects is not None:  # in the units of the normalised state's xyz (see VLAConfig.object_head)
        xyz_mean, xyz_std = np.tile(policy.state_mean[:3], 2), np.tile(policy.state_std[:3], 2)
        inputs.objects = torch.from_numpy(((frames.objects - xyz_mean) / xyz_std).astype(np.float32))
        if cfg.object_data_dirs:
            extra = load_frames(cfg.object_data_dirs, max_seed=cfg.max_seed, object_positions=True,
                                replay_workers=cfg.num_threads)
            inputs.object_data = (torch.from_numpy(extra.images),
                                  torch.from_numpy(((extra.objects - xyz_mean) / xyz_std).astype(np.float32)),
                                  torch.from_numpy(policy.word_tokenizer.encode(extra.instructions)))
    return inputs


@dataclasses.dataclass
class RunState:
    """Where a run is: what a checkpoint restores so a resumed run continues as if never stopped."""

    step: int = 0
    train_seconds: float = 0.0
    losses: list = dataclasses.field(default_factory=list)  # the losses the next log line averages over
    object_losses: list = dataclasses.field(default_factory=list)
    first_loss: float | None = None


def resume(cfg: VLASFTConfig, policy, ckpt_path: Path, device=None):
    """``(policy, optimizer, RunState)``: from the run checkpoint when there is one, else fresh; the
    model on ``device`` (default: the CPU), whichever device the checkpoint was written on."""
    import torch

    device = device or torch.device("cpu")
    if cfg.resume and ckpt_path.exists():
        saved = load_checkpoint(ckpt_path, expected_kind=RUN_KIND)  # loaded to the CPU
        _check_resumable(saved["config"], cfg, ckpt_path)
        from sitcom_gym.policies.vla import VLAPolicy

        policy = VLAPolicy.from_state_dict(saved["policy"], source=f"Run checkpoint {ckpt_path}")
        policy.model.to(device)
        optimizer = torch.optim.AdamW(policy.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        optimizer.load_state_dict(saved["optimizer"])  # its state moves to the parameters' device
        state = RunState(int(saved["step"]), float(saved["train_seconds"]), list(saved.get("recent_losses", [])),
                         list(saved.get("recent_object_losses", [])),
                         saved.get("first_loss") if int(saved["step"]) else None)
        return policy, optimizer, state
    policy.model.to(device)
    optimizer = torch.optim.AdamW(policy.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return policy, optimizer, RunState()


def sft_step(cfg: VLASFTConfig, model, inputs: Inputs, optimizer, step: int, object_loss_fn,
             context: RunContext | None = None, net=None):
    """One optimizer step on the global batch drawn from ``(seed, step)``.

    With several processes (``context``; ``net`` is the ``DistributedDataParallel`` copy of
    ``model``) each draws the same global batch and computes its shard; the gradients and the
    returned losses are the means over the processes.

    Returns:
        ``(loss, object loss or None, logits of this process's shard, the shard's frame indices)``.
    """
    import torch

    context = context or RunContext(torch.device("cpu"))
    net = net or model
    model.train()
    rng = np.random.default_rng([cfg.seed, step])
    torch.manual_seed((cfg.seed * 1_000_003 + step) * context.world_size + context.rank)  # dropout: its own per shard
    idx = torch.from_numpy(rng.integers(0, len(inputs.targets), size=cfg.batch_size))
    images = random_shift(inputs.images[idx].permute(0, 3, 1, 2).float().div_(255.0), cfg.shift_augment, rng)
    idx = context.shard(idx)
    images, words, targets = context.to_device(context.shard(images), inputs.words[idx], inputs.targets[idx])
    state = context.to_device(inputs.states[idx]) if model.config.use_state else None
    object_loss = None
    with context.autocast():
        if cfg.object_loss_weight > 0:
            logits, objects = net(images, words, state, return_objects=True)
            object_loss = object_loss_fn(objects, context.to_device(inputs.objects[idx]))
            if inputs.object_data is not None:
                object_loss = 0.5 * (object_loss + object_data_loss(cfg, model, inputs.object_data, rng,
                                                                    object_loss_fn, context))
            loss = token_loss(logits, targets, cfg.label_sigma_bins) + cfg.object_loss_weight * object_loss
        else:
            logits = net(images, words, state)
            loss = token_loss(logits, targets, cfg.label_sigma_bins)
    optimizer_step(optimizer, loss, model.parameters(), learning_rate(cfg, step), cfg.grad_clip)
    model.eval()
    loss_value, object_value = context.mean(loss.item(), object_loss.item() if object_loss is not None else math.nan)
    return loss_value, (object_value if object_loss is not None else None), logits, idx


# ---------------------------------------------------------------------- evaluation in the env
def evaluate_policy(policy, tasks=ALL_TASKS, episodes_per_task: int = 24, domain: str = "sim",
                    first_seed: int = EVALUATION_SEED_START, show_progress: bool = True) -> dict:
    """Greedy rollouts in the WidowX envs; success is read at the final step (SimplerEnv).

    Returns:
        ``{task: {"success": rate, "partial_success": rate, "episodes": n}}`` plus ``"mean"``.
    """
    from sitcom_gym.envs import WidowXEnv

    size = policy.model.config.image_size if hasattr(policy, "model") else 64
    results = {}
    bar = progress(total=len(tasks) * episodes_per_task, desc="eval", leave=False) if show_progress else None
    for task in tasks:
        env = WidowXEnv(task, domain=domain, image_size=size)
        success = partial = 0
        for i in range(episodes_per_task):
            obs, _ = env.reset(seed=first_seed + i)
            policy.reset()
            info = {}
            for _ in range(EPISODE_STEPS[task]):
                obs, _, terminated, truncated, info = env.step(policy.act(obs))
                if terminated or truncated:
                    break
            success += bool(info.get("is_success", False))
            partial += bool(info.get("partial_success", False))
            if bar is not None:
                bar.update(1)
        env.close()
        results[task] = {"success": success / max(episodes_per_task, 1),
                         "partial_success": partial / max(episodes_per_task, 1), "episodes": episodes_per_task}
    if bar is not None:
        bar.close()
    results["mean"] = {k: float(np.mean([results[t][k] for t in tasks])) for k in ("success", "partial_success")}
    return results


# ---------------------------------------------------------------------- main
def train(cfg: VLASFTConfig) -> dict:
    """Runs the training described by ``cfg``; returns a summary (losses, time, evaluation)."""
    import torch

    context = start_run(cfg)
    context.check_divides("batch_size", cfg.batch_size)
    if cfg.object_data_dirs:
        context.check_divides("object_batch_size", cfg.object_batch_size)
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = out_dir / "checkpoint.pt"

    with context.main_first():  # process 0 fills the object-position caches, the others read them
        frames = load_frames(cfg.data_dirs, cfg.episodes_per_task, cfg.max_seed, cfg.drop_noops, cfg.trim_idle_tail,
                             cfg.noop_translation, cfg.noop_rotation, cfg.gripper_lookahead,
                             object_positions=cfg.object_loss_weight > 0, replay_workers=cfg.num_threads)
    policy = build_policy(cfg, frames)
    if cfg.object_loss_weight > 0 and policy.model.object_head is None:
        raise ValueError(f"object_loss_weight {cfg.object_loss_weight} needs a VLA with an object head; "
                         f"init_from {cfg.init_from!r} has none.")
    policy, optimizer, run = resume(cfg, policy, ckpt_path, context.device)
    model = policy.model
    metrics = MetricsLog(out_dir / "metrics.jsonl", resume_step=run.step if run.step else None,
                         enabled=context.is_main)
    if context.is_main:
        atomic_write_text(out_dir / "config.json", json.dumps(config_dict(cfg), indent=1))
    with context.main_first():
        inputs = encode_inputs(cfg, policy, frames)
    object_loss_fn = getattr(torch.nn.functional, OBJECT_LOSSES[cfg.object_loss])

    def meta(step: int) -> dict:
        return {"name": "compact-vla", "trainer": "vla_sft", "config": config_dict(cfg), "step": step,
                "train_seconds": round(run.train_seconds, 1), "frames": len(frames.actions),
                "episodes": frames.num_episodes, **context.record()}

    def save(step: int) -> None:
        if not context.is_main:
            return
        save_checkpoint(ckpt_path, {"kind": RUN_KIND, "config": config_dict(cfg), "step": step, **context.record(),
                                    "train_seconds": run.train_seconds, "policy": policy.state_dict(meta=meta(step)),
                                    "optimizer": optimizer.state_dict(),
                                    "recent_losses": run.losses[-cfg.log_every:], "first_loss": run.first_loss,
                                    "recent_object_losses": run.object_losses[-cfg.log_every:]})

    if cfg.object_pretrain_steps and not ckpt_path.exists():  # a run checkpoint exists only after this phase
        run.train_seconds += pretrain_object_head(cfg, model, inputs.images, inputs.objects, inputs.words,
                                                  inputs.object_data, object_loss_fn, context)
        save(0)
    net = context.wrap(model)  # after the object-head phase: from here on the processes exchange gradients
    bar = progress(range(run.step, cfg.steps), enabled=context.is_main, desc=f"vla_sft {out_dir.name}",
                   initial=run.step, total=cfg.steps)
    for step in bar:
        tick = time.perf_counter()
        loss, object_loss, logits, idx = sft_step(cfg, model, inputs, optimizer, step, object_loss_fn, context, net)
        run.train_seconds += time.perf_counter() - tick
        run.losses.append(loss)
        run.object_losses.append(object_loss if object_loss is not None else float("nan"))
        if step == 0:
            run.first_loss = loss

        done = step + 1
        if done % cfg.log_every == 0 or done == cfg.steps:
            accuracy = context.mean(float((logits.argmax(-1).cpu() == inputs.targets[idx]).float().mean()))
            extra = {"object_loss": float(np.mean(run.object_losses[-cfg.log_every:]))} \
                if cfg.object_loss_weight > 0 else {}
            metrics.log(step=done, loss=float(np.mean(run.losses[-cfg.log_every:])), token_accuracy=accuracy,
                        **extra, lr=learning_rate(cfg, step), train_seconds=round(run.train_seconds, 2))
            bar.set_postfix(loss=f"{np.mean(run.losses[-cfg.log_every:]):.3f}")
        if cfg.eval_every and (done % cfg.eval_every == 0 or done == cfg.steps) and cfg.eval_episodes_per_task \
                and context.is_main:
            result = evaluate_policy(cpu_policy(policy), cfg.eval_tasks, cfg.eval_episodes_per_task, cfg.eval_domain,
                                     cfg.val_seed, show_progress=False)
            metrics.log(step=done, val_success=result["mean"]["success"],
                        val_partial_success=result["mean"]["partial_success"],
                        **{f"val_success/{t}": result[t]["success"] for t in cfg.eval_tasks})
        if done % cfg.checkpoint_every == 0 or done == cfg.steps:
            save(done)
    bar.close()
    context.close()

    model.cpu()  # the exported policy holds CPU tensors, whatever the training device
    summary = {"steps": cfg.steps, "train_seconds": round(run.train_seconds, 1), "frames": len(frames.actions),
               "episodes": frames.num_episodes, "parameters": policy.num_parameters(),
               "final_loss": float(np.mean(run.losses[-cfg.log_every:])) if run.losses else None,
               "first_loss": run.first_loss, **context.record()}
    if not context.is_main:
        return summary
    policy_path = policy.save(out_dir / "policy.pt", meta=meta(cfg.steps))
    if cfg.export_path:
        atomic_write_bytes(cfg.export_path, policy_path.read_bytes())  # a shipped file is never half-copied
    if cfg.final_eval_episodes:
        summary["evaluation"] = evaluate_policy(policy, cfg.eval_tasks, cfg.final_eval_episodes, cfg.eval_domain,
                                                cfg.eval_seed)
    atomic_write_text(out_dir / "summary.json", json.dumps(summary, indent=1))
    return summary


def cpu_policy(policy):
    """``policy`` itself when its model is on the CPU, else a copy there (the env rollouts feed CPU tensors)."""
    import copy

    model = cpu_copy(policy.model)
    if model is policy.model:
        return policy
    on_cpu = copy.copy(policy)  # the same tokenizers and statistics
    on_cpu.model = model
    return on_cpu


def evaluate_only(cfg: VLASFTConfig) -> dict:
    import torch

    from sitcom_gym.policies.adapters import load_policy

    torch.set_num_threads(cfg.num_threads)
    policy = load_policy(cfg.evaluate_checkpoint)
    episodes = cfg.final_eval_episodes or 24
    tick = time.perf_counter()
    result = evaluate_policy(policy, cfg.eval_tasks, episodes, cfg.eval_domain, cfg.eval_seed)
    result["eval_seconds"] = round(time.perf_counter() - tick, 1)
    result["checkpoint"] = cfg.evaluate_checkpoint
    return result


def main(argv=None) -> None:
    cfg = parse_config(VLASFTConfig, argv)
    result = evaluate_only(cfg) if cfg.evaluate_checkpoint else train(cfg)
    if main_process():
        json.dump(result, sys.stdout, indent=1)
        print()


if __name__ == "__main__":
    main()
