"""Dynamics trainer smoke tests on a tiny synthetic dataset: loss goes down, resume, bad input."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from sitcom_gym.data.episodes import Episode, read_episode, write_episode
from sitcom_gym.trainers.common import make_config
from sitcom_gym.trainers.dynamics import DynamicsTrainConfig, train

TINY_PATCH = dict(image_size=16, patch_size=8, dim=32, heads=2, encoder_layers=1, decoder_layers=1)
TINY_CONV = dict(image_size=16, patch_size=4, channels=8, encoder_blocks=1, middle_blocks=1, decoder_blocks=1,
                 cond_dim=16)


def _square_episode(seed: int, size: int = 16, steps: int = 12) -> Episode:
    """A bright square that moves by the action's (dx, dy): learnable dynamics."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(3, size - 7, 2)
    actions = np.zeros((steps, 7), np.float32)
    actions[:, :2] = rng.uniform(-0.05, 0.05, (steps, 2))
    images, states = [], []
    for t in range(steps + 1):
        img = np.full((size, size, 3), 30, np.uint8)
        x, y = np.clip(pos.round().astype(int), 0, size - 4)
        img[y:y + 4, x:x + 4] = (250, 200, 50)
        images.append(img)
        states.append(np.r_[pos / size, np.zeros(5)].astype(np.float32))
        if t < steps:
            pos = np.clip(pos + actions[t, :2] * 40, 0, size - 4)
    return Episode(images=np.stack(images), states=np.stack(states), actions=actions,
                   rewards=np.zeros(steps, np.float32), reward_terms={"dense": np.zeros(steps, np.float32)},
                   flags={"is_success": np.zeros(steps, bool)}, instruction="move the square",
                   meta={"seed": seed, "success": False})


@pytest.fixture(scope="module")
def square_data(tmp_path_factory):
    folder = tmp_path_factory.mktemp("squares")
    for i in range(6):
        write_episode(folder / f"episode_{i:06d}.hdf5", _square_episode(i))
    return folder


def _cfg(folder, out, patch=None, conv=None, **overrides):
    """A tiny run: a patch transformer (``patch``: its fields over TINY_PATCH), or with ``conv`` a
    conv model (its fields over TINY_CONV, or only those given with an init_checkpoint)."""
    values = dict(data_dirs=[str(folder)], out_dir=str(out), steps=40, batch_size=16, lr=3e-3, warmup_steps=1,
                  perceptual_weight=0.0, holdout_every=3, log_every=5, checkpoint_every=10)
    if conv is None:
        values.update(arch="patch_transformer", patch_transformer={**TINY_PATCH, **(patch or {})})
    else:
        values.update(arch="conv_film", conv_film=conv if "init_checkpoint" in overrides else {**TINY_CONV, **conv})
    values.update(overrides)
    return make_config(DynamicsTrainConfig, values)


def _fixed_batch_loss(model_path, folder):
    """The trainer's objective (pixel L1 + state L1, default weights, no LPIPS) on every train transition."""
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.dynamics import DynamicsModel
    from sitcom_gym.world_model.losses import DynamicsLoss

    model = DynamicsModel.from_checkpoint(model_path)
    data = load_episodes(dataset_files([folder], 3, "train"))
    imgs, states, actions = data.gather(data.windows(1), 1)
    frames = torch.from_numpy(imgs).permute(0, 1, 4, 2, 3).float() / 255
    states = torch.from_numpy(states)
    with torch.no_grad():
        pred, pred_state = model(frames[:, 0], states[:, 0], torch.from_numpy(actions[:, 0]))
        loss, _ = DynamicsLoss(perceptual_weight=0.0)(pred, frames[:, 1], pred_state, states[:, 1], model.state_std)
    return float(loss)


def test_tiny_run_lowers_loss_and_writes_outputs(square_data, tmp_path):
    short = train(_cfg(square_data, tmp_path / "short", steps=1))
    long = train(_cfg(square_data, tmp_path / "long", steps=60))
    assert short["steps"] == 1 and long["steps"] == 60
    assert _fixed_batch_loss(tmp_path / "long" / "model.pt", square_data) < \
        0.9 * _fixed_batch_loss(tmp_path / "short" / "model.pt", square_data)
    lines = [json.loads(x) for x in (tmp_path / "long" / "metrics.jsonl").read_text().splitlines()]
    assert lines[0]["event"] == "start" and lines[0]["perceptual_loss"] == "none"
    assert lines[-1]["event"] == "end"
    ckpt = torch.load(tmp_path / "long" / "model.pt", weights_only=False)
    assert ckpt["arch"] == "patch_transformer" and ckpt["config"]["image_size"] == 16
    assert ckpt["perceptual_loss"] == "none" and ckpt["l_train"] == 1


def test_dagger_run_and_resume_from_checkpoint(square_data, tmp_path):
    out = tmp_path / "dagger"
    first = train(_cfg(square_data, out, steps=10, l_train=3))
    assert first["steps"] == 10
    resumed = train(_cfg(square_data, out, steps=15, l_train=3))
    assert resumed["steps"] == 15
    steps = [json.loads(x)["step"] for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[0] == 0  # one start, no duplicated steps after the resume
    with pytest.raises(ValueError, match="different config"):
        train(_cfg(square_data, out, steps=20, l_train=2))


def test_resume_false_starts_the_run_again_with_another_config(square_data, tmp_path):
    out = tmp_path / "again"
    train(_cfg(square_data, out, steps=4))
    train(_cfg(square_data, out, steps=4, lr=1e-3, resume=False))  # resumed, another lr would be an error
    events = [json.loads(x).get("event") for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert events.count("start") == 1 and events.count("end") == 1
    assert torch.load(out / "checkpoint.pt", weights_only=False)["train_config"]["lr"] == 1e-3


def test_fine_tune_from_checkpoint_and_size_mismatch(square_data, tmp_path):
    train(_cfg(square_data, tmp_path / "base", steps=3))
    fine = train(_cfg(square_data, tmp_path / "fine", steps=3, init_checkpoint=str(tmp_path / "base" / "model.pt")))
    assert fine["steps"] == 3
    with pytest.raises(ValueError, match="trained on 16x16"):
        train(_cfg(square_data, tmp_path / "bad", steps=3, init_checkpoint=str(tmp_path / "base" / "model.pt"),
                   patch=dict(image_size=32, patch_size=8)))
    with pytest.raises(ValueError, match="16x16 frames; this model takes 32x32"):
        train(_cfg(square_data, tmp_path / "bad2", steps=3, patch=dict(image_size=32)))
    with pytest.raises(ValueError, match="is a patch_transformer model, but arch is 'conv_film'"):
        train(_cfg(square_data, tmp_path / "bad3", steps=3, init_checkpoint=str(tmp_path / "base" / "model.pt"),
                   conv=dict(image_size=16)))


def test_config_rejects_bad_values(square_data, tmp_path):
    with pytest.raises(ValueError, match="l_train"):
        _cfg(square_data, tmp_path, l_train=0)
    with pytest.raises(ValueError, match="Unknown config key"):
        _cfg(square_data, tmp_path, unroll=3)
    with pytest.raises(ValueError, match="Unknown config key"):  # the flat model section of before 1.0
        _cfg(square_data, tmp_path, model={"arch": "conv_film"})
    with pytest.raises(ValueError, match="Unknown dynamics architecture 'unet3d'"):
        _cfg(square_data, tmp_path, arch="unet3d")
    with pytest.raises(ValueError, match="The patch_transformer section is set but arch is 'conv_film'"):
        _cfg(square_data, tmp_path, arch="conv_film")
    with pytest.raises(ValueError, match="'conv_film': channels must be a multiple of 8"):
        _cfg(square_data, tmp_path, conv=dict(channels=12))


def test_the_architecture_is_chosen_on_the_command_line():
    from sitcom_gym.config import parse_config

    cfg = parse_config(DynamicsTrainConfig, ["--conv_film.channels", "16", "--conv_film.history", "true"])
    assert cfg.arch == "conv_film" and cfg.architecture == dataclasses.replace(cfg.conv_film, channels=16, history=True)
    patch = parse_config(DynamicsTrainConfig, ["--arch", "patch_transformer", "--patch_transformer.dim", "32"])
    assert patch.architecture.dim == 32 and patch.conv_film == type(cfg.conv_film)()


def test_curriculum_runs_its_phases_and_a_killed_run_resumes_bit_identically(square_data, tmp_path, monkeypatch):
    import sitcom_gym.world_model.dynamics as dynamics

    conv = dict(conv=dict(cond_dim=8), checkpoint_every=2, log_every=2)
    cfg = _cfg(square_data, tmp_path / "killed", curriculum=["1:8:4", "3:4:4"], **conv)
    assert cfg.total_steps == 8 and cfg.phase_at(3) == (1, 8) and cfg.phase_at(4) == (3, 4)
    real_unroll, calls = dynamics.unroll, []

    def dying_unroll(*args, **kwargs):
        calls.append(1)
        if len(calls) == 7:  # step 7 of 8, after the checkpoint of step 6 (phase 2)
            raise KeyboardInterrupt
        return real_unroll(*args, **kwargs)

    monkeypatch.setattr(dynamics, "unroll", dying_unroll)
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    monkeypatch.setattr(dynamics, "unroll", real_unroll)
    assert train(cfg)["steps"] == 8
    lines = [json.loads(x) for x in (tmp_path / "killed" / "metrics.jsonl").read_text().splitlines()]
    assert {x["l_train"] for x in lines if "event" not in x} == {1, 3}
    ckpt = torch.load(tmp_path / "killed" / "model.pt", weights_only=False)
    assert ckpt["arch"] == "conv_film" and ckpt["curriculum"] == [[1, 8, 4], [3, 4, 4]]
    train(_cfg(square_data, tmp_path / "straight", curriculum=["1:8:4", "3:4:4"], **conv))
    straight = torch.load(tmp_path / "straight" / "model.pt", weights_only=False)["model"]
    for key, value in ckpt["model"].items():
        torch.testing.assert_close(value, straight[key], rtol=0, atol=0)


def test_curriculum_entries_are_checked(square_data, tmp_path):
    with pytest.raises(ValueError, match="'3x16'"):
        _cfg(square_data, tmp_path, curriculum=["3x16"])
    with pytest.raises(ValueError, match="'0:4:10'"):
        _cfg(square_data, tmp_path, curriculum=["0:4:10"])



def test_policy_consistency_loss_runs_in_the_trainer(square_data, tmp_path, monkeypatch):
    from tiny_vla import tiny_vla

    from sitcom_gym.world_model.losses import PolicyConsistencyLoss

    vla_path = tiny_vla().save(tmp_path / "vla.pt")
    out = tmp_path / "run"
    computed, forward = [], PolicyConsistencyLoss.forward

    def recording_forward(self, *args):
        loss, terms = forward(self, *args)
        computed.append(terms)
        return loss, terms

    with monkeypatch.context() as patch:
        patch.setattr(PolicyConsistencyLoss, "forward", recording_forward)
        train(_cfg(square_data, out, steps=10, l_train=2, policy_loss_policy=str(vla_path), policy_action_weight=1.0,
                   policy_object_weight=1.0, policy_loss_frames=4))
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    logged = [r for r in rows if "policy_kl" in r]
    # one loss call per step; each log line holds the mean of its 5 steps' terms
    assert len(computed) == 10 and [r["step"] for r in logged] == [5, 10]
    for row, window in zip(logged, (computed[:5], computed[5:])):
        for term in ("policy_kl", "object_l1"):
            assert row[term] == pytest.approx(np.mean([t[term] for t in window]), rel=1e-9), (row["step"], term)
    assert all(t["policy_kl"] > 0 and t["object_l1"] > 0 for t in computed)  # the imagined frames differ
    # The loss reaches the gradient: the same run (same seed, data and policy calls) with a weight of
    # 1e-12 ends elsewhere.
    train(_cfg(square_data, tmp_path / "faint", steps=10, l_train=2, policy_loss_policy=str(vla_path),
               policy_action_weight=1e-12, policy_object_weight=0.0, policy_loss_frames=4))
    with_loss = torch.load(out / "model.pt", weights_only=False)["model"]
    without = torch.load(tmp_path / "faint" / "model.pt", weights_only=False)["model"]
    assert with_loss.keys() == without.keys()
    assert any(not torch.equal(with_loss[k], without[k]) for k in with_loss)
    with pytest.raises(ValueError, match="go together"):
        _cfg(square_data, tmp_path / "bad", policy_loss_policy=str(vla_path))
    with pytest.raises(ValueError, match="go together"):
        _cfg(square_data, tmp_path / "bad", policy_action_weight=1.0)
    with pytest.raises(ValueError, match="reads 16 px frames but the world model makes 32 px"):
        train(_cfg(square_data, tmp_path / "bad_size", steps=2, patch={"image_size": 32},
                   policy_loss_policy=str(vla_path), policy_action_weight=1.0))


def test_fine_tune_adds_the_painted_arm_input(square_data, tmp_path):
    train(_cfg(square_data, tmp_path / "base", steps=2, conv={}))
    base = torch.load(tmp_path / "base" / "model.pt", weights_only=False)
    summary = train(_cfg(square_data, tmp_path / "painted", steps=3, l_train=2, batch_size=4,
                         init_checkpoint=str(tmp_path / "base" / "model.pt"), conv={"image_size": 16, "arm_input": "sim"}))
    assert summary["steps"] == 3 and np.isfinite(summary["final_loss"])
    painted = torch.load(tmp_path / "painted" / "model.pt", weights_only=False)
    assert painted["config"]["arm_input"] == "sim" and base["config"]["arm_input"] == ""
    for name in ("arm_merge.weight", "arm_gate.weight"):  # added to the checkpoint, moved from their zero start
        assert name not in base["model"] and painted["model"][name].abs().sum() > 0
    # the patch transformer has no such input: a clear error, not a silent plain fine-tune
    with pytest.raises(ValueError, match="The conv_film section is set but arch is 'patch_transformer'"):
        _cfg(square_data, tmp_path / "bad", init_checkpoint=str(tmp_path / "base" / "model.pt"),
             conv_film={"arm_input": "sim"})


def test_fine_tune_adds_a_background_measured_on_the_training_frames(square_data, tmp_path):
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.dynamics import DynamicsModel

    train(_cfg(square_data, tmp_path / "base", steps=2, conv={}))
    summary = train(_cfg(square_data, tmp_path / "recall", steps=4, init_checkpoint=str(tmp_path / "base" / "model.pt"),
                         conv=dict(image_size=16, background=True)))
    assert summary["steps"] == 4 and np.isfinite(summary["final_loss"])
    model = DynamicsModel.from_checkpoint(tmp_path / "recall" / "model.pt")
    assert model.config.background and model.has_background
    train_frames = np.concatenate(load_episodes(dataset_files([square_data], 3, "train"), image_size=16).images)
    lower_median = np.sort(train_frames, axis=0)[(len(train_frames) - 1) // 2]  # torch's median of an even count
    np.testing.assert_array_equal(model.tensor_to_frames(model.background)[0], lower_median)
    assert model.background_gate.weight.abs().sum() > 0  # moved away from its zero start
    # fine-tuned further on other frames, the model keeps the background it was trained with
    inverted = tmp_path / "inverted"
    for path in sorted(square_data.glob("*.hdf5")):
        episode = read_episode(path)
        write_episode(inverted / path.name, dataclasses.replace(episode, images=255 - episode.images))
    train(_cfg(inverted, tmp_path / "again", steps=2, init_checkpoint=str(tmp_path / "recall" / "model.pt"),
               conv=dict(image_size=16, background=True)))
    again = DynamicsModel.from_checkpoint(tmp_path / "again" / "model.pt")
    torch.testing.assert_close(again.background, model.background)


def test_fine_tune_adds_the_history_input_and_feeds_each_window_its_previous_step(square_data, tmp_path, monkeypatch):
    from sitcom_gym.world_model import dynamics
    from sitcom_gym.world_model.data import dataset_files, load_episodes

    train(_cfg(square_data, tmp_path / "base", steps=2, conv={}))
    given, real_unroll = [], dynamics.unroll

    def recording_unroll(*args, **kwargs):
        given.append(kwargs["history"].numpy().copy())
        return real_unroll(*args, **kwargs)

    monkeypatch.setattr(dynamics, "unroll", recording_unroll)
    summary = train(_cfg(square_data, tmp_path / "history", steps=4, l_train=2, batch_size=8,
                         init_checkpoint=str(tmp_path / "base" / "model.pt"), conv=dict(image_size=16, history=True)))
    assert summary["steps"] == 4 and np.isfinite(summary["final_loss"])
    model = dynamics.DynamicsModel.from_checkpoint(tmp_path / "history" / "model.pt")
    assert model.reads_history and model.history_in.weight.abs().sum() > 0  # moved from its zero start
    data = load_episodes(dataset_files([square_data], 3, "train"), image_size=16)
    steps = {tuple(np.r_[a[t - 1], s[t] - s[t - 1]]) for s, a in zip(data.states, data.actions)
             for t in range(1, len(a))}
    rows = np.concatenate(given)[:, :14]  # the previous step (the target's offset is tested in test_data)
    assert len(given) == 4 and np.concatenate(given).shape[1] == 17 and np.abs(rows).sum() > 0
    assert all(not row.any() or tuple(row) in steps for row in rows)  # zeros at an episode's start


def test_fine_tune_fits_the_proprio_mlp_first(square_data, tmp_path):
    import time

    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.dynamics import DynamicsModel

    conv = dict(history=True)
    train(_cfg(square_data, tmp_path / "base", steps=2, conv=conv))
    with pytest.raises(ValueError, match="proprio_steps 5 fits the proprio MLP, but conv_film.proprio_hidden is 0"):
        _cfg(square_data, tmp_path / "bad", proprio_steps=5, conv=conv)
    with pytest.raises(ValueError, match=r"steps must be >= 1 \(0 only to fit the proprio MLP alone"):
        _cfg(square_data, tmp_path / "bad", steps=0, conv=conv)
    grow = dict(image_size=16, history=True, proprio_hidden=32)
    started = time.perf_counter()
    summary = train(_cfg(square_data, tmp_path / "proprio", steps=0, l_train=2,
                         init_checkpoint=str(tmp_path / "base" / "model.pt"),
                         proprio_steps=300, proprio_batch=32, conv=grow))
    wall_seconds = time.perf_counter() - started
    assert summary["steps"] == 0 and 0 < summary["proprio_seconds"] <= wall_seconds  # the fit alone, timed within the run
    again = train(_cfg(square_data, tmp_path / "proprio", steps=0, l_train=2,
                       init_checkpoint=str(tmp_path / "base" / "model.pt"),
                       proprio_steps=300, proprio_batch=32, conv=grow))
    assert again["proprio_seconds"] == summary["proprio_seconds"]  # a rerun finds the fit done and keeps its record
    model = DynamicsModel.from_checkpoint(tmp_path / "proprio" / "model.pt")
    assert model.config.proprio_hidden == 32
    start = json.loads((tmp_path / "proprio" / "metrics.jsonl").read_text().splitlines()[0])
    assert start["proprio_loss"] == summary["proprio_loss"] and start["proprio_seconds"] == summary["proprio_seconds"]
    # the fitted MLP predicts the square's move from the action: better than "no change" by half
    data = load_episodes(dataset_files([square_data], 3, "train"), image_size=16)
    pairs = data.windows(1)
    _, states, actions = data.gather(pairs, 1)
    with torch.no_grad():
        predicted = model.proprio_step(torch.from_numpy(states[:, 0]), torch.from_numpy(actions[:, 0]),
                                       torch.from_numpy(data.history(pairs))).numpy()
    moved = np.abs(states[:, 1, :2] - states[:, 0, :2]).mean()
    assert np.abs(predicted[:, :2] - states[:, 1, :2]).mean() < 0.5 * moved


def test_the_gpu_recipe_parses_and_trains_two_steps_on_the_cpu(tmp_path):
    """configs/dynamics_gpu.yaml (the optional pipeline group gpu_world_model) on 64 px squares: the
    recipe as written, with only its data, policy, budget and device replaced."""
    from pathlib import Path

    from tiny_vla import tiny_vla

    from sitcom_gym.config import load_yaml
    from sitcom_gym.world_model.dynamics import DynamicsModel

    recipe = load_yaml(Path(__file__).resolve().parents[2] / "configs" / "dynamics_gpu.yaml")
    cfg = make_config(DynamicsTrainConfig, recipe)
    assert (cfg.device, cfg.precision, cfg.init_checkpoint, cfg.total_steps) == ("cuda", "bf16", "", 40_000)
    assert (cfg.conv_film.channels, cfg.conv_film.arm_input, cfg.conv_film.background, cfg.conv_film.history,
            cfg.conv_film.proprio_hidden) == (96, "sim", True, True, 512)
    for i in range(6):
        write_episode(tmp_path / "squares" / f"episode_{i:06d}.hdf5", _square_episode(i, size=64))
    vla = tiny_vla(64).save(tmp_path / "vla.pt")
    summary = train(make_config(DynamicsTrainConfig, {
        **recipe, "data_dirs": [str(tmp_path / "squares")], "out_dir": str(tmp_path / "run"), "device": "cpu",
        "num_threads": 2, "curriculum": ["2:2:2"], "warmup_steps": 1, "proprio_steps": 2, "proprio_batch": 8,
        "policy_loss_policy": str(vla), "policy_loss_frames": 2, "perceptual_batch": 2, "perceptual_every": 1}))
    assert summary["steps"] == 2 and np.isfinite(summary["final_loss"]) and summary["perceptual_loss"] != "none"
    model = DynamicsModel.from_checkpoint(tmp_path / "run" / "model.pt")
    assert model.config == cfg.conv_film and model.has_background
    assert torch.load(tmp_path / "run" / "model.pt", weights_only=False)["precision"] == "bf16"
