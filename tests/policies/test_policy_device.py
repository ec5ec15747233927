"""Policies on a named device: the CPU acts exactly as before; a missing device fails before loading."""

import numpy as np
import pytest
import torch

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.devices import available_devices
from sitcom_gym.policies.factory import make_policy

from policy_helpers import repeat_obs


def test_a_vla_moved_to_the_cpu_samples_as_before(tiny_vla):
    obs = {"image": np.full((64, 64, 3), 90, np.uint8), "state": np.zeros(7, np.float32),
           "instruction": "put carrot on plate"}
    batch = repeat_obs(obs, 4)
    tiny_vla.seed(5)
    before = tiny_vla.sample(batch, temperature=1.0)
    assert tiny_vla.to(torch.device("cpu")) is tiny_vla
    tiny_vla.seed(5)
    np.testing.assert_array_equal(tiny_vla.sample(batch, temperature=1.0), before)


def test_a_named_policy_loads_on_the_named_device(carrot_env):
    env = carrot_env
    policy = make_policy("sft", env, device="cpu")
    assert next(policy.model.parameters()).device == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without CUDA")
def test_a_missing_device_fails_before_loading_and_names_the_available_ones(carrot_env, monkeypatch):
    env = carrot_env
    monkeypatch.setattr("sitcom_gym.policies.adapters.load_policy",
                        lambda *a, **k: pytest.fail("loaded before the device was checked"))
    with pytest.raises(ValueError) as err:
        make_policy("sft", env, device="cuda")
    assert str(err.value) == f"Device 'cuda' is not available on this machine; available: {', '.join(available_devices())}."
