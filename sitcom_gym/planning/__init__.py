"""Planners and rewards behind the SITCOM wrapper.

- :mod:`.base`: the ``Planner``/``RolloutBackend``/``Reward`` interfaces, ``PlanResult``, ``Rollouts``.
- :mod:`.policy_guided`: Algorithm 1 (``PolicyGuidedPlanner``) over any backend; the shared rollout loop.
- :mod:`.trajopt`: CEM and MPPI (``SamplingPlanner``) over any backend.
- :mod:`.envsim`: the simulator-snapshot backend (``SimBackend``, optional worker pool), ``EnvSimPlanner``.
- :mod:`.snapshots`: snapshots of WidowX tasks, Gymnasium MuJoCo envs and dm_control tasks.
- :mod:`.imagined`: the world-model backend (``WorldModelBackend``), ``WorldModelPlanner``, ``load_world_model``.
- :mod:`.rewards`: task reward, env reward, oracle replay scoring, the simulator-free rewards: the learned
  ranker (:mod:`.reward_ranker`), the perceived task reward (:mod:`.perceived`) and the frame
  reward model (:mod:`.reward_model`).

Submodules load torch/mujoco only when imported.
"""
