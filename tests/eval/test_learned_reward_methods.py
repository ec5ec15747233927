"""The methods that plan with the learned reward: no privileged reward, the ranker's checkpoint keys results."""

import gymnasium as gym
import numpy as np


def _first_decision(method: str, poisoned: bool, monkeypatch) -> dict:
    """``info["sitcom"]`` of an episode's first decision; ``poisoned``: the simulator's task reward is noise."""
    import sitcom_gym
    from sitcom_gym.envs.task import Task
    from sitcom_gym.eval.methods import EpisodeSpec, build_agent

    spec = EpisodeSpec(task="PutCarrotOnPlate", method=method, seed=90_000, policy="sft", num_candidates=3,
                       horizon=2, temperature=1.0, execute="plan")
    with monkeypatch.context() as patch:
        if poisoned:
            noise = np.random.default_rng(0)
            patch.setattr(Task, "reward_terms", lambda self, *args: {"noise": float(noise.normal(0, 100))})
        env = gym.make(sitcom_gym.widowx_id(spec.task), image_size=64)
        agent = build_agent(spec, env)
        try:
            agent.env.reset(seed=spec.seed)
            return agent.env.step(None)[4]["sitcom"]
        finally:
            agent.env.close()


def test_envsim_with_the_learned_reward_plans_without_the_task_reward(monkeypatch):
    from sitcom_gym.eval.methods import EpisodeSpec, model_files

    spec = EpisodeSpec(task="PutCarrotOnPlate", method="sitcom-envsim-learned", seed=90_000, policy="sft",
                       num_candidates=3, horizon=2, temperature=1.0, execute="plan")
    assert spec.plans and any(f.name == "reward_ranker.pt" for f in model_files(spec))
    # The simulator's task reward replaced by noise: the learned reward's plan is the same, to the bit ...
    clean, poisoned = (_first_decision("sitcom-envsim-learned", p, monkeypatch) for p in (False, True))
    np.testing.assert_array_equal(clean["candidate_actions"], poisoned["candidate_actions"])
    np.testing.assert_array_equal(clean["candidate_scores"], poisoned["candidate_scores"])
    np.testing.assert_array_equal(clean["executed_actions"], poisoned["executed_actions"])
    assert len(clean["executed_actions"]) == 2 and len(np.unique(clean["candidate_scores"])) == 3
    # ... while the noise reaches a method that does plan with the task reward
    task_clean, task_poisoned = (_first_decision("sitcom-envsim", p, monkeypatch) for p in (False, True))
    np.testing.assert_array_equal(task_clean["candidate_actions"], clean["candidate_actions"])  # the same candidates
    assert not np.array_equal(task_clean["candidate_scores"], task_poisoned["candidate_scores"])
