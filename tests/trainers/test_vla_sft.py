"""The VLA SFT trainer on a tiny synthetic dataset: loss goes down, runs resume, bad resumes fail."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from sitcom_gym.data.episodes import Episode, episode_path, write_episode
from sitcom_gym.trainers import vla_sft
from sitcom_gym.trainers.common import make_config

INSTRUCTIONS = {"put_carrot_on_plate": "put carrot on plate", "put_spoon_on_towel": "put the spoon on the towel"}


def _write_dataset(folder, episodes_per_task=2, steps=12, seed=0):
    """Episodes whose actions depend on the instruction and on the image brightness (learnable)."""
    rng = np.random.default_rng(seed)
    i = 0
    for k, (task, text) in enumerate(INSTRUCTIONS.items()):
        for e in range(episodes_per_task):
            bright = rng.integers(0, 2, steps + 1)
            images = (rng.integers(0, 60, (steps + 1, 64, 64, 3)) + 180 * bright[:, None, None, None]).astype(np.uint8)
            actions = np.zeros((steps, 7), np.float32)
            actions[:, 0] = 0.04 if k == 0 else -0.04
            actions[:, 1] = np.where(bright[:-1] == 1, 0.03, -0.03)
            actions[:, 6] = np.where(bright[:-1] == 1, 1.0, -1.0)
            actions[:, 2:6] = rng.normal(0, 0.002, (steps, 4))
            states = rng.normal(0, 0.1, (steps + 1, 7)).astype(np.float32)
            flags = {"is_success": np.zeros(steps, bool), "partial_success": np.zeros(steps, bool)}
            ep = Episode(images, states, actions, np.zeros(steps, np.float32), {"r": np.zeros(steps, np.float32)},
                         flags, text, {"task": task, "domain": "sim", "seed": e})
            write_episode(episode_path(folder, i), ep)
            i += 1
    return folder


def _config(tmp_path, data, run="run", **overrides):
    """A tiny run's config; architecture overrides (``keypoints=8``) go into the nested ``model``."""
    import dataclasses

    from sitcom_gym.policies.vla import VLAConfig

    model = dict(patch_size=16, d_model=32, depth=1, heads=2)
    arch = {f.name for f in dataclasses.fields(VLAConfig)}
    model.update({k: overrides.pop(k) for k in list(overrides) if k in arch})
    values = dict(data_dirs=[str(data)], out_dir=str(tmp_path / run), steps=30, batch_size=16, lr=3e-3,
                  warmup_steps=5, model=model, eval_every=0, checkpoint_every=10, log_every=5, num_threads=1, seed=0)
    values.update(overrides)
    return make_config(vla_sft.VLASFTConfig, values)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _write_dataset(tmp_path_factory.mktemp("vla_data"))


def test_smoke_run_lowers_loss_and_exports(tmp_path, dataset, monkeypatch):
    cfg = _config(tmp_path, dataset, steps=60, export_path=str(tmp_path / "export" / "vla.pt"),
                  eval_every=60, eval_episodes_per_task=1, eval_tasks=["put_carrot_on_plate"])
    real_evaluate, evaluations = vla_sft.evaluate_policy, []

    def recording_evaluate(*args, **kwargs):
        evaluations.append((args, real_evaluate(*args, **kwargs)))
        return evaluations[-1][1]

    monkeypatch.setattr(vla_sft, "evaluate_policy", recording_evaluate)
    summary = vla_sft.train(cfg)
    log = [row for row in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    rows = [json.loads(r) for r in log]
    losses = [r["loss"] for r in rows if "loss" in r]
    assert losses[-1] < 0.6 * losses[0], losses
    assert summary["frames"] == 4 * 12 and summary["episodes"] == 4
    evals = [r for r in rows if "val_success" in r]
    # the periodic check ran once, on validation seeds, and its log line is what it measured
    ((args, result),) = evaluations
    assert (list(args[1]), *args[2:]) == (["put_carrot_on_plate"], 1, "sim", 90_000)
    assert len(evals) == 1 and evals[0]["step"] == 60
    assert evals[0]["val_success"] == result["mean"]["success"]
    assert evals[0]["val_partial_success"] == result["mean"]["partial_success"]
    from sitcom_gym.policies.adapters import load_policy

    policy = load_policy(tmp_path / "export" / "vla.pt")
    again = real_evaluate(policy, ["put_carrot_on_plate"], 1, "sim", 90_000, show_progress=False)
    assert again == result  # the exported weights are the evaluated ones (greedy rollouts are deterministic)
    obs = {"image": np.full((64, 64, 3), 220, np.uint8), "instruction": "put carrot on plate",
           "state": np.zeros(7, np.float32)}
    action = policy.act(obs)
    assert action[0] > 0.02 and action[6] > 0.5  # learned: carrot -> +x, bright -> open


def test_sft_from_init_refits_action_stats(tmp_path, dataset):
    from sitcom_gym.policies.adapters import load_policy
    from sitcom_gym.policies.tokenizer import ActionTokenizer

    vla_sft.train(_config(tmp_path, dataset, run="base", steps=10))
    base = load_policy(tmp_path / "base" / "policy.pt").action_tokenizer
    cfg = _config(tmp_path, dataset, run="sft", steps=10, init_from=str(tmp_path / "base" / "policy.pt"),
                  episodes_per_task=1)
    summary = vla_sft.train(cfg)
    assert summary["episodes"] == 2
    state = torch.load(tmp_path / "sft" / "policy.pt", weights_only=False)
    assert state["meta"]["config"]["init_from"].endswith("policy.pt")
    # the SFT tokenizer's 1st/99th percentiles are those of the SFT data (not the base's)
    frames = vla_sft.load_frames(cfg.data_dirs, cfg.episodes_per_task, cfg.max_seed, cfg.drop_noops, cfg.trim_idle_tail,
                                 cfg.noop_translation, cfg.noop_rotation, cfg.gripper_lookahead)
    expected = ActionTokenizer.fit(frames.actions, base.num_bins)
    sft = load_policy(tmp_path / "sft" / "policy.pt").action_tokenizer
    np.testing.assert_array_equal(sft.low, expected.low)
    np.testing.assert_array_equal(sft.high, expected.high)
    assert not (np.array_equal(sft.low, base.low) and np.array_equal(sft.high, base.high))
    # and without refitting the base's stay
    vla_sft.train(_config(tmp_path, dataset, run="kept", steps=10, init_from=str(tmp_path / "base" / "policy.pt"),
                          episodes_per_task=1, refit_action_stats=False))
    kept = load_policy(tmp_path / "kept" / "policy.pt").action_tokenizer
    np.testing.assert_array_equal(kept.low, base.low)
    np.testing.assert_array_equal(kept.high, base.high)


def test_interrupted_run_resumes_to_the_same_weights(tmp_path, dataset, monkeypatch):
    vla_sft.train(_config(tmp_path, dataset, run="straight"))
    real_save = vla_sft.save_checkpoint

    def save_then_die(path, state):
        real_save(path, state)
        if state["step"] == 20:
            raise KeyboardInterrupt  # killed right after the step-20 checkpoint

    monkeypatch.setattr(vla_sft, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        vla_sft.train(_config(tmp_path, dataset, run="killed"))
    monkeypatch.setattr(vla_sft, "save_checkpoint", real_save)
    assert torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=False)["step"] == 20
    vla_sft.train(_config(tmp_path, dataset, run="killed"))

    straight = torch.load(tmp_path / "straight" / "policy.pt", weights_only=False)["model"]
    resumed = torch.load(tmp_path / "killed" / "policy.pt", weights_only=False)["model"]
    for name in straight:
        torch.testing.assert_close(resumed[name], straight[name], rtol=0, atol=1e-6)
    steps = [json.loads(r)["step"] for r in (tmp_path / "killed" / "metrics.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and len(steps) == len(set(steps))


def test_resume_with_another_config_fails_clearly(tmp_path, dataset):
    vla_sft.train(_config(tmp_path, dataset, steps=10))
    with pytest.raises(ValueError, match="different config.*lr"):
        vla_sft.train(_config(tmp_path, dataset, steps=20, lr=1e-2))


def test_config_validation_and_cli_help(capsys):
    with pytest.raises(ValueError, match="eval_seed"):
        make_config(vla_sft.VLASFTConfig, {"eval_seed": 5})
    with pytest.raises(ValueError, match="Unknown eval task"):
        make_config(vla_sft.VLASFTConfig, {"eval_tasks": ["open_drawer"]})
    with pytest.raises(ValueError, match="object_loss must be one of.*'l2'"):
        make_config(vla_sft.VLASFTConfig, {"object_loss": "l2"})
    with pytest.raises(SystemExit):
        vla_sft.main(["--help"])
    assert "--init-from" in capsys.readouterr().out


def test_shipped_configs_parse():
    from pathlib import Path

    from sitcom_gym.trainers.common import parse_config

    root = Path(__file__).resolve().parents[2] / "configs"
    base = parse_config(vla_sft.VLASFTConfig, ["--config", str(root / "vla_base.yaml")])
    sft = parse_config(vla_sft.VLASFTConfig, ["--config", str(root / "vla_sft.yaml")])
    assert base.data_dirs == ("outputs/data/bridge_demos",) and not base.init_from and base.object_loss_weight > 0
    assert (base.model.keypoints, base.model.d_model, base.model.max_words, base.model.stem) == (32, 128, 12, "conv")
    assert sft.init_from.endswith("vla_base.pt") and sft.episodes_per_task == 25 and sft.eval_domain == "sim"
    assert base.out_dir == "outputs/runs/vla_base" and base.num_threads == 2 and len(sft.object_data_dirs) == 5


def test_nested_model_config_from_the_command_line():
    from sitcom_gym.trainers.common import config_changes, config_dict, parse_config

    cfg = parse_config(vla_sft.VLASFTConfig, ["--model.d-model", "48", "--model.keypoints", "4", "--steps", "7"])
    assert (cfg.model.d_model, cfg.model.keypoints, cfg.model.max_words, cfg.steps) == (48, 4, 12, 7)
    assert config_dict(cfg)["model"]["d_model"] == 48
    assert config_changes(config_dict(cfg), dataclasses.replace(cfg, steps=9)) == ["steps"]
    changed = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, depth=2))
    assert config_changes(config_dict(cfg), changed) == ["model.depth"]
    with pytest.raises(ValueError, match="'model'.*Unknown config key.*'width'"):
        make_config(vla_sft.VLASFTConfig, {"model": {"width": 3}})
    with pytest.raises(ValueError, match="'model' expects a mapping of VLAConfig fields"):
        make_config(vla_sft.VLASFTConfig, {"model": [1, 2]})
    with pytest.raises(ValueError, match="object_head is set from object_loss_weight"):
        make_config(vla_sft.VLASFTConfig, {"model": {"object_head": True, "keypoints": 4}})


def test_soft_token_loss_prefers_spread_around_the_true_bin():
    targets = torch.full((2, 7), 100)
    bins = torch.arange(256.0).expand(2, 7, 256)
    spread = -0.5 * ((bins - 100) / 4) ** 2  # the soft target itself, as logits
    one_hot = torch.where(bins == 100, 20.0, 0.0)
    torch.testing.assert_close(vla_sft.token_loss(spread, targets),
                               torch.nn.functional.cross_entropy(spread.reshape(-1, 256), targets.reshape(-1)))
    assert float(vla_sft.token_loss(one_hot, targets)) < float(vla_sft.token_loss(spread, targets))
    assert float(vla_sft.token_loss(spread, targets, 4.0)) < float(vla_sft.token_loss(one_hot, targets, 4.0))


def test_noop_mask_drops_only_transitions_that_change_nothing():
    steps = 5
    actions = np.zeros((steps, 7), np.float32)
    actions[0, 0] = 0.03  # a move
    actions[:, 6] = [1, 1, -1, -1, -1]  # the gripper command changes at step 2
    states = np.zeros((steps + 1, 7), np.float32)
    states[:, 6] = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5]  # fingers close during step 2 -> 3
    ep = Episode(np.zeros((steps + 1, 64, 64, 3), np.uint8), states, actions, np.zeros(steps, np.float32),
                 {"r": np.zeros(steps)}, {"is_success": np.zeros(steps, bool)}, "put carrot on plate", {})
    assert vla_sft.noop_mask(ep).tolist() == [False, True, False, True, True]


def test_idle_tail_mask_ignores_noise_but_keeps_the_last_move():
    rng = np.random.default_rng(0)
    steps = 8
    actions = rng.normal(0, 0.0025, (steps, 7)).astype(np.float32)  # a noisy demonstrator's idle jitter
    actions[2, 2] = 0.05  # the last real move
    actions[:, 6] = [1, 1, 1, -1, -1, -1, -1, -1]  # ... then a gripper change at step 3
    ep = Episode(np.zeros((steps + 1, 64, 64, 3), np.uint8), np.zeros((steps + 1, 7), np.float32), actions,
                 np.zeros(steps, np.float32), {"r": np.zeros(steps)}, {"is_success": np.zeros(steps, bool)}, "x", {})
    assert vla_sft.idle_tail_mask(ep).tolist() == [False] * 4 + [True] * 4


def test_gripper_lookahead_relabels_only_the_gripper():
    actions = np.zeros((6, 7), np.float32)
    actions[:, 0] = np.arange(6)
    actions[:, 6] = [1, 1, 1, -1, -1, 1]
    relabeled = vla_sft.gripper_lookahead_actions(actions, 2)
    assert relabeled[:, 6].tolist() == [1, -1, -1, 1, 1, 1]
    assert np.array_equal(relabeled[:, :6], actions[:, :6])
    assert np.array_equal(vla_sft.gripper_lookahead_actions(actions, 0), actions)


def test_load_frames_imitates_the_expert_labels_of_dagger_episodes(tmp_path):
    steps = 6
    executed = np.zeros((steps, 7), np.float32)  # the policy stood still ...
    labels = np.zeros((steps, 7), np.float32)
    labels[:, 0] = 0.03  # ... where the expert would have moved, then closed the gripper
    labels[:, 6] = [1, 1, 1, -1, -1, -1]
    ep = Episode(np.zeros((steps + 1, 64, 64, 3), np.uint8), np.zeros((steps + 1, 7), np.float32), executed,
                 np.zeros(steps, np.float32), {"r": np.zeros(steps, np.float32)},
                 {"is_success": np.zeros(steps, bool)}, "put carrot on plate",
                 {"task": "put_carrot_on_plate", "seed": 1}, expert_actions=labels)
    write_episode(episode_path(tmp_path, 0), ep)
    frames = vla_sft.load_frames([tmp_path], drop_noops=True, gripper_lookahead=2)
    # every frame kept (the labels move; the executed no-ops would all have been dropped), labelled ahead
    assert len(frames.actions) == steps
    np.testing.assert_array_equal(frames.actions[:, 0], labels[:, 0])
    assert frames.actions[:, 6].tolist() == [1, -1, -1, -1, -1, -1]


@pytest.fixture(scope="module")
def recorded_dataset(tmp_path_factory):
    """Short real expert episodes (they can be replayed for the object labels)."""
    from gymnasium.wrappers import TimeLimit

    from sitcom_gym.data.record import record_episode
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.envs.expert import ScriptedExpert

    folder = tmp_path_factory.mktemp("recorded")
    for i, task in enumerate(["put_carrot_on_plate", "put_spoon_on_towel"] * 2):
        env = WidowXEnv(task, domain="sim", image_size=64)
        expert = ScriptedExpert(env, noise=0.05, seed=i)
        episode = record_episode(TimeLimit(env, 16), expert.act, seed=i, meta={"task": task, "domain": "sim"})
        write_episode(episode_path(folder, i), episode)
        env.close()
    return folder


@pytest.mark.parametrize("object_loss", ["smooth_l1", "l1"])
def test_object_loss_is_trained_and_logged(tmp_path, recorded_dataset, object_loss):
    cfg = _config(tmp_path, recorded_dataset, steps=150, keypoints=8, object_loss_weight=1.0, lr=3e-3, log_every=25,
                  object_loss=object_loss)
    vla_sft.train(cfg)
    rows = [json.loads(r) for r in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    object_losses = [r["object_loss"] for r in rows if "object_loss" in r]
    assert len(object_losses) == 6 and object_losses[-1] < 0.7 * object_losses[0], object_losses
    from sitcom_gym.policies.adapters import load_policy

    assert load_policy(tmp_path / "run" / "policy.pt").model.object_head is not None


def test_object_loss_needs_a_model_with_an_object_head(tmp_path, recorded_dataset):
    vla_sft.train(_config(tmp_path, recorded_dataset, run="plain", steps=5, keypoints=8))
    cfg = _config(tmp_path, recorded_dataset, run="sft", steps=5, object_loss_weight=1.0,
                  init_from=str(tmp_path / "plain" / "policy.pt"))
    with pytest.raises(ValueError, match="needs a VLA with an object head"):
        vla_sft.train(cfg)


def test_a_field_added_since_the_run_started_does_not_block_resume(tmp_path, dataset):
    cfg = _config(tmp_path, dataset, steps=10)
    vla_sft.train(cfg)
    ckpt = tmp_path / "run" / "checkpoint.pt"
    state = torch.load(ckpt, weights_only=False)
    del state["config"]["val_seed"], state["config"]["object_loss_weight"]  # as written by older code
    from sitcom_gym.checkpoint_io import save_checkpoint

    save_checkpoint(ckpt, state)
    assert vla_sft.train(_config(tmp_path, dataset, steps=20))["steps"] == 20
    state["config"]["val_seed"] = 95_000  # a real difference still stops it
    save_checkpoint(ckpt, state)
    with pytest.raises(ValueError, match="val_seed"):
        vla_sft.train(_config(tmp_path, dataset, steps=30))


def test_object_data_frames_train_the_object_head_only(tmp_path, recorded_dataset, monkeypatch):
    from sitcom_gym.policies.vla import CompactVLA

    calls = []
    original = CompactVLA.locate

    def counting_locate(self, images, words=None):
        calls.append(images.shape[0])
        return original(self, images, words)

    monkeypatch.setattr(CompactVLA, "locate", counting_locate)
    cfg = _config(tmp_path, recorded_dataset, steps=6, keypoints=8, object_loss_weight=1.0,
                  object_data_dirs=[str(recorded_dataset)], object_batch_size=5)
    vla_sft.train(cfg)
    assert calls == [5] * 6
    with pytest.raises(ValueError, match="object_data_dirs is only used by the object loss"):
        make_config(vla_sft.VLASFTConfig, {"object_data_dirs": [str(recorded_dataset)]})


def test_load_frames_replays_only_the_episodes_it_selects(tmp_path, recorded_dataset, monkeypatch):
    import shutil

    from sitcom_gym.data import replay

    folder = tmp_path / "copy"
    shutil.copytree(recorded_dataset, folder, ignore=shutil.ignore_patterns(replay.CACHE_NAME))
    replayed = []
    real = replay._positions_of_file
    monkeypatch.setattr(replay, "_positions_of_file", lambda path: replayed.append(path.name) or real(path))
    frames = vla_sft.load_frames([str(folder)], episodes_per_task=1, object_positions=True)
    assert frames.num_episodes == 2 and sorted(replayed) == ["episode_000000.hdf5", "episode_000001.hdf5"]
    assert len(frames.objects) == len(frames.images)


def test_object_pretraining_trains_only_the_object_path_and_is_not_redone_on_resume(tmp_path, recorded_dataset,
                                                                                     monkeypatch):
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=8, object_head=True))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    frames = vla_sft.load_frames([str(recorded_dataset)], object_positions=True)
    images = torch.from_numpy(frames.images)
    objects = torch.from_numpy((frames.objects - frames.objects.mean(0)) / (frames.objects.std(0) + 1e-2)).float()
    words = torch.zeros(len(objects), 12, dtype=torch.long)
    cfg = _config(tmp_path, recorded_dataset, keypoints=8, object_loss_weight=1.0, object_pretrain_steps=200,
                  batch_size=8, lr=3e-3)

    def error():
        with torch.no_grad():
            return float((model.locate(images.permute(0, 3, 1, 2).float() / 255) - objects).abs().mean())

    start = error()
    vla_sft.pretrain_object_head(cfg, model, images, objects, words, None, torch.nn.functional.l1_loss)
    assert error() < 0.7 * start
    changed = {k for k, v in model.state_dict().items() if not torch.equal(v, before[k])}
    assert changed and all(k.startswith(("patch_embed.0.", "patch_embed.2.", "keypoint_conv.", "object_head."))
                           for k in changed), changed

    # In a run: the phase comes first, once; a resumed run does not redo it.
    calls = []
    original = vla_sft.pretrain_object_head
    monkeypatch.setattr(vla_sft, "pretrain_object_head", lambda *a: calls.append(1) or original(*a))
    vla_sft.train(_config(tmp_path, recorded_dataset, steps=4, keypoints=8, object_loss_weight=1.0,
                          object_pretrain_steps=5))
    vla_sft.train(_config(tmp_path, recorded_dataset, steps=8, keypoints=8, object_loss_weight=1.0,
                          object_pretrain_steps=5))
    assert calls == [1]
    with pytest.raises(ValueError, match="object_pretrain_steps trains the object head"):
        make_config(vla_sft.VLASFTConfig, {"object_pretrain_steps": 10})
