"""Fuzzed env input: bad actions and bad gym.make kwargs end in clear errors; legal extremes stay physical."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.envs.base import ACTION_HIGH, ACTION_LOW
from sitcom_gym.envs.scene import WORKSPACE_HIGH, WORKSPACE_LOW

import fuzz_inputs

FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
REGISTERED = sorted(i for i in gym.registry if i.startswith(("WidowX-", "SITCOM-")))


@pytest.fixture(scope="module")
def env():
    e = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    e.reset(seed=3)
    yield e
    e.close()


def _rejects_without_side_effect(env, action, words):
    before = env.unwrapped.get_sim_state()
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert any(w in str(err.value).lower() for w in words), str(err.value)
    assert env.unwrapped.get_sim_state().equals(before), "a rejected action changed the simulator"


wrong_shapes = hnp.array_shapes(min_dims=0, max_dims=3, max_side=9).filter(lambda s: s != (7,))


@FUZZ
@given(action=hnp.arrays(np.float32, wrong_shapes, elements=st.floats(-1, 1, width=32)))
def test_wrong_shape_is_rejected(env, action):
    _rejects_without_side_effect(env, action, ["shape"])


@FUZZ
@given(action=st.sampled_from([np.float16, np.float32, np.float64]).flatmap(
           lambda dtype: hnp.arrays(dtype, (7,), elements=hnp.from_dtype(np.dtype(dtype), allow_nan=True,
                                                                          allow_infinity=True))),
       index=st.integers(0, 6), bad=st.sampled_from([np.nan, np.inf, -np.inf]))
def test_nan_or_inf_is_rejected(env, action, index, bad):
    action = action.copy()
    action[index] = bad
    _rejects_without_side_effect(env, action, ["nan", "inf"])


@FUZZ
@given(action=st.one_of(hnp.arrays(st.sampled_from([np.complex64, np.bool_, np.str_, np.object_]), (7,)),
                        st.none(), st.text(max_size=7), st.dictionaries(st.text(max_size=3), st.floats(), max_size=3)))
def test_non_numeric_is_rejected(env, action):
    _rejects_without_side_effect(env, action, ["dtype", "numeric", "shape"])


@FUZZ
@given(action=hnp.arrays(np.float64, (7,), elements=st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False))
       | hnp.arrays(st.sampled_from([np.int64, np.int8, np.uint16]), (7,)))
def test_huge_finite_actions_are_clipped_and_physics_stays_finite(env, action):
    obs, reward, terminated, truncated, _ = env.step(action)
    base = env.unwrapped
    assert np.all(np.isfinite(obs["state"])) and np.isfinite(reward)
    assert np.all(np.isfinite(base.get_sim_state().physics))
    target, _, gripper = base.controller_target()
    assert np.all(target >= WORKSPACE_LOW - 1e-9) and np.all(target <= WORKSPACE_HIGH + 1e-9)
    assert ACTION_LOW[6] <= gripper <= ACTION_HIGH[6]
    if terminated or truncated:
        env.reset(seed=4)


def test_every_registered_id_is_fuzzed():
    assert {i.split("-")[0] for i in REGISTERED} == {"WidowX", "SITCOM"} and len(REGISTERED) >= 8


BAD_ENV_KWARGS = [("task", "nope"), ("domain", "mars"), ("image_size", 64.0), ("image_size", (64,)),
                  ("image_size", 0), ("image_size", None), ("terminate_on_success", "no"), ("shadows", "x"),
                  ("render_mode", "depth"), ("no_such_kwarg", 1)]
BAD_SITCOM_KWARGS = [("num_candidates", 0), ("horizon", -1), ("temperature", float("nan")), ("execute", "all"),
                     ("planner", "mcts"), ("reward", "vibes"), ("policy", 5), ("policy", "no_such_policy"),
                     ("workers", -1)]


def _zero_policy(obs):
    return np.zeros(7, np.float32)


@pytest.mark.parametrize("env_id", REGISTERED)
def test_gym_make_rejects_bad_kwargs_for_every_id(env_id):
    is_sitcom = env_id.startswith("SITCOM-")
    cases = BAD_ENV_KWARGS[1:] + BAD_SITCOM_KWARGS if is_sitcom else BAD_ENV_KWARGS
    for key, value in cases:
        kwargs = {key: value}
        if is_sitcom and key != "policy":
            kwargs["policy"] = _zero_policy
        with pytest.raises((ValueError, TypeError, FileNotFoundError)) as err:
            gym.make(env_id, **kwargs).close()
        chain, e = [], err.value
        while e is not None:
            chain.append(str(e))
            e = e.__cause__
        message = " ".join(chain)
        assert key in message or repr(value) in message, f"{env_id} {kwargs}: {message}"


def test_fuzz_env_families_handle_every_case():
    for family in ("env_action", "gym_make", "wrapper"):
        result = fuzz_inputs.run_family(family, 30, seed=11)
        assert result["tried"] == 30 and result["handled"] == 30, result["failures"]


def test_the_fuzzer_script_runs_each_family_in_a_child_process(capsys):
    assert fuzz_inputs.main(["--cases", "5", "--families", "env_action", "wrapper", "--seed", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "fuzzed inputs, 5 cases per family, seed 3"
    rows = {line.split()[0]: line.split()[1:3] for line in lines[2:]}
    assert rows == {"env_action": ["5", "5"], "wrapper": ["5", "5"], "total": ["10", "10"]}
