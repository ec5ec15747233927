"""Seed hygiene in every collector and trainer: nothing trains on validation (90000-99999) or
evaluation (>= 100000) seeds, nothing drops such data silently, and the defaults are training seeds.

The modules are enumerated from the ``sitcom_gym.trainers`` package: a new module fails
:func:`test_every_trainers_module_has_a_seed_hygiene_case` until it gets a case in ``CASES``
(or a reason in ``NOT_TRAINING``).
"""

import pkgutil

import numpy as np
import pytest
from test_dynamics import _cfg as tiny_dynamics_config
from test_dynamics import _square_episode

import sitcom_gym.trainers
from sitcom_gym.data.episodes import episode_path, write_episode
from sitcom_gym.trainers.common import make_config

LAST_TRAINING_SEED = 89_999
BAD_SEEDS = [90_000, 100_000]  # the first validation seed, the first evaluation seed
REFUSED = r"episode\(s\) come from validation/evaluation seeds \(e\.g\. seed {seed}"

# Modules of the package that neither collect nor train, and why.
NOT_TRAINING = {
    "common": "helpers the trainers share (config, seeding, checkpoints); reads no data",
    "pipeline": "runs the collectors and trainers below as stages; each stage's own check refuses",
    "distributed": "starts a trainer under torchrun; the trainer's own check refuses",
}


def trainers_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(sitcom_gym.trainers.__path__))


def _episode_folder(folder, seeds):
    for i, seed in enumerate(seeds):
        write_episode(episode_path(folder, i), _square_episode(seed, steps=4))
    return str(folder)


def _candidate_file(path, seeds):
    """The fields trainers/reward_candidates.py writes (rendered frames only), 2 candidates a decision."""
    n = len(seeds)
    np.savez(path, instructions=np.array(["put carrot on plate"] * n), seeds=np.array(seeds),
             initial_images=np.zeros((n, 16, 16, 3), np.uint8), initial_states=np.zeros((n, 7), np.float32),
             rewards=np.zeros((n, 2), np.float32), frames=np.zeros((n, 2, 16, 16, 3), np.uint8),
             final_states=np.zeros((n, 2, 7), np.float32), actions=np.zeros((n, 2, 3, 7), np.float32))
    return str(path)


# ---------------------------------------------------------------------- one case per module
def case_collect(tmp_path):
    from sitcom_gym.trainers.collect import CollectConfig

    make_config(CollectConfig, {})  # the default schedule is training seeds
    make_config(CollectConfig, {"seed": 50_000, "max_attempts_per_task": 100})  # 50000..80099: all training
    # task k uses seed + k * 10000 + i: the last of 4 tasks x 100 attempts from 59950 is 89950 + 99 = 90049
    with pytest.raises(ValueError, match=r"collect --seed 59950.*59950\.\.90049.*validation"):
        make_config(CollectConfig, {"seed": 59_950, "max_attempts_per_task": 100})
    with pytest.raises(ValueError, match=r"100000\.\.100099.*evaluation"):
        make_config(CollectConfig, {"seed": 100_000, "tasks": ["put_carrot_on_plate"], "max_attempts_per_task": 100})


def case_reward_candidates(tmp_path):
    from sitcom_gym.trainers.reward_candidates import CandidateConfig

    make_config(CandidateConfig, {})  # the default first seed is a training seed
    make_config(CandidateConfig, {"first_seed": 89_990, "episodes_per_task": 10})  # 89990..89999
    with pytest.raises(ValueError, match=r"89990\.\.90000.*validation"):
        make_config(CandidateConfig, {"first_seed": 89_990, "episodes_per_task": 11})
    with pytest.raises(ValueError, match=r"100000\.\.100009.*evaluation"):
        make_config(CandidateConfig, {"first_seed": 100_000, "episodes_per_task": 10})


def case_dynamics(tmp_path):
    from sitcom_gym.trainers.dynamics import train

    for bad in BAD_SEEDS:
        data = _episode_folder(tmp_path / f"data_{bad}", [1, 2, bad, 3])
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):
            train(tiny_dynamics_config(data, tmp_path / "run", steps=1, batch_size=4, holdout_every=0))
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def case_reward_model(tmp_path):
    from sitcom_gym.trainers import reward_model
    from sitcom_gym.trainers.reward_model import RewardTrainConfig, load_labelled_frames, load_candidate_sets

    assert make_config(RewardTrainConfig, {}).max_seed == LAST_TRAINING_SEED
    with pytest.raises(ValueError, match="max_seed must be < 90000"):
        make_config(RewardTrainConfig, {"max_seed": 90_000})
    train, val = load_labelled_frames([_episode_folder(tmp_path / "good", [1, 2, LAST_TRAINING_SEED])],
                                      LAST_TRAINING_SEED, 3)
    assert len(train.images) + len(val.images) == 3 * 4  # every episode kept, the last training seed too
    for bad in BAD_SEEDS:
        data = _episode_folder(tmp_path / f"data_{bad}", [1, 2, bad, 3])
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):  # refused, not skipped by max_seed
            reward_model.main(["--data-dirs", data, "--out-dir", str(tmp_path / "run"), "--num-threads", "1"])
        np.savez(tmp_path / "sets.npz", frames=np.zeros((2, 2, 16, 16, 3), np.uint8),
                 rewards=np.zeros((2, 2), np.float32), instructions=np.array(["put carrot on plate"] * 2),
                 seeds=np.array([1, bad]))
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):
            load_candidate_sets(str(tmp_path / "sets.npz"), 5)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
    np.savez(tmp_path / "unseeded.npz", frames=np.zeros((2, 2, 16, 16, 3), np.uint8),
             rewards=np.zeros((2, 2), np.float32), instructions=np.array(["put carrot on plate"] * 2))
    with pytest.raises(ValueError, match="records no episode seeds"):
        load_candidate_sets(str(tmp_path / "unseeded.npz"), 5)


def case_reward_ranker(tmp_path):
    from sitcom_gym.trainers import reward_ranker
    from sitcom_gym.trainers.reward_ranker import RankerTrainConfig, load_candidate_files

    assert make_config(RankerTrainConfig, {}).max_seed == LAST_TRAINING_SEED
    with pytest.raises(ValueError, match="below 90000"):
        make_config(RankerTrainConfig, {"max_seed": 90_000})
    data, _ = load_candidate_files([_candidate_file(tmp_path / "good.npz", [1, LAST_TRAINING_SEED])],
                                   LAST_TRAINING_SEED, ("rendered",))
    assert data["seeds"].tolist() == [1, LAST_TRAINING_SEED]
    for bad in BAD_SEEDS:
        path = _candidate_file(tmp_path / f"sets_{bad}.npz", [1, 2, bad, bad])
        with pytest.raises(ValueError, match=r"1 episode\(s\) come from validation/evaluation seeds \(e\.g\. seed "
                                             f"{bad}"):  # one episode, however many decisions
            reward_ranker.main(["--data-files", path, "--frames", "rendered", "--out-dir", str(tmp_path / "run")])
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def case_vla_imagination(tmp_path):
    from sitcom_gym.trainers.vla_imagination import VLAImaginationConfig, train

    for bad, position in [(BAD_SEEDS[0], 2), (BAD_SEEDS[1], 1)]:  # a training file, then a held-out file
        seeds = [1, 2, 3, 4]
        seeds[position] = bad
        data = _episode_folder(tmp_path / f"data_{bad}", seeds)
        cfg = make_config(VLAImaginationConfig, dict(data_dirs=[data], holdout_every=2, out_dir=str(tmp_path / "run"),
                                                     policy="unused.pt", world_model="unused.pt"))
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):  # before any model is loaded
            train(cfg)
    assert not (tmp_path / "run").exists()


def case_vla_sft(tmp_path):
    import inspect

    from sitcom_gym.trainers import vla_sft

    assert make_config(vla_sft.VLASFTConfig, {}).max_seed == LAST_TRAINING_SEED
    assert inspect.signature(vla_sft.load_frames).parameters["max_seed"].default == LAST_TRAINING_SEED
    with pytest.raises(ValueError, match="max_seed must be < 90000"):
        make_config(vla_sft.VLASFTConfig, {"max_seed": 90_000})
    good = _episode_folder(tmp_path / "good", [1, 2, LAST_TRAINING_SEED])
    with pytest.raises(ValueError, match=r"max_seed=90000.*validation"):
        vla_sft.load_frames([good], max_seed=90_000)
    assert vla_sft.load_frames([good]).num_episodes == 3  # the last training seed is kept by default
    for bad in BAD_SEEDS:
        data = _episode_folder(tmp_path / f"data_{bad}", [1, 2, bad, 3])
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):  # refused, not skipped by max_seed
            vla_sft.load_frames([data])
        cfg = make_config(vla_sft.VLASFTConfig, dict(data_dirs=[data], out_dir=str(tmp_path / "run"), eval_every=0,
                                                     num_threads=1))
        with pytest.raises(ValueError, match=REFUSED.format(seed=bad)):
            vla_sft.train(cfg)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


CASES = {name.removeprefix("case_"): case for name, case in globals().items() if name.startswith("case_")}


def test_every_trainers_module_has_a_seed_hygiene_case():
    modules = trainers_modules()
    assert set(NOT_TRAINING) <= set(modules), f"NOT_TRAINING names modules that are gone: {set(NOT_TRAINING) - set(modules)}"
    assert set(CASES) <= set(modules), f"CASES names modules that are gone: {set(CASES) - set(modules)}"
    missing = [m for m in modules if m not in CASES and m not in NOT_TRAINING]
    assert not missing, f"trainers/{missing[0]}.py has no seed hygiene case: add case_{missing[0]} here"


@pytest.mark.parametrize("module", [m for m in trainers_modules() if m not in NOT_TRAINING])
def test_refuses_validation_and_evaluation_seeds(module, tmp_path):
    if module not in CASES:
        pytest.fail(f"trainers/{module}.py has no seed hygiene case: add case_{module} here")
    CASES[module](tmp_path)
