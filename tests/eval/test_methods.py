"""sitcom-eval's methods: each SITCOM method is the wrapper with its arguments; no privileged proposer
for imagined rollouts."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.eval.methods import METHODS, TRAJOPT_METHODS, EpisodeSpec, build_agent

EXPERT = "import:sitcom_gym.envs.expert:ScriptedExpert"


def test_world_model_methods_refuse_a_proposer_that_reads_the_simulator(carrot_env):
    env = carrot_env
    for policy in (EXPERT, "import:tests.policies.import_targets:declared_privileged"):
        spec = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy=policy, num_candidates=2, horizon=2,
                           temperature=1.0, execute="plan")
        with pytest.raises(ValueError, match="imagine.* from the true state"):
            build_agent(spec, env)


def test_the_planning_methods_name_their_wrapper_arguments():
    planning = {name: m.wrapper for name, m in METHODS.items() if m.plans}
    assert planning["sitcom-cem"] == {"planner": "envsim", "reward": "task", "algorithm": "cem"}
    assert planning["sitcom-wm-learned"] == {"planner": "world_model", "reward": "learned", "algorithm": "sitcom"}
    assert TRAJOPT_METHODS == ("sitcom-cem", "sitcom-mppi")
    assert all(m.wrapper is None for m in METHODS.values() if not m.plans)


@pytest.mark.parametrize("method", ["sitcom-envsim", "sitcom-cem"])
def test_a_method_plays_as_the_wrapper_given_its_arguments_and_policy_name(method):
    policy = "import:proposers:observation_only"
    spec = EpisodeSpec("PutCarrotOnPlate", method, 90000, policy=policy, num_candidates=3, horizon=2,
                       temperature=1.0, execute="plan")
    runs = []
    for build in (lambda e: build_agent(spec, e).env,
                  lambda e: sitcom_gym.SITCOM(e, policy, num_candidates=3, horizon=2, **METHODS[method].wrapper)):
        wrapped = build(gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64))
        wrapped.reset(seed=spec.seed)
        runs.append(np.concatenate([wrapped.step(None)[4]["sitcom"]["candidate_actions"] for _ in range(2)]))
        wrapped.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    assert len(np.unique(runs[0][:, 0], axis=0)) == 6  # 2 decisions x 3 candidates, all different
