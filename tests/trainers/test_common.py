"""The trainers' shared config range check."""

import dataclasses
import math

import pytest

from sitcom_gym.trainers.common import check_ranges
from sitcom_gym.trainers.reward_ranker import RankerTrainConfig


@dataclasses.dataclass
class ToyConfig:
    steps: int = 10
    lr: float = 1e-3
    weight: float = 0.0


def check(cfg):
    check_ranges(cfg, at_least_one=("steps",), positive=("lr",), non_negative=("weight",))


@pytest.mark.parametrize("field, value", [("steps", 1), ("lr", 5e-324), ("weight", 0.0)])
def test_the_boundary_values_pass(field, value):
    assert check(dataclasses.replace(ToyConfig(), **{field: value})) is None  # no error at the edge of each range


@pytest.mark.parametrize("field, value, message", [
    ("steps", 0, "ToyConfig.steps must be >= 1, got 0."),
    ("lr", 0.0, "ToyConfig.lr must be > 0, got 0.0."),
    ("lr", math.inf, "ToyConfig.lr must be > 0, got inf."),
    ("lr", math.nan, "ToyConfig.lr must be > 0, got nan."),
    ("weight", -0.5, "ToyConfig.weight must be >= 0, got -0.5."),
    ("weight", math.nan, "ToyConfig.weight must be >= 0, got nan."),
])
def test_out_of_range_names_field_and_value(field, value, message):
    with pytest.raises(ValueError) as err:
        check(dataclasses.replace(ToyConfig(), **{field: value}))
    assert str(err.value) == message


def test_a_trainer_config_uses_it():
    with pytest.raises(ValueError, match=r"RankerTrainConfig\.grasp_weight must be >= 0, got -1"):
        RankerTrainConfig(data_files=["x.npz"], grasp_weight=-1.0).validate()


def test_the_dynamics_trainer_rejects_a_nan_learning_rate(tmp_path):
    from sitcom_gym.trainers.dynamics import DynamicsTrainConfig

    with pytest.raises(ValueError, match=r"DynamicsTrainConfig\.lr must be > 0, got nan"):
        DynamicsTrainConfig(data_dirs=[str(tmp_path)], lr=math.nan).validate()
    with pytest.raises(ValueError, match=r"DynamicsTrainConfig\.proprio_batch must be >= 1, got 0"):
        DynamicsTrainConfig(data_dirs=[str(tmp_path)], proprio_batch=0).validate()
