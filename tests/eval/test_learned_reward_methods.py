"""The methods that plan with the learned reward: no privileged reward, the ranker's checkpoint keys results."""

import gymnasium as gym
import numpy as np


def test_envsim_with_the_learned_reward_plans_without_the_task_reward():
    import sitcom_gym
    from sitcom_gym.eval.methods import EpisodeSpec, build_agent, model_files
    from sitcom_gym.planning.reward_ranker import RankerReward

    spec = EpisodeSpec(task="PutCarrotOnPlate", method="sitcom-envsim-learned", seed=90_000, policy="sft",
                       num_candidates=2, horizon=2, temperature=1.0, execute="plan")
    assert spec.plans and any(f.name == "reward_ranker.pt" for f in model_files(spec))
    env = gym.make(sitcom_gym.widowx_id(spec.task), image_size=64)
    agent = build_agent(spec, env)
    try:
        assert isinstance(agent.env.planner.reward, RankerReward)
        agent.env.reset(seed=spec.seed)
        _, _, _, _, info = agent.env.step(None)
        assert info["sitcom"]["candidate_scores"].shape == (2,) and np.all(np.isfinite(info["sitcom"]["candidate_scores"]))
        assert len(info["sitcom"]["executed_actions"]) == 2
    finally:
        agent.env.close()
