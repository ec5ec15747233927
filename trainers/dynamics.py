"""Train a dynamics model (world model) of either architecture.

The uses of one trainer, chosen by config (the recipes of the shipped models are the
``configs/dynamics_*.yaml`` that ``configs/pipeline.yaml`` runs):

* **from scratch**: the architecture ``arch`` names, with the settings of its section
  (``conv_film:`` or ``patch_transformer:``), e.g. the patch transformer pretrained on
  bridge-domain episodes (stand-in for BridgeV2) or the conv model on in-domain sim episodes;
* **fine-tuning** from a checkpoint (``init_checkpoint``, of architecture ``arch``), which a
  conv model can grow on the way: the ``conv_film`` section's ``arm_input``, ``background``,
  ``history`` and ``proprio_hidden`` add what the checkpoint lacks (its other fields are the
  checkpoint's);
* **DAgger-style multi-step training**: ``l_train`` > 1 unrolls the model on its own
  predictions for ``l_train`` steps with a loss at every step (``l_train = 1`` is
  plain one-step teacher forcing). A ``curriculum`` lengthens the unroll in phases
  (e.g. 1, then 3, then 6, then 10 steps), each with its own batch size and step count.

Usage::

    python -m sitcom_gym.trainers.dynamics --config configs/dynamics_pretrain.yaml
    python -m sitcom_gym.trainers.dynamics --config configs/dynamics_conv.yaml --conv_film.channels 32
    python -m sitcom_gym.trainers.dynamics --help

The run folder gets ``checkpoint.pt`` (weights + optimizer + step, written atomically
every ``checkpoint_every`` steps; a rerun with the same ``out_dir`` resumes from it),
``model.pt`` (weights only, the file to ship) and ``metrics.jsonl``. A resumed run must
have the same config except ``steps``, ``max_minutes``, ``curriculum`` (a budget may be
extended or shortened; the learning-rate schedule then follows the new total) and the run
fields that do not change the result (``checkpoint_every``, ``log_every``, ``num_threads``,
``device``; see :class:`~sitcom_gym.trainers.common.RunConfig`).

``--device`` and ``--precision`` say where the model trains. Data parallel:
``torchrun --nproc_per_node N -m sitcom_gym.trainers.dynamics ...`` splits every global batch
into N shards, one per process, so N processes follow the data order of one (the perceptual and
policy-consistency terms look at up to ``perceptual_batch`` / ``policy_loss_frames`` frames of
each shard); process 0 writes the files.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from sitcom_gym.trainers.common import (
    MetricsLog, RunConfig, RunContext, check_ranges, config_changes, config_dict, load_checkpoint, main_process,
    parse_config, progress, run_field, save_checkpoint, start_run)
from sitcom_gym.world_model.config import ARCHITECTURES, ConvFiLMConfig, PatchTransformerConfig

TRAIN_KIND = "sitcom_dynamics_train"


@dataclasses.dataclass
class DynamicsTrainConfig(RunConfig):
    """Train the world model (f_dyn) on episode folders."""

    data_dirs: tuple[str, ...] = ("outputs/data/bridge_expert",)
    out_dir: str = run_field("out_dir", "outputs/runs/dynamics_pretrain")
    init_checkpoint: str = ""  # fine-tune from these weights (empty: from scratch)
    holdout_every: int = 10  # every k-th episode file is held out for evaluation
    max_episodes: int = 0  # per folder, 0 = all (tiny runs in tests)
    num_threads: int = run_field("num_threads", 1)  # the machine is shared: 1-2 threads
    # optimisation
    steps: int = 4000
    max_minutes: float = 0.0  # stop (and save) after this wall time; 0 = no limit
    batch_size: int = 32
    lr: float = 7e-4
    weight_decay: float = 0.01
    warmup_steps: int = 100
    grad_clip: float = 1.0
    l_train: int = 1  # unroll length on own predictions (DAgger); 1 = one-step training
    # Phases "UNROLL:BATCH:STEPS" run in order and replace (l_train, batch_size, steps) when given.
    curriculum: tuple[str, ...] = ()
    channels_last: bool = True  # conv models train ~20% faster on the CPU in this memory layout
    # loss
    l1_weight: float = 10.0
    perceptual: str = "stlpips_alex_shift_tolerant"
    perceptual_weight: float = 1.0
    perceptual_batch: int = 4
    perceptual_every: int = 8
    state_weight: float = 0.5
    motion_weight: float = 0.0  # >0: weight pixel L1 by 1 + w * |true frame change| (see losses.py)
    mse_weight: float = 0.0  # weight of an extra motion-weighted squared pixel error
    # policy consistency (losses.PolicyConsistencyLoss): what a frozen VLA reads, imagined vs true frame
    policy_loss_policy: str = dataclasses.field(default="", metadata={
        "help": "frozen VLA (name or checkpoint) of the policy-consistency loss; empty: no such loss"})
    policy_action_weight: float = 0.0  # KL of its action-token distributions
    policy_object_weight: float = 0.0  # L1 of its object-head estimates
    policy_loss_frames: int = 16  # frames per step that go through the VLA
    # the proprio MLP (conv_film.proprio_hidden > 0): fitted alone first, on state-only unrolls of the
    # longest phase's length (no frames, so cheap), then trained with everything else
    proprio_steps: int = 0
    proprio_batch: int = 256
    proprio_lr: float = 1e-3
    # the architecture: `arch` and its section. With init_checkpoint the checkpoint's architecture (which
    # must be `arch`) and settings are used; for a conv model, the conv_film section's arm_input,
    # background (its frame measured here as the per-pixel median of the training frames), history and
    # proprio_hidden then add what the checkpoint lacks.
    arch: str = dataclasses.field(default="conv_film", metadata={
        "help": f"world-model architecture, one of {sorted(ARCHITECTURES)}; its section holds its settings"})
    conv_film: ConvFiLMConfig = dataclasses.field(default_factory=ConvFiLMConfig, metadata={
        "help": "settings of the conv_film architecture (sitcom_gym.world_model.config.ConvFiLMConfig)"})
    patch_transformer: PatchTransformerConfig = dataclasses.field(default_factory=PatchTransformerConfig, metadata={
        "help": "settings of the patch_transformer architecture (sitcom_gym.world_model.config.PatchTransformerConfig)"})
    # bookkeeping (and RunConfig's run fields)
    log_every: int = run_field("log_every", 25)

    def validate(self) -> None:
        super().validate()
        if self.steps == 0 and not (self.proprio_steps or self.curriculum):
            raise ValueError("steps must be >= 1 (0 only to fit the proprio MLP alone, proprio_steps > 0), got 0.")
        check_ranges(self, at_least_one=("l_train", "batch_size", "policy_loss_frames", "proprio_batch"),
                     positive=("lr", "proprio_lr"),
                     non_negative=("steps", "proprio_steps", "policy_action_weight", "policy_object_weight"))
        self.phases()  # checks the curriculum entries
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"Unknown dynamics architecture {self.arch!r}; choose one of {sorted(ARCHITECTURES)}.")
        for arch, cls in ARCHITECTURES.items():
            if arch != self.arch and getattr(self, arch) != cls():
                raise ValueError(f"The {arch} section is set but arch is {self.arch!r}: set arch: {arch}, or drop "
                                 f"the section.")
        self.architecture.validate()
        weights = self.policy_action_weight + self.policy_object_weight
        if self.proprio_steps and not self.conv_film.proprio_hidden:
            raise ValueError(f"proprio_steps {self.proprio_steps} fits the proprio MLP, but conv_film.proprio_hidden "
                             f"is 0.")
        if bool(self.policy_loss_policy) != (weights > 0):
            raise ValueError(f"policy_loss_policy {self.policy_loss_policy!r} and the policy loss weights "
                             f"(action {self.policy_action_weight}, object {self.policy_object_weight}) go "
                             f"together: give a policy and a positive weight, or neither.")

    def phases(self) -> list[tuple[int, int, int]]:
        """(unroll length, batch size, steps) of every training phase, in order."""
        if not self.curriculum:
            return [(self.l_train, self.batch_size, self.steps)]
        out = []
        for entry in self.curriculum:
            try:
                length, batch, steps = (int(v) for v in str(entry).split(":"))
            except ValueError:
                raise ValueError(f"curriculum entry {entry!r} must read UNROLL:BATCH:STEPS, e.g. '3:16:2500'.") from None
            if min(length, batch, steps) < 1:
                raise ValueError(f"curriculum entry {entry!r}: unroll, batch and steps must be >= 1.")
            out.append((length, batch, steps))
        return out

    @property
    def architecture(self) -> ConvFiLMConfig | PatchTransformerConfig:
        """The settings of the chosen architecture (the section ``arch`` names)."""
        return getattr(self, self.arch)

    @property
    def total_steps(self) -> int:
        return sum(steps for _, _, steps in self.phases())

    def phase_at(self, step: int) -> tuple[int, int]:
        """(unroll length, batch size) used at optimisation step ``step``."""
        end = 0
        for length, batch, steps in self.phases():
            end += steps
            if step < end:
                return length, batch
        return self.phases()[-1][:2]


def lr_at(step: int, cfg: DynamicsTrainConfig, elapsed_s: float = 0.0) -> float:
    """Linear warmup then cosine decay to 10% of ``cfg.lr``.

    The decay follows whichever budget is closer to spent, steps or ``max_minutes``, so a
    run cut by its time budget still ends at the low learning rate.
    """
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress_frac = (step - cfg.warmup_steps) / max(1, cfg.total_steps - cfg.warmup_steps)
    if cfg.max_minutes:
        progress_frac = max(progress_frac, elapsed_s / (cfg.max_minutes * 60))
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, progress_frac))))


def fit_proprio(model, data, cfg: DynamicsTrainConfig, length: int, context: RunContext | None = None) -> dict:
    """Fits the model's proprio MLP alone (``cfg.proprio_steps`` Adam steps, cosine decay) on ``length``-step
    unrolls of the training episodes' end-effector poses, each step fed its own previous prediction and
    the controller target the actions moved (the opening is the true one: without frames the model cannot
    tell it); returns the last loss and the time taken. On ``context``'s device; several processes each
    fit on the whole batch (no gradients to exchange: they start the training steps from equal weights)."""
    import torch

    from sitcom_gym.catalog import OPENING
    from sitcom_gym.world_model.history import previous_step

    context = context or RunContext(torch.device("cpu"))
    pairs_all = data.windows(length)
    parameters = list(model.proprio.parameters())
    optimizer = torch.optim.AdamW(parameters, lr=cfg.proprio_lr, weight_decay=1e-4)
    t0, loss = time.perf_counter(), None
    for step in progress(range(cfg.proprio_steps), enabled=context.is_main, desc="proprio fit"):
        for group in optimizer.param_groups:
            group["lr"] = cfg.proprio_lr * 0.5 * (1 + math.cos(math.pi * step / cfg.proprio_steps))
        rng = np.random.default_rng([cfg.seed, 10**9 + step])
        pairs = pairs_all[rng.integers(0, len(pairs_all), cfg.proprio_batch)]
        states, actions = context.to_device(*(torch.from_numpy(x) for x in data.trajectories(pairs, length)))
        state, history, predicted = states[:, 0], context.to_device(torch.from_numpy(data.history(pairs))), []
        for k in range(length):
            next_state = model.proprio_step(state, actions[:, k], history)
            next_state = torch.cat([next_state[:, :OPENING], states[:, k + 1, OPENING:]], dim=1)
            history, state = previous_step(actions[:, k], state, next_state, history), next_state
            predicted.append(state)
        error = ((torch.stack(predicted, 1) - states[:, 1:]) / model.state_std)[..., :OPENING]  # the MLP's pose
        loss = torch.nn.functional.smooth_l1_loss(error, torch.zeros_like(error), beta=0.1)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return {"proprio_loss": None if loss is None else loss.item(), "proprio_seconds": time.perf_counter() - t0}


def train(cfg: DynamicsTrainConfig) -> dict:
    """Runs (or resumes) one training run; returns a summary dict."""
    import torch

    from sitcom_gym.catalog import check_training_episodes
    from sitcom_gym.data.episodes import read_meta
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.dynamics import DynamicsModel, build_dynamics_model, unroll
    from sitcom_gym.world_model.losses import DynamicsLoss, PolicyConsistencyLoss

    context = start_run(cfg)
    for _, batch_size, _ in cfg.phases():
        context.check_divides("batch_size", batch_size)
    out_dir = Path(cfg.out_dir)
    ckpt_path = out_dir / "checkpoint.pt"
    resuming = cfg.resume and ckpt_path.exists()

    # ---- model: from scratch, from a base checkpoint, or resumed
    if cfg.init_checkpoint:
        grow = cfg.conv_film  # at its defaults (nothing to grow) unless arch is conv_film
        model = DynamicsModel.from_checkpoint(cfg.init_checkpoint, image_size=cfg.architecture.image_size,
                                              arm_input=grow.arm_input or None, add_background=grow.background,
                                              add_history=grow.history, add_proprio=grow.proprio_hidden).train()
        if model.config.arch != cfg.arch:
            raise ValueError(f"init_checkpoint {cfg.init_checkpoint} is a {model.config.arch} model, but arch is "
                             f"{cfg.arch!r}.")
    else:
        model = build_dynamics_model(dataclasses.replace(cfg.architecture)).train()
    memory_format = torch.channels_last if cfg.channels_last else torch.contiguous_format
    model = model.to(memory_format=memory_format)
    loss_fn = DynamicsLoss(cfg.l1_weight, cfg.perceptual_weight, cfg.state_weight, cfg.perceptual,
                           cfg.perceptual_batch, cfg.perceptual_every, cfg.motion_weight, cfg.mse_weight)
    policy_loss = None
    if cfg.policy_loss_policy:
        from sitcom_gym.policies.adapters import load_policy

        vla = load_policy(cfg.policy_loss_policy)
        if vla.model.config.image_size != model.image_size:
            raise ValueError(f"policy_loss_policy {cfg.policy_loss_policy!r} reads {vla.model.config.image_size} px "
                             f"frames but the world model makes {model.image_size} px frames.")
        policy_loss = PolicyConsistencyLoss(vla, cfg.policy_action_weight, cfg.policy_object_weight,
                                            cfg.policy_loss_frames)

    # ---- data (the frame size is checked against the model's)
    files = dataset_files(cfg.data_dirs, cfg.holdout_every, "train", cfg.max_episodes)
    check_training_episodes([read_meta(f).get("seed") for f in files], f"dynamics data {list(cfg.data_dirs)}")
    longest = max(length for length, _, _ in cfg.phases())
    data = load_episodes(files, image_size=model.image_size, min_steps=longest)
    if not cfg.init_checkpoint:
        model.set_state_stats(np.concatenate(data.states))
    if getattr(model.config, "background", False) and not model.has_background and not resuming:
        # (a resumed run loads it from its checkpoint)
        model.set_background(np.concatenate(data.images))
    windows = {length: data.windows(length) for length, _, _ in cfg.phases()}
    model.to(context.device)
    loss_fn.to(context.device)
    if policy_loss is not None:
        policy_loss.to(context.device)

    proprio_fit = {}
    if cfg.proprio_steps and not resuming:  # a resumed run has the fitted MLP in its checkpoint
        proprio_fit = fit_proprio(model, data, cfg, longest, context)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, foreach=True)
    start_step, elapsed_before = 0, 0.0
    if resuming:
        state = load_checkpoint(ckpt_path, expected_kind=TRAIN_KIND)  # loaded to the CPU, whatever its device
        diff = config_changes(state["train_config"], cfg,
                              ignore=RunConfig.RESUMABLE | {"steps", "max_minutes", "curriculum"})
        if diff:
            raise ValueError(f"{ckpt_path} was written by a run with a different config (fields {diff}); "
                             f"use another out_dir or delete it.")
        model.load_state_dict(state["model"]["model"])
        optimizer.load_state_dict(state["optimizer"])  # its state moves to the parameters' device
        torch.set_rng_state(state["torch_rng"])
        if context.device.type == "cuda" and state.get("cuda_rng") is not None:
            torch.cuda.set_rng_state(state["cuda_rng"], context.device)
        start_step, elapsed_before = int(state["step"]), float(state["elapsed_s"])
        proprio_fit = state.get("proprio_fit", {})
    loss_fn._calls = start_step  # LPIPS runs on every k-th step: a resumed run keeps the same phase
    # (a finished fit-only run, steps: 0, resumes at step 0)
    log = MetricsLog(out_dir / "metrics.jsonl", resume_step=start_step if resuming else None, enabled=context.is_main)
    if not resuming:
        log.log(step=0, event="start", perceptual_loss=loss_fn.perceptual_name, episodes=len(data),
                transitions=data.num_transitions, windows={k: len(v) for k, v in windows.items()},
                parameters=model.num_parameters(), **proprio_fit,
                config=config_dict(cfg))

    def save(step: int, elapsed: float) -> None:
        if not context.is_main:
            return
        cuda_rng = torch.cuda.get_rng_state(context.device) if context.device.type == "cuda" else None
        save_checkpoint(ckpt_path, {"kind": TRAIN_KIND, "step": step, "elapsed_s": elapsed,
                                    "train_config": config_dict(cfg), "model": model.checkpoint_state(),
                                    "optimizer": optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
                                    "cuda_rng": cuda_rng, "last_terms": terms, "proprio_fit": proprio_fit,
                                    **context.record()})

    # ---- train
    t0 = time.perf_counter()
    # A run resumed at its last step trains no more: its summary keeps the saved last loss terms.
    done, terms, window_terms = start_step, (state.get("last_terms", {}) if start_step else {}), {}
    total = cfg.total_steps

    class Unroll(torch.nn.Module):  # the whole unroll as one forward pass: what data parallel wraps
        def __init__(self):
            super().__init__()
            self.model = model

        def forward(self, frames, state, actions, history):
            return unroll(self.model, frames, state, actions, history=history)

    net = context.wrap(Unroll())  # after the proprio fit: from here on the processes exchange gradients
    bar = progress(range(start_step, total), enabled=context.is_main, initial=start_step, total=total,
                   desc="dynamics")
    for step in bar:
        length, batch_size = cfg.phase_at(step)
        elapsed = elapsed_before + time.perf_counter() - t0
        if cfg.max_minutes:  # every process follows the same schedule (the mean of their clocks)
            elapsed = context.mean(elapsed)
        lr = lr_at(step, cfg, elapsed)
        for group in optimizer.param_groups:
            group["lr"] = lr
        # One generator per step, so a resumed run draws exactly the batches an uninterrupted one does;
        # each process takes its shard of them.
        rng = np.random.default_rng([cfg.seed, step])
        pairs = context.shard(windows[length][rng.integers(0, len(windows[length]), batch_size)])
        imgs, states, actions = data.gather(pairs, length)
        frames, states_t, actions_t, history = context.to_device(
            torch.from_numpy(imgs).permute(0, 1, 4, 2, 3).float().div_(255.0),  # (B, L+1, 3, H, W)
            torch.from_numpy(states), torch.from_numpy(actions), torch.from_numpy(data.history(pairs)))
        start = frames[:, 0].contiguous(memory_format=memory_format)
        with context.autocast():
            pred_frames, pred_states = net(start, states_t[:, 0], actions_t, history)
            loss, terms = loss_fn(pred_frames, frames[:, 1:], pred_states, states_t[:, 1:], model.state_std,
                                  prev_frames=frames[:, :-1])
            if policy_loss is not None:
                words = context.to_device(policy_loss.encode_instructions([data.instructions[e] for e, _ in pairs]))
                extra, policy_terms = policy_loss(pred_frames, frames[:, 1:], states_t[:, 1:], words)
                loss = loss + extra
                terms = {**terms, **policy_terms, "loss": loss.item()}
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        optimizer.step()
        terms = context.means(terms)
        done = step + 1
        elapsed = elapsed_before + time.perf_counter() - t0
        if cfg.max_minutes:
            elapsed = context.mean(elapsed)
        for key, value in terms.items():  # mean of each term since the last log line
            window_terms.setdefault(key, []).append(value)
        if done % cfg.log_every == 0 or done == total:
            means = {k: float(np.mean(v)) for k, v in window_terms.items()}
            log.log(step=done, lr=lr, elapsed_s=elapsed, l_train=length, **means)
            bar.set_postfix(loss=f"{means['loss']:.4f}", l1=f"{means['l1']:.4f}")
            window_terms = {}
        if done % cfg.checkpoint_every == 0:
            save(done, elapsed)
        if cfg.max_minutes and elapsed > cfg.max_minutes * 60:
            break
    elapsed = elapsed_before + time.perf_counter() - t0
    save(done, elapsed)
    context.close()
    # the shipped file holds CPU tensors, whatever the training device
    model = model.to(memory_format=torch.contiguous_format).cpu()
    summary = {"steps": done, "train_seconds": elapsed, "perceptual_loss": loss_fn.perceptual_name,
               "final_loss": terms.get("loss"), **proprio_fit}
    if not context.is_main:
        return summary
    save_checkpoint(out_dir / "model.pt", model.checkpoint_state(
        trained_steps=done, train_seconds=elapsed, perceptual_loss=loss_fn.perceptual_name,
        l_train=longest, curriculum=[list(p) for p in cfg.phases()], data_dirs=list(cfg.data_dirs),
        transitions=data.num_transitions, init_checkpoint=cfg.init_checkpoint, proprio_steps=cfg.proprio_steps,
        proprio_seconds=proprio_fit.get("proprio_seconds"), **context.record()))
    log.log(step=done, event="end", **summary)
    return summary


def main(argv=None) -> None:
    cfg = parse_config(DynamicsTrainConfig, argv)
    summary = train(cfg)
    if main_process():
        print(f"dynamics: {summary['steps']} steps in {summary['train_seconds'] / 60:.1f} min "
              f"(perceptual loss: {summary['perceptual_loss']}) -> {Path(cfg.out_dir) / 'model.pt'}")


if __name__ == "__main__":
    main()
