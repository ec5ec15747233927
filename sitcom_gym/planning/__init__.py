"""Planners and rewards behind the SITCOM wrapper.

- :mod:`.base`: the ``Planner``/``Reward`` interfaces, ``PlanResult`` and ``Rollouts``.
- :mod:`.envsim`: EnvSim planning with simulator snapshots (optional worker pool).
- :mod:`.imagined`: world-model planning (batched ``WorldModelEnv``), torchrl CEM/MPPI.
- :mod:`.rewards`: task reward, oracle replay scoring, the simulator-free rewards: the learned
  ranker (:mod:`.reward_ranker`), the perceived task reward (:mod:`.perceived`) and the frame
  reward model (:mod:`.reward_model`).

Submodules load torch/mujoco only when imported.
"""
