"""Imagination-tolerance fine-tune of the VLA on tiny synthetic data: it learns, resumes, rejects bad input."""

import json

import numpy as np
import pytest
import torch
from test_dynamics import TINY_PATCH, _square_episode
from tiny_vla import tiny_vla

from sitcom_gym.data.episodes import write_episode
from sitcom_gym.trainers.common import make_config
from sitcom_gym.trainers.dynamics import DynamicsTrainConfig
from sitcom_gym.trainers.dynamics import train as train_dynamics
from sitcom_gym.trainers.vla_imagination import VLAImaginationConfig, train


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """Square episodes, a world model trained 3 steps on them (so it blurs), and a tiny VLA."""
    root = tmp_path_factory.mktemp("vla_imagination")
    for i in range(6):
        write_episode(root / "data" / f"episode_{i:06d}.hdf5", _square_episode(i))
    train_dynamics(make_config(DynamicsTrainConfig, dict(
        data_dirs=[str(root / "data")], out_dir=str(root / "wm"), steps=3, batch_size=8, perceptual_weight=0.0,
        holdout_every=3, arch="patch_transformer", patch_transformer=TINY_PATCH)))
    policy = tiny_vla()
    with torch.no_grad():  # an untrained VLA is near-uniform on every frame: sharpen it so frames matter
        for p in policy.model.head.parameters():
            p.mul_(30.0)
    return {"data": str(root / "data"), "world_model": str(root / "wm" / "model.pt"),
            "policy": str(policy.save(root / "vla.pt"))}


def _cfg(setup, out, **overrides):
    values = dict(data_dirs=[setup["data"]], policy=setup["policy"], world_model=setup["world_model"], horizon=3,
                  window_stride=2, holdout_every=3, out_dir=str(out), steps=30, batch_size=16, lr=3e-4,
                  warmup_steps=1, log_every=5, checkpoint_every=10, eval_every=0, num_threads=1)
    values.update(overrides)
    return make_config(VLAImaginationConfig, values)


def _weights(path):
    return torch.load(path, weights_only=False)["model"]


def test_the_student_reads_imagined_frames_more_like_rendered_ones(setup, tmp_path):
    summary = train(_cfg(setup, tmp_path / "run", steps=60))
    before, after = summary["validation_before"], summary["validation_after"]
    # before training the student is the teacher
    assert before["student_imagined_kl"] == pytest.approx(before["teacher_imagined_kl"])
    assert before["student_rendered_kl"] == pytest.approx(0.0, abs=1e-6)
    assert before["teacher_imagined_kl"] > 0
    # on held-out episodes the student's imagined-frame outputs moved towards the teacher's rendered ones
    assert after["student_imagined_kl"] < 0.8 * before["teacher_imagined_kl"]
    assert summary["pairs"] > 0 and summary["held_out_pairs"] > 0
    from sitcom_gym.policies.vla import VLAPolicy

    policy = VLAPolicy.load(tmp_path / "run" / "policy.pt")
    assert policy.model.config == tiny_vla().model.config
    image = np.zeros((16, 16, 3), np.uint8)
    assert policy.act({"image": image, "state": np.zeros(7, np.float32), "instruction": "move the square"}).shape == (7,)
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "imagined_kl" in r] == list(range(5, 65, 5))


def test_a_killed_run_resumes_bit_identically(setup, tmp_path, monkeypatch):
    import sitcom_gym.trainers.vla_imagination as trainer

    train(_cfg(setup, tmp_path / "whole", steps=20))
    real_loss, calls = trainer.distillation_loss, []

    def dying_loss(*args, **kwargs):
        calls.append(1)
        if len(calls) > 13:
            raise KeyboardInterrupt  # a kill after the checkpoint of step 10
        return real_loss(*args, **kwargs)

    monkeypatch.setattr(trainer, "distillation_loss", dying_loss)
    with pytest.raises(KeyboardInterrupt):
        train(_cfg(setup, tmp_path / "killed", steps=20))
    monkeypatch.setattr(trainer, "distillation_loss", real_loss)
    train(_cfg(setup, tmp_path / "killed", steps=20))
    whole, resumed = _weights(tmp_path / "whole" / "policy.pt"), _weights(tmp_path / "killed" / "policy.pt")
    assert all(torch.equal(whole[k], resumed[k]) for k in whole)
    with pytest.raises(ValueError, match="different config"):
        train(_cfg(setup, tmp_path / "killed", steps=20, lr=1e-3))


def test_bad_input_gets_a_clear_error(setup, tmp_path):
    with pytest.raises(ValueError, match="holdout_every must be >= 2"):
        _cfg(setup, tmp_path / "a", holdout_every=1)
    with pytest.raises(ValueError, match="imagined_weight must be > 0"):
        _cfg(setup, tmp_path / "a", imagined_weight=0.0)
    with pytest.raises(ValueError, match="rendered_weight must be >= 0, got -1"):
        _cfg(setup, tmp_path / "a", rendered_weight=-1.0)
    no_head = str(tiny_vla(object_head=False).save(tmp_path / "no_head.pt"))
    with pytest.raises(ValueError, match="needs a VLA with an object head"):
        train(_cfg(setup, tmp_path / "b", policy=no_head))
    big = str(tiny_vla(image_size=32).save(tmp_path / "big.pt"))
    with pytest.raises(ValueError, match="trained on 16x16 frames, but 32x32"):
        train(_cfg(setup, tmp_path / "c", policy=big))
    with pytest.raises(ValueError, match="at least 20 steps"):
        train(_cfg(setup, tmp_path / "d", horizon=20))
