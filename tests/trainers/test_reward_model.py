"""Reward-model trainer: smoke run on tiny data, resume, export, loading and scoring."""

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from sitcom_gym.data.episodes import Episode, episode_path, write_episode
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.envs.expert import ScriptedExpert

    folder = tmp_path_factory.mktemp("rm_data")
    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    for i in range(3):
        obs, _ = env.reset(seed=i)
        expert = ScriptedExpert(env, noise=0.2, seed=i)
        images, states, actions, rewards, infos = [obs["image"]], [obs["state"]], [], [], []
        for _ in range(6):
            a = expert.act(obs)
            obs, r, _, _, info = env.step(a)
            images.append(obs["image"]); states.append(obs["state"]); actions.append(a); rewards.append(r)
            infos.append(info)
        write_episode(episode_path(folder, i), Episode(
            images=np.stack(images), states=np.stack(states), actions=np.stack(actions),
            rewards=np.array(rewards, np.float32),
            reward_terms={k: np.array([f["reward_terms"][k] for f in infos]) for k in infos[0]["reward_terms"]},
            flags={k: np.array([f[k] for f in infos]) for k in ("is_success", "is_grasped")},
            instruction=obs["instruction"], meta={"task": "put_carrot_on_plate", "seed": i}))
    env.close()
    return folder


def _common(data, run_dir):
    return ["--data-dirs", str(data), "--out-dir", str(run_dir), "--batch-size", "8", "--val-every-nth-episode", "3",
            "--eval-every", "2", "--checkpoint-every", "2", "--log-every", "1", "--num-threads", "1", "--steps", "4"]


def test_interrupted_run_resumes_bit_identical_to_an_uninterrupted_one(tiny_dataset, tmp_path, monkeypatch):
    import torch

    from sitcom_gym.trainers import reward_model as trainer

    straight = trainer.main(_common(tiny_dataset, tmp_path / "straight"))
    real_save = trainer.save_checkpoint

    def save_then_die(path, state):
        real_save(path, state)
        if state.get("step") == 2:
            raise KeyboardInterrupt  # killed right after the step-2 checkpoint of the 4-step run

    monkeypatch.setattr(trainer, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        trainer.main(_common(tiny_dataset, tmp_path / "killed"))
    monkeypatch.setattr(trainer, "save_checkpoint", real_save)
    assert torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=False)["step"] == 2
    resumed = trainer.main(_common(tiny_dataset, tmp_path / "killed"))

    assert resumed == straight  # the same validation metrics, to the last bit
    a = torch.load(tmp_path / "straight" / "reward_model.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "killed" / "reward_model.pt", weights_only=False)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    for run in ("straight", "killed"):  # every step's loss logged once, and the same
        assert [r["step"] for r in map(json.loads, (tmp_path / run / "metrics.jsonl").read_text().splitlines())
                if "loss" in r] == [1, 2, 3, 4]
    assert (tmp_path / "straight" / "metrics.jsonl").read_text() == (tmp_path / "killed" / "metrics.jsonl").read_text()


def test_train_export_and_score(tiny_dataset, tmp_path):
    from sitcom_gym.planning.base import Rollouts
    from sitcom_gym.planning.reward_model import load_reward_model
    from sitcom_gym.planning.rewards import LearnedReward
    from sitcom_gym.trainers import reward_model as trainer

    export = tmp_path / "exported.pt"
    metrics = trainer.main(_common(tiny_dataset, tmp_path / "run") + ["--export-path", str(export)])
    model = load_reward_model(export)
    # the reported metrics are those of the exported model on the held-out episodes (every 3rd)
    _, val = trainer.load_labelled_frames([str(tiny_dataset)], 89_999, 3)
    assert len(val.images) == 6 and trainer.evaluate(model, val) == metrics
    frames = np.zeros((3, 64, 64, 3), np.uint8)
    scores = LearnedReward(export).score(Rollouts(initial_obs={"instruction": "put carrot on plate"},
                                                  actions=np.zeros((3, 1, 7)),
                                                  final_obs={"image": frames, "instruction": ["x"] * 3}))
    assert scores.shape == (3,) and np.all(np.isfinite(scores))
    np.testing.assert_allclose(scores, model.predict(frames, ["x"] * 3))
    with pytest.raises(ValueError, match="uint8 frames"):
        model.predict(np.zeros((2, 32, 32, 3), np.uint8), "put carrot on plate")


def test_bad_checkpoints_and_config(tmp_path):
    from sitcom_gym.planning.reward_model import load_reward_model
    from sitcom_gym.trainers.common import make_config, save_checkpoint
    from sitcom_gym.trainers.reward_model import RewardTrainConfig

    with pytest.raises(FileNotFoundError):
        load_reward_model(tmp_path / "missing.pt")
    save_checkpoint(tmp_path / "other.pt", {"kind": "vla"})
    with pytest.raises(ValueError, match="expected 'sitcom_reward_model'"):
        load_reward_model(tmp_path / "other.pt")
    with pytest.raises(ValueError, match="blur_prob"):
        make_config(RewardTrainConfig, {"blur_prob": 2.0})
    with pytest.raises(ValueError, match="steps"):
        make_config(RewardTrainConfig, {"steps": 0})


def test_ranking_loss_on_candidate_sets(tiny_dataset, tmp_path):
    import torch

    from sitcom_gym.planning.reward_model import load_reward_model
    from sitcom_gym.trainers import reward_model as trainer

    rng = np.random.default_rng(0)
    np.savez(tmp_path / "sets.npz", frames=rng.integers(0, 256, (10, 3, 64, 64, 3), dtype=np.uint8),
             rewards=rng.normal(size=(10, 3)).astype(np.float32), instructions=np.array(["put carrot on plate"] * 10),
             seeds=np.arange(10))
    base = ["--data-dirs", str(tiny_dataset), "--batch-size", "8", "--val-every-nth-episode", "3", "--num-threads", "1",
            "--eval-every", "2", "--steps", "2"]
    trainer.main(base + ["--out-dir", str(tmp_path / "a"), "--export-path", str(tmp_path / "a.pt")])
    metrics = trainer.main(base + ["--out-dir", str(tmp_path / "b"), "--candidate-data", str(tmp_path / "sets.npz"),
                                   "--rank-sets", "4", "--init-from", str(tmp_path / "a.pt"),
                                   "--export-path", str(tmp_path / "b.pt")])
    # agreement is measured on the held-out sets (every 5th: 2 of 10) with the final model
    _, val_sets = trainer.load_candidate_sets(str(tmp_path / "sets.npz"), 5)
    assert len(val_sets.rewards) == 2
    final = load_reward_model(tmp_path / "b.pt")
    assert metrics["val_candidate_agreement"] == trainer.candidate_agreement(final, val_sets)
    # the ranking fine-tune starts from a's weights and moves them
    start = load_reward_model(tmp_path / "a.pt").state_dict()
    assert any(not torch.equal(start[k], v) for k, v in final.state_dict().items())
    pred = torch.tensor([[2.0, 1.0, 0.0]], requires_grad=True)
    good = trainer.pairwise_rank_loss(pred, torch.tensor([[1.0, 0.5, 0.0]]), 0.05)
    bad = trainer.pairwise_rank_loss(pred, torch.tensor([[0.0, 0.5, 1.0]]), 0.05)
    assert good < 1e-6 < bad  # right order: ~no loss; reversed order: large loss
