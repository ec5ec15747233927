"""Fuzzed model input: bad observations to the VLA policy and the world model end in clear errors."""

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fuzz_inputs
from reliability_helpers import single_torch_thread

FUZZ = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    with single_torch_thread():
        yield


@pytest.fixture(scope="module")
def policy():
    return fuzz_inputs._tiny_vla()


@pytest.fixture(scope="module")
def model():
    return fuzz_inputs._tiny_dynamics()


def _batch(n, size=32, seed=0):
    rng = np.random.default_rng(seed)
    return {"image": rng.integers(0, 255, (n, size, size, 3), dtype=np.uint8),
            "state": rng.normal(size=(n, 7)).astype(np.float32), "instruction": ["put carrot on plate"] * n}


@FUZZ
@given(n=st.integers(1, 4), size=st.sampled_from([16, 31, 33, 64]))
def test_policy_rejects_wrong_image_size(policy, n, size):
    with pytest.raises(ValueError, match="32x32"):
        policy.sample(_batch(n, size), temperature=1.0)


@FUZZ
@given(n=st.integers(1, 4), dtype=st.sampled_from([np.float32, np.float64, np.int32, np.uint16]))
def test_policy_rejects_non_uint8_images(policy, n, dtype):
    batch = _batch(n)
    batch["image"] = batch["image"].astype(dtype)
    with pytest.raises(TypeError, match="uint8"):
        policy.sample(batch)


@FUZZ
@given(n=st.integers(1, 4), dim=st.integers(0, 6), bad=st.sampled_from([np.nan, np.inf, -np.inf]),
       temperature=st.sampled_from([0.0, 1.0]))
def test_policy_rejects_non_finite_state(policy, n, dim, bad, temperature):
    batch = _batch(n)
    batch["state"][:, dim] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        policy.sample(batch, temperature=temperature)


@pytest.mark.parametrize("key", ["image", "state"])
def test_policy_names_a_missing_key(policy, key):
    batch = _batch(2)
    del batch[key]
    with pytest.raises(ValueError, match=key):
        policy.sample(batch)


@FUZZ
@given(n=st.integers(1, 3), bad=st.sampled_from([np.nan, np.inf]), where=st.sampled_from(["state", "action"]))
def test_world_model_rejects_non_finite_inputs(model, n, bad, where):
    batch = _batch(n)
    action = np.zeros((n, 7), np.float32)
    (batch["state"] if where == "state" else action)[0, 3] = bad
    with pytest.raises(ValueError, match=f"{where}.*NaN|NaN.*{where}|{where} contains"):
        model.predict(batch["image"], batch["state"], action)


def test_world_model_env_rejects_nan_state_and_action(model):
    from sitcom_gym.world_model.env import WorldModelEnv

    env = WorldModelEnv(model)
    obs = {k: (v[0] if isinstance(v, list) else v[0]) for k, v in _batch(1).items()}
    bad = dict(obs, state=np.full(7, np.nan, np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.reset_from_observation(bad, 2)
    with pytest.raises(ValueError, match="image"):
        env.reset_from_observation({"state": obs["state"]}, 2)
    td = env.reset_from_observation(obs, 2).set("action", torch.full((2, 7), float("nan")))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(td)
    ok = env.reset_from_observation(obs, 2).set("action", torch.zeros(2, 7))
    out = env.step(ok)["next"]
    assert torch.isfinite(out["state"]).all() and out["pixels"].dtype == torch.uint8


def test_fuzz_model_families_handle_every_case():
    for family in ("policy_obs", "world_model"):
        result = fuzz_inputs.run_family(family, 40, seed=9)
        assert result["tried"] == 40 and result["handled"] == 40, result["failures"]
