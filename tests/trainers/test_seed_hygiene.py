"""Seed hygiene in every collector and trainer: nothing trains on validation (90000-99999) or
evaluation (>= 100000) seeds."""

import pytest

from sitcom_gym.trainers.common import make_config


def test_collect_refuses_a_seed_schedule_that_reaches_validation_seeds():
    from sitcom_gym.trainers.collect import CollectConfig

    make_config(CollectConfig, {"seed": 50_000, "max_attempts_per_task": 100})  # 50000..80099: all training
    # task k uses seed + k * 10000 + i: the last of 4 tasks x 100 attempts from 59950 is 89950 + 99 = 90049
    with pytest.raises(ValueError, match=r"collect --seed 59950.*59950\.\.90049.*validation"):
        make_config(CollectConfig, {"seed": 59_950, "max_attempts_per_task": 100})
    with pytest.raises(ValueError, match=r"100000\.\.100099.*evaluation"):
        make_config(CollectConfig, {"seed": 100_000, "tasks": ["put_carrot_on_plate"], "max_attempts_per_task": 100})


def test_reward_candidates_refuse_validation_seeds():
    from sitcom_gym.trainers.reward_candidates import CandidateConfig

    make_config(CandidateConfig, {"first_seed": 89_990, "episodes_per_task": 10})
    with pytest.raises(ValueError, match=r"89990\.\.90000.*validation"):
        make_config(CandidateConfig, {"first_seed": 89_990, "episodes_per_task": 11})


def test_reward_model_trainer_refuses_a_max_seed_past_training():
    from sitcom_gym.trainers.reward_model import RewardTrainConfig

    assert make_config(RewardTrainConfig, {}).max_seed == 89_999
    with pytest.raises(ValueError, match="max_seed must be < 90000"):
        make_config(RewardTrainConfig, {"max_seed": 99_999})


def test_vla_sft_refuses_a_max_seed_past_training():
    from sitcom_gym.trainers.vla_sft import VLASFTConfig

    with pytest.raises(ValueError, match="max_seed must be < 90000"):
        make_config(VLASFTConfig, {"max_seed": 90_000})


def test_dynamics_trainer_refuses_episodes_from_validation_seeds(tmp_path):
    from sitcom_gym.data.episodes import write_episode
    from sitcom_gym.trainers.dynamics import DynamicsTrainConfig, train

    from test_dynamics import TINY_MODEL, _square_episode

    for i, seed in enumerate([1, 2, 95_000, 3]):
        write_episode(tmp_path / "data" / f"episode_{i:06d}.hdf5", _square_episode(seed))
    cfg = make_config(DynamicsTrainConfig, dict(data_dirs=[str(tmp_path / "data")], out_dir=str(tmp_path / "run"),
                                                steps=1, batch_size=4, perceptual_weight=0.0, holdout_every=0,
                                                model=TINY_MODEL))
    with pytest.raises(ValueError, match=r"1 episode\(s\) come from validation/evaluation seeds \(e\.g\. seed 95000"):
        train(cfg)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
