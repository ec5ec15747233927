"""Fine-tune the VLA to act on imagined frames as it acts on rendered ones.

SITCOM's World Model planner executes the actions the policy chooses on the world model's
imagined frames. Those frames are blurrier than rendered ones, and the SFT VLA reads them
differently (issue 13: blur of 1 px halves its success). This trainer distils the policy into
itself across the two kinds of frame:

    python -m sitcom_gym.trainers.vla_imagination --config configs/vla_imagination.yaml

Reads top to bottom: config -> seeding -> teacher (the frozen policy) and student (a copy) ->
the world model imagines every ``window_stride``-th ``horizon``-step window of the episode
folders along its recorded actions -> train loop -> export. Each step draws ``batch_size``
(imagined, rendered) frame pairs of the same time step. The target is the teacher's
action-token distribution and object estimate on the rendered frame with the true state.
The student meets it twice: on the imagined frame with the imagined state (what planning
feeds it), and on the rendered frame with the true state (so acting in the real env stays as
it was). Held-out episodes (the dynamics trainer's split) give the validation figures logged
every ``eval_every`` steps (none when the folders are too small to hold one out). A killed
run resumes from ``out_dir/checkpoint.pt``; the imagined frames are recomputed (the world
model is deterministic) and batches are drawn from ``(seed, step)``. ``--device`` and
``--precision`` say where the world model imagines and the student trains (the validation
figures are computed on CPU copies).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from sitcom_gym.trainers.common import (MetricsLog, RunConfig, RunContext, atomic_write_bytes, atomic_write_text,
                                        check_ranges, config_changes, config_dict, cpu_copy, load_checkpoint,
                                        optimizer_step, parse_config, progress, run_field, save_checkpoint, start_run)
from sitcom_gym.trainers.vla_sft import learning_rate  # warm-up, then cosine decay (the SFT schedule)

RUN_KIND = "vla_imagination_run"
RESUMABLE_CHANGES = RunConfig.RESUMABLE | {"steps", "eval_every", "export_path"}


@dataclasses.dataclass
class VLAImaginationConfig(RunConfig):
    """Distil a VLA from rendered onto imagined frames (the teacher is its own frozen copy)."""

    data_dirs: tuple[str, ...] = dataclasses.field(
        default=("outputs/data/wm_expert_noisy", "outputs/data/wm_sft_t1", "outputs/data/wm_sft_greedy"),
        metadata={"help": "episode folders whose windows the world model imagines (comma-separated)"})
    policy: str = dataclasses.field(default="sft", metadata={"help": "teacher and starting weights: a name or path"})
    world_model: str = dataclasses.field(default="sitcom_gym/checkpoints/dynamics_finetuned.pt",
                                         metadata={"help": "dynamics checkpoint that imagines the frames"})
    horizon: int = dataclasses.field(default=10, metadata={"help": "imagined steps per window (the planning horizon)"})
    window_stride: int = dataclasses.field(default=4, metadata={"help": "every k-th window start of an episode"})
    holdout_every: int = dataclasses.field(default=10, metadata={
        "help": "every k-th episode file is held out for validation (the dynamics trainer's split)"})
    out_dir: str = run_field("out_dir", "outputs/runs/vla_imagination")
    export_path: str = dataclasses.field(default="", metadata={"help": "copy the final policy checkpoint here"})
    steps: int = 3000
    batch_size: int = dataclasses.field(default=32, metadata={"help": "frame pairs per step"})
    lr: float = 1e-4
    weight_decay: float = 0.01
    warmup_steps: int = 100
    grad_clip: float = 1.0
    imagined_weight: float = dataclasses.field(default=1.0, metadata={"help": "weight of the imagined-frame terms"})
    rendered_weight: float = dataclasses.field(default=1.0, metadata={"help": "weight of the rendered-frame terms"})
    object_weight: float = dataclasses.field(default=1.0, metadata={
        "help": "weight of the object-estimate L1 beside the action-token KL (needs an object head; 0: KL only)"})
    eval_every: int = dataclasses.field(default=500, metadata={"help": "validation figures every N steps (0: end only)"})

    def validate(self) -> None:
        super().validate()
        if not self.data_dirs:
            raise ValueError("VLAImaginationConfig.data_dirs needs at least one episode folder.")
        check_ranges(self, at_least_one=("horizon", "window_stride", "steps", "batch_size"))
        if self.holdout_every < 2:
            raise ValueError(f"VLAImaginationConfig.holdout_every must be >= 2 (validation needs held-out "
                             f"episodes), got {self.holdout_every}.")
        check_ranges(self, positive=("lr",), non_negative=("imagined_weight", "rendered_weight", "object_weight"))
        if self.imagined_weight == 0:
            raise ValueError("VLAImaginationConfig.imagined_weight must be > 0: it is what this trainer teaches.")


# ---------------------------------------------------------------------- data
@dataclasses.dataclass
class FramePairs:
    """Imagined frames and their rendered twins (same episode, same step), with model inputs."""

    imagined: object  # (N, H, W, 3) uint8 tensor
    imagined_states: object  # (N, 7) normalised for the policy
    rendered: object  # (N, H, W, 3) uint8 tensor
    true_states: object  # (N, 7) normalised for the policy
    words: object  # (N, max_words) word ids


def imagine_pairs(world_model, policy, episodes, horizon: int, stride: int, batch: int = 128,
                  desc: str = "imagine", device=None) -> FramePairs:
    """Unrolls ``world_model`` (on ``device``, default the CPU) from every ``stride``-th window start
    along the recorded actions; the pairs are CPU tensors.

    Raises:
        ValueError: no episode has ``horizon`` steps.
    """
    import torch

    from sitcom_gym.world_model.dynamics import unroll

    windows = episodes.windows(horizon)
    windows = windows[windows[:, 1] % stride == 0]  # every stride-th start of each episode
    if not len(windows):
        raise ValueError(f"No episode has {horizon} steps to imagine.")
    imagined, imagined_states, rendered, true_states, words = [], [], [], [], []
    for start in progress(range(0, len(windows), batch), desc=desc):
        chunk = windows[start:start + batch]
        images, states, actions = episodes.gather(chunk, horizon)
        start = (world_model.frames_to_tensor(images[:, 0]), torch.from_numpy(states[:, 0]), torch.from_numpy(actions),
                 torch.from_numpy(episodes.history(chunk)))
        start = [t.to(device or "cpu") for t in start]
        with torch.no_grad():
            frames, pred_states = unroll(world_model, *start[:3], history=start[3])
        imagined.append(world_model.tensor_to_frames(frames.flatten(0, 1).cpu()))
        imagined_states.append(pred_states.flatten(0, 1).cpu().numpy())
        rendered.append(images[:, 1:].reshape(-1, *images.shape[2:]))
        true_states.append(states[:, 1:].reshape(-1, states.shape[-1]))
        words += [episodes.instructions[e] for e, _ in chunk for _ in range(horizon)]

    def normalise(s):
        return torch.from_numpy(((np.concatenate(s) - policy.state_mean) / policy.state_std).astype(np.float32))

    return FramePairs(torch.from_numpy(np.concatenate(imagined)), normalise(imagined_states),
                      torch.from_numpy(np.concatenate(rendered)), normalise(true_states),
                      torch.from_numpy(policy.word_tokenizer.encode(words)))


def as_input(images):
    """uint8 ``(B, H, W, 3)`` -> float ``(B, 3, H, W)`` in [0, 1], the VLA's input."""
    return images.permute(0, 3, 1, 2).float().div_(255.0)


def policy_outputs(model, images, words, states, with_objects: bool):
    """``(logits, objects or None)`` of ``model`` on uint8 frames."""
    state = states if model.config.use_state else None
    if with_objects:
        return model(as_input(images), words, state, return_objects=True)
    return model(as_input(images), words, state), None


def distillation_loss(cfg: VLAImaginationConfig, teacher, student, pairs: FramePairs, idx,
                      context: RunContext | None = None):
    """``(loss, terms)`` on the pairs ``idx`` (on ``context``'s device): KL from the teacher on rendered
    frames to the student on imagined and on rendered frames, plus (with ``object_weight``) the
    object estimates' L1."""
    import torch

    from sitcom_gym.world_model.losses import action_kl

    context = context or RunContext(torch.device("cpu"))
    rendered, words, true_states, imagined, imagined_states = context.to_device(
        pairs.rendered[idx], pairs.words[idx], pairs.true_states[idx], pairs.imagined[idx], pairs.imagined_states[idx])
    with_objects = cfg.object_weight > 0
    with context.autocast():
        with torch.no_grad():
            target_logits, target_objects = policy_outputs(teacher, rendered, words, true_states, with_objects)
        n = len(idx)
        logits, objects = policy_outputs(student, torch.cat([imagined, rendered]), words.repeat(2, 1),
                                         torch.cat([imagined_states, true_states]), with_objects)
        terms = {"imagined_kl": action_kl(target_logits, logits[:n]),
                 "rendered_kl": action_kl(target_logits, logits[n:])}
        if with_objects:
            terms["imagined_object_l1"] = (objects[:n] - target_objects).abs().mean()
            terms["rendered_object_l1"] = (objects[n:] - target_objects).abs().mean()
        loss = cfg.imagined_weight * (terms["imagined_kl"] + cfg.object_weight * terms.get("imagined_object_l1", 0.0)) \
            + cfg.rendered_weight * (terms["rendered_kl"] + cfg.object_weight * terms.get("rendered_object_l1", 0.0))
    return loss, {k: v.item() for k, v in terms.items()}


def validation_figures(teacher, student, policy, pairs: FramePairs, batch: int = 256) -> dict:
    """What acting on imagined frames costs, before (teacher) and after (student), on held-out pairs.

    Every figure compares with the teacher on the rendered twin (true state): the action-token KL, the
    greedy translation difference (mm) and, with an object head, the source-object estimate's
    difference (cm). ``rendered_*`` is the student on the rendered frames themselves.
    """
    import torch

    from sitcom_gym.world_model.losses import action_kl

    with_objects = teacher.object_head is not None
    xyz_std = torch.as_tensor(np.asarray(policy.state_std[:3], np.float32))
    sums: dict[str, float] = {}
    for start in range(0, len(pairs.words), batch):
        idx = torch.arange(start, min(start + batch, len(pairs.words)))
        with torch.no_grad():
            target, target_obj = policy_outputs(teacher, pairs.rendered[idx], pairs.words[idx],
                                                pairs.true_states[idx], with_objects)
            runs = {"teacher_imagined": (teacher, pairs.imagined, pairs.imagined_states),
                    "student_imagined": (student, pairs.imagined, pairs.imagined_states),
                    "student_rendered": (student, pairs.rendered, pairs.true_states)}
            target_xyz = policy.action_tokenizer.decode(target.argmax(-1).numpy())[:, :3]
            for name, (model, images, states) in runs.items():
                logits, obj = policy_outputs(model, images[idx], pairs.words[idx], states[idx], with_objects)
                xyz = policy.action_tokenizer.decode(logits.argmax(-1).numpy())[:, :3]
                figures = {"kl": action_kl(target, logits).item() * len(idx),
                           "action_mm": float(np.linalg.norm(xyz - target_xyz, axis=1).sum() * 1000)}
                if with_objects:
                    figures["source_cm"] = float(((obj[:, :3] - target_obj[:, :3]) * xyz_std).norm(dim=1).sum() * 100)
                for key, value in figures.items():
                    sums[f"{name}_{key}"] = sums.get(f"{name}_{key}", 0.0) + value
    return {key: round(value / len(pairs.words), 5) for key, value in sums.items()}


# ---------------------------------------------------------------------- main
def train(cfg: VLAImaginationConfig) -> dict:
    """Runs the fine-tune ``cfg`` describes; returns a summary (validation figures, time)."""
    import torch

    from sitcom_gym.catalog import check_training_episodes
    from sitcom_gym.data.episodes import read_meta
    from sitcom_gym.policies.adapters import load_policy
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.dynamics import DynamicsModel

    cfg.validate()
    context = start_run(cfg)
    train_files = dataset_files(cfg.data_dirs, cfg.holdout_every, "train")
    held_files = dataset_files(cfg.data_dirs, cfg.holdout_every, "heldout")
    check_training_episodes([read_meta(f).get("seed") for f in train_files + held_files],
                            f"vla_imagination data {list(cfg.data_dirs)}")
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = out_dir / "checkpoint.pt"

    teacher_policy = load_policy(cfg.policy)
    if not hasattr(teacher_policy, "model"):
        raise ValueError(f"policy {cfg.policy!r} is not a compact VLA; only its weights can be fine-tuned.")
    if cfg.object_weight > 0 and teacher_policy.model.object_head is None:
        raise ValueError(f"object_weight {cfg.object_weight} needs a VLA with an object head; {cfg.policy!r} has none.")
    teacher = teacher_policy.model.eval().requires_grad_(False).to(context.device)
    world_model = DynamicsModel.from_checkpoint(cfg.world_model, image_size=teacher.config.image_size)
    world_model.requires_grad_(False).to(context.device)

    student_policy = load_policy(cfg.policy)
    student_policy.model.to(context.device)
    optimizer = torch.optim.AdamW(student_policy.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, train_seconds, recent = 0, 0.0, []
    if cfg.resume and ckpt_path.exists():
        from sitcom_gym.policies.vla import VLAPolicy

        saved = load_checkpoint(ckpt_path, expected_kind=RUN_KIND)
        changed = config_changes(saved["config"], cfg, ignore=RESUMABLE_CHANGES)
        if changed:
            raise ValueError(f"Run checkpoint {ckpt_path} was written with a different config ({changed}); "
                             f"use another out_dir or --resume false.")
        student_policy = VLAPolicy.from_state_dict(saved["policy"], source=f"Run checkpoint {ckpt_path}")
        student_policy.model.to(context.device)  # the checkpoint was loaded to the CPU, whatever its device
        optimizer = torch.optim.AdamW(student_policy.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        optimizer.load_state_dict(saved["optimizer"])
        step, train_seconds, recent = int(saved["step"]), float(saved["train_seconds"]), list(saved["recent"])
    student = student_policy.model
    metrics = MetricsLog(out_dir / "metrics.jsonl", resume_step=step or None)
    atomic_write_text(out_dir / "config.json", json.dumps(config_dict(cfg), indent=1))

    size = teacher.config.image_size
    train_eps = load_episodes(train_files, size, min_steps=cfg.horizon)
    pairs = imagine_pairs(world_model, teacher_policy, train_eps, cfg.horizon, cfg.window_stride,
                          device=context.device)
    held = None  # folders of fewer than holdout_every episodes hold none out: no validation figures
    if held_files:
        held = imagine_pairs(world_model, teacher_policy, load_episodes(held_files, size, min_steps=cfg.horizon),
                             cfg.horizon, cfg.window_stride, desc="imagine held-out", device=context.device)

    def validate(at: int) -> None:
        if held is not None:
            metrics.log(step=at, **validation_figures(cpu_copy(teacher), cpu_copy(student), teacher_policy, held))

    def meta(at: int) -> dict:
        return {"name": "compact-vla", "trainer": "vla_imagination", "config": config_dict(cfg), "step": at,
                "train_seconds": round(train_seconds, 1), "pairs": len(pairs.words), "episodes": len(train_eps),
                **context.record()}

    def save(at: int) -> None:
        save_checkpoint(ckpt_path, {"kind": RUN_KIND, "config": config_dict(cfg), "step": at, **context.record(),
                                    "train_seconds": train_seconds, "policy": student_policy.state_dict(meta(at)),
                                    "optimizer": optimizer.state_dict(), "recent": recent[-cfg.log_every:]})

    if step == 0:
        validate(0)
    bar = progress(range(step, cfg.steps), desc=f"vla_imagination {out_dir.name}", initial=step, total=cfg.steps)
    for step in bar:
        tick = time.perf_counter()
        student.train()
        rng = np.random.default_rng([cfg.seed, step])
        idx = torch.from_numpy(rng.integers(0, len(pairs.words), size=cfg.batch_size))
        loss, terms = distillation_loss(cfg, teacher, student, pairs, idx, context)
        optimizer_step(optimizer, loss, student.parameters(), learning_rate(cfg, step), cfg.grad_clip)
        student.eval()
        train_seconds += time.perf_counter() - tick
        recent.append({"loss": loss.item(), **terms})

        done = step + 1
        if done % cfg.log_every == 0 or done == cfg.steps:
            window = recent[-cfg.log_every:]
            means = {k: float(np.mean([r[k] for r in window])) for k in window[0]}
            metrics.log(step=done, **means, lr=learning_rate(cfg, step), train_seconds=round(train_seconds, 2))
            bar.set_postfix(imagined_kl=f"{means['imagined_kl']:.3f}", rendered_kl=f"{means['rendered_kl']:.3f}")
        if (cfg.eval_every and done % cfg.eval_every == 0) or done == cfg.steps:
            validate(done)
        if done % cfg.checkpoint_every == 0 or done == cfg.steps:
            save(done)
    bar.close()

    student.cpu()  # the exported policy holds CPU tensors, whatever the training device
    policy_path = student_policy.save(out_dir / "policy.pt", meta=meta(cfg.steps))
    if cfg.export_path:
        atomic_write_bytes(cfg.export_path, policy_path.read_bytes())
    validation = [r for r in metrics.read() if "student_imagined_kl" in r]
    summary = {"steps": cfg.steps, "train_seconds": round(train_seconds, 1), "pairs": len(pairs.words),
               "held_out_pairs": len(held.words) if held is not None else 0, "episodes": len(train_eps),
               "validation_before": validation[0] if validation else None,
               "validation_after": validation[-1] if validation else None, **context.record()}
    atomic_write_text(out_dir / "summary.json", json.dumps(summary, indent=1))
    return summary


def main(argv=None) -> None:
    json.dump(train(parse_config(VLAImaginationConfig, argv)), sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
