"""The run fields every trainer's config inherits (RunConfig): defaults, YAML, command line, --help, checks."""

import dataclasses

import pytest

from sitcom_gym.trainers.common import RunConfig, config_dict, make_config, parse_config, run_field
from sitcom_gym.trainers.dynamics import DynamicsTrainConfig
from sitcom_gym.trainers.reward_model import RewardTrainConfig
from sitcom_gym.trainers.reward_ranker import RankerTrainConfig
from sitcom_gym.trainers.vla_imagination import VLAImaginationConfig
from sitcom_gym.trainers.vla_sft import VLASFTConfig

TRAINER_CONFIGS = [VLASFTConfig, VLAImaginationConfig, DynamicsTrainConfig, RewardTrainConfig, RankerTrainConfig]
RUN_FIELDS = [f.name for f in dataclasses.fields(RunConfig)]


def test_the_run_fields():
    assert RUN_FIELDS == ["out_dir", "seed", "resume", "checkpoint_every", "log_every", "num_threads", "device",
                          "precision"]
    assert (RunConfig().device, RunConfig().precision) == ("auto", "fp32")


@pytest.mark.parametrize("cls", TRAINER_CONFIGS, ids=lambda c: c.__name__)
def test_every_trainer_config_inherits_the_run_fields_and_names_its_own_run_folder(cls):
    assert issubclass(cls, RunConfig)
    names = [f.name for f in dataclasses.fields(cls)]
    assert names[:len(RUN_FIELDS)] == RUN_FIELDS
    assert cls().out_dir.startswith("outputs/runs/") and cls().out_dir != RunConfig().out_dir


@pytest.mark.parametrize("cls", TRAINER_CONFIGS, ids=lambda c: c.__name__)
def test_help_lists_the_inherited_fields(cls, capsys):
    with pytest.raises(SystemExit):
        parse_config(cls, ["--help"])
    text = capsys.readouterr().out
    for name in RUN_FIELDS:
        assert f"--{name.replace('_', '-')}" in text, name
    assert "auto (cuda, else mps, else cpu)" in text


def test_yaml_and_command_line_set_the_run_fields(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("out_dir: /tmp/x\nseed: 4\ndevice: cpu\nlog_every: 7\nmodel: {d_model: 64}\n")
    cfg = parse_config(VLASFTConfig, ["--config", str(path), "--seed", "5", "--precision", "bf16"])
    assert (cfg.out_dir, cfg.seed, cfg.device, cfg.precision, cfg.log_every, cfg.model.d_model) == \
        ("/tmp/x", 5, "cpu", "bf16", 7, 64)


def test_a_ranker_yaml_with_the_old_names_of_run_fields_still_loads():
    with pytest.warns(DeprecationWarning) as warned:
        cfg = make_config(RankerTrainConfig, {"run_dir": "runs/r", "threads": 3})
    assert (cfg.out_dir, cfg.num_threads) == ("runs/r", 3)
    assert sorted(str(w.message).split(" was")[0] for w in warned) == \
        ["RankerTrainConfig field 'run_dir'", "RankerTrainConfig field 'threads'"]


def test_a_trainer_keeps_its_own_defaults_of_run_fields():
    assert (RankerTrainConfig().log_every, RankerTrainConfig().num_threads) == (100, 1)
    assert (VLASFTConfig().log_every, VLASFTConfig().num_threads) == (50, 2)
    assert (DynamicsTrainConfig().log_every, DynamicsTrainConfig().num_threads) == (25, 1)
    field = {f.name: f for f in dataclasses.fields(RankerTrainConfig)}["log_every"]
    assert field.metadata["help"] == {f.name: f for f in dataclasses.fields(RunConfig)}["log_every"].metadata["help"]
    with pytest.raises(ValueError, match="'steps' is not a RunConfig field"):
        run_field("steps", 3)


@pytest.mark.parametrize("values, message", [
    ({"device": "gpu"}, "Unknown device 'gpu'; choose one of auto, cpu, cuda, cuda:N, mps."),
    ({"device": "cuda:x"}, "Unknown device 'cuda:x'"),
    ({"precision": "fp16"}, "Unknown precision 'fp16'; choose one of fp32, bf16."),
    ({"checkpoint_every": 0}, "RewardTrainConfig.checkpoint_every must be >= 1, got 0."),
    ({"log_every": 0}, "RewardTrainConfig.log_every must be >= 1, got 0."),
    ({"num_threads": 0}, "RewardTrainConfig.num_threads must be >= 1, got 0."),
])
def test_bad_run_fields_are_named(values, message):
    with pytest.raises(ValueError) as err:
        make_config(RewardTrainConfig, values)
    assert message in str(err.value)


def test_a_run_recorded_before_the_device_fields_existed_still_matches_its_config():
    from sitcom_gym.trainers.common import config_changes

    recorded = {k: v for k, v in config_dict(VLASFTConfig()).items() if k not in ("device", "precision")}
    assert config_changes(recorded, VLASFTConfig()) == []
    assert config_changes(recorded, VLASFTConfig(precision="bf16")) == ["precision"]
