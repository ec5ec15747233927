"""SITCOM as a Gymnasium wrapper: every ``step`` plans with rollouts before it acts.

Algorithm 1 of the SITCOM paper around any env it can roll out (the WidowX tasks,
Gymnasium's MuJoCo envs, dm_control suite tasks) and any policy::

    env = SITCOM(gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64), policy)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(None)   # or env.step(my_action)

One ``step`` samples ``n`` first actions (the caller's action, or with ``greedy_candidate``
the policy's greedy action, is one of them), rolls each
candidate out ``horizon`` steps with the policy acting greedily (or sampled at
``rollout_temperature``), scores the rollouts,
and executes the best sequence in the real env: all of it (``execute="plan"``) or its
first ``k`` actions (``execute=k``; the next ``step`` replans). What planning produced is
in ``info["sitcom"]``.

The wrapper keeps its own copy of each observation it returns, so a caller (or a library
such as TorchRL's ``GymWrapper``) may change a returned observation in place without changing
what the next ``step`` plans from.

Stable-Baselines3 has no ``Text`` space: for SB3 (``check_env``, training on the planned env)
drop the instruction from the observation, which planning still reads inside the wrapper::

    env = gym.wrappers.FilterObservation(gym.make("SITCOM-PutCarrot-v0"), ["image", "state"])
"""

from __future__ import annotations

import copy
import time

import gymnasium as gym
import numpy as np

from sitcom_gym.catalog import DEFAULT_PROPOSAL_POLICY, PLANNING_BACKENDS
from sitcom_gym.envs import is_widowx
from sitcom_gym.planning.base import planning_seal
from sitcom_gym.planning.policy_guided import propose_first_actions
from sitcom_gym.policies.protocol import check_temperature

ALGORITHMS = ("sitcom", "cem", "mppi")
PLANNERS = PLANNING_BACKENDS  # the named rollout backends (or a Planner object)
# 0.1.0's planner="cem"/"mppi" meant that algorithm on the world model with the learned reward,
# while sitcom-eval's sitcom-cem/sitcom-mppi run it in the simulator with the task reward.
REMOVED_PLANNER_NAMES = ("cem", "mppi")


class SITCOM(gym.Wrapper):
    """Plans every step with policy-guided rollouts and executes the best action sequence.

    Args:
        env: the real env (wrapped or not). ``"envsim"`` needs simulator snapshots: a WidowX
            task, a Gymnasium ``MujocoEnv`` (``Reacher-v5``, ...) or a dm_control suite task
            (:class:`~sitcom_gym.envs.dmc.DMControlEnv`).
        policy: anything :func:`~sitcom_gym.policies.factory.make_policy` takes (the factory
            ``sitcom-eval`` uses too): a :class:`~sitcom_gym.policies.protocol.Policy`; a name
            (``"sft"``, ``"sft-imagination"``, ``"base"``, ``"random"``); ``"import:package.module:factory"``; a
            compact-VLA checkpoint path; a Stable-Baselines3 model (fed ``obs["state"]`` when
            its observation space is the state's); an object with ``act``; or a function
            ``obs -> action`` (candidates drawn with Gaussian noise of 10% of the action bounds
            times ``temperature``, none on a WidowX gripper command). A policy that reads the
            simulator (``privileged = True``, as the scripted expert) is refused for imagined
            rollouts (``planner="world_model"``): it would imagine from the true state.
            Default (``None``): the shipped VLA best for the backend
            (:data:`~sitcom_gym.catalog.DEFAULT_PROPOSAL_POLICY`): ``"sft"`` (DAgger) for EnvSim,
            ``"sft-imagination"`` for the world model.
        planner: the rollout backend, ``"envsim"`` (simulator snapshots) or ``"world_model"``
            (batched ``WorldModelEnv`` rollouts), or an object with ``plan(...)``
            (:class:`~sitcom_gym.planning.base.Planner`). The algorithm is ``algorithm``'s:
            0.1.0's ``planner="cem"`` is ``planner="world_model", algorithm="cem",
            reward="learned"`` (and the old spelling raises an error saying so).
        num_candidates: ``n``, the number of candidates (>= 1; CEM/MPPI: per iteration).
        horizon: ``l``, the rollout length in control steps (>= 1).
        temperature: sampling temperature of the first actions (the paper samples "with
            high temperature").
        reward: ``"task"`` | ``"oracle"`` | ``"learned"`` | ``"env"`` | an object with
            ``score(rollouts)``; default: ``"task"`` for EnvSim on a WidowX task, ``"env"``
            (the env's own reward summed over the rollout) for EnvSim on other envs,
            ``"oracle"`` for the world model. Ignored when ``planner`` is an object (it carries
            its own reward).
        execute: ``"plan"`` (run the whole chosen sequence) or an int ``k`` >= 1 (run its
            first ``k`` actions, then the next ``step`` replans).
        return_rollouts: put every candidate's rolled-out frames in ``info["sitcom"]["rollouts"]``.
        world_model: world-model checkpoint path or name for ``planner="world_model"``
            (default: the shipped one).
        workers: worker processes for EnvSim simulator steps (0: in-process).
        algorithm: ``"sitcom"`` (Algorithm 1, default), ``"cem"`` or ``"mppi"``
            (:mod:`sitcom_gym.planning.trajopt`: policy-free, on the same backend).
        record_timings: put wall-clock timings in ``info["sitcom"]["timings"]``. Off by
            default, so two identical steps give identical infos (Gymnasium's ``check_env``).
        rollout_temperature: sampling temperature of the policy's actions after the first
            one in each rollout: 0 (default) is greedy, the paper's Algorithm 1; its text
            samples them. Only for ``algorithm="sitcom"`` over a named backend; a planner
            object takes its own (``EnvSimPlanner(rollout_temperature=...)``).
        greedy_candidate: make the policy's greedy action one of the ``n`` first actions (the
            other ``n - 1`` are sampled at ``temperature``), so a wide proposal temperature
            still leaves the planner the policy's own plan. A ``step(action)`` given an action
            puts that action in its place. Not for CEM/MPPI, which do not read the policy.
        device: where the world model, a policy given by name or checkpoint path and a named
            learned reward run: ``"cpu"`` (default), ``"cuda"``, ``"cuda:N"``, ``"mps"`` or
            ``"auto"`` (:mod:`sitcom_gym.devices`). Objects passed in (a policy, a reward, a
            planner) stay where they are. The ``n`` candidates still step as one batch.

    Raises:
        ValueError: a bad argument, or a ``device`` this machine does not have (the message
            names it and the available devices; nothing falls back to another device).

    Planners work on ``env.unwrapped``: EnvSim rollouts see the base env's observations,
    so observation wrappers between SITCOM and the base env are not applied inside rollouts.
    Planners get the real observation as the env returned it; a world model that reads history
    takes the last executed step and the controller's target from the env's ``robot_feedback()``,
    as a real robot's controller reports them. On ``planner="world_model"`` each decision
    (greedy proposal included) runs with the real env sealed: a policy that reads the simulator
    (such as a function calling the scripted expert) raises
    :class:`~sitcom_gym.envs.base.SimulatorSealedError` naming the read.

    ``reset(seed=s)`` also reseeds the policy's sampler (and the planner's, for CEM/MPPI)
    when it has a ``seed`` method (the compact VLA does), so a seeded episode is reproducible.

    ``step(action)`` returns the last real observation, the summed real reward, the real
    ``terminated``/``truncated``, and ``info``: the last real step's info (success flags)
    plus ``info["sitcom"]`` with ``executed_actions`` (k, action_dim), ``candidate_actions``
    (n, l, action_dim), ``candidate_scores`` (n,), ``chosen_index``, ``planner`` (the
    planner's diagnostics), ``rollouts`` (n, l + 1, H, W, 3) uint8 when asked, and
    ``timings`` (seconds: ``planning``, ``execution``, ``planner`` parts) when recorded.
    """

    def __init__(self, env: gym.Env, policy=None, planner="envsim", num_candidates: int = 5, horizon: int = 10,
                 temperature: float = 1.0, reward=None, execute="plan", return_rollouts: bool = False,
                 world_model=None, workers: int = 0, algorithm: str = "sitcom", record_timings: bool = False,
                 rollout_temperature: float = 0.0, greedy_candidate: bool = False, device: str = "cpu"):
        super().__init__(env)
        from sitcom_gym.devices import resolve_device

        self.device = resolve_device(device)  # first: a missing device fails before any model loads
        self.num_candidates = _positive_int("num_candidates", num_candidates)
        self.horizon = _positive_int("horizon", horizon)
        self.temperature = check_temperature(temperature)
        if execute == "plan":
            self.execute = None
        elif isinstance(execute, (int, np.integer)) and not isinstance(execute, bool) and execute >= 1:
            self.execute = int(execute)
        else:
            raise ValueError(f"execute must be 'plan' or an int >= 1, got {execute!r}.")
        if not isinstance(greedy_candidate, (bool, np.bool_)):
            raise ValueError(f"greedy_candidate must be a bool, got {greedy_candidate!r}.")
        check_planner_name(planner)
        if greedy_candidate and algorithm != "sitcom":
            raise ValueError(f"greedy_candidate applies to the policy-guided algorithm 'sitcom'; planner={planner!r}, "
                             f"algorithm={algorithm!r} does not read the policy.")
        self.greedy_candidate = bool(greedy_candidate)
        self.return_rollouts = bool(return_rollouts)
        self.record_timings = bool(record_timings)
        from sitcom_gym.policies.factory import make_policy

        imagined = planner == "world_model" if isinstance(planner, str) else bool(getattr(planner, "imagined", False))
        if policy is None:
            policy = DEFAULT_PROPOSAL_POLICY["world_model" if imagined else "envsim"]
        self.policy = make_policy(policy, env, imagined=imagined, device=device)
        self._action_dim = int(np.prod(env.action_space.shape))
        _check_policy_actions(self.policy, env, self._action_dim)
        self.planner = make_planner(planner, env, reward=reward, world_model=world_model, workers=workers,
                                    algorithm=algorithm, rollout_temperature=rollout_temperature, device=device)
        self._obs = None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.policy.reset()
        if seed is not None:
            for part in (self.policy, self.planner):
                if callable(getattr(part, "seed", None)):
                    part.seed(seed)
        self._obs = _own_copy(obs)
        return obs, info

    def step(self, action=None):
        if self._obs is None:
            raise RuntimeError("Call reset() before step().")
        own = None if action is None else self._check_own_action(action)
        horizon = min(self.horizon, self._remaining_steps())

        t0 = time.perf_counter()
        real = self.env.unwrapped
        with planning_seal(self.planner, real):  # world-model planning reads no simulator state
            if own is None and self.greedy_candidate:  # part of planning, so timed with it
                own = propose_first_actions(self.policy, self._obs, 1, 0.0, self._action_dim)[0]
            plan = self.planner.plan(real, self._obs, self.policy, horizon, num_candidates=self.num_candidates,
                                     temperature=self.temperature, action=own, return_rollouts=self.return_rollouts)
        planning_time = time.perf_counter() - t0

        chosen = plan.best_index
        sequence = plan.actions[chosen][: self.execute or horizon]
        total_reward, executed = 0.0, []
        t0 = time.perf_counter()
        obs = self._obs
        for a in sequence:
            obs, reward, terminated, truncated, info = self.env.step(a)
            total_reward += float(reward)
            executed.append(a)
            if terminated or truncated:
                break
        self._obs = _own_copy(obs)
        out = {"executed_actions": np.stack(executed), "candidate_actions": plan.actions,
               "candidate_scores": plan.scores, "chosen_index": chosen, "planner": plan.info}
        if self.return_rollouts:
            out["rollouts"] = plan.frames
        if self.record_timings:
            out["timings"] = {"planning": planning_time, "execution": time.perf_counter() - t0,
                              "planner": dict(plan.timings)}
        return obs, total_reward, terminated, truncated, dict(info, sitcom=out)

    def close(self):
        close = getattr(self.planner, "close", None)
        if callable(close):
            close()
        super().close()

    # ------------------------------------------------------------------ helpers
    def _check_own_action(self, action) -> np.ndarray:
        """The caller's action, validated and clipped into the action space."""
        try:
            own = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError):
            own = None
        if own is None or own.shape != (self._action_dim,) or not np.all(np.isfinite(own)):
            raise ValueError(f"step(action) needs a finite action of shape ({self._action_dim},) or None, "
                             f"got {np.asarray(action).tolist()!r}.")
        return np.clip(own, self.action_space.low, self.action_space.high)

    def _remaining_steps(self) -> int:
        """Control steps left before the real env's TimeLimit truncates (large if none)."""
        env = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, gym.wrappers.TimeLimit):
                return max(1, env._max_episode_steps - env._elapsed_steps)
            env = env.env
        return self.horizon


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}.")
    return int(value)


def _own_copy(obs):
    """A copy of an observation sharing no mutable data with it: the planning state the wrapper owns."""
    return copy.deepcopy(obs)


def check_planner_name(planner) -> None:
    """Refuses 0.1.0's planner shorthands with the spelling that replaces them.

    Raises:
        ValueError: ``planner`` is ``"cem"`` or ``"mppi"``.
    """
    if isinstance(planner, str) and planner in REMOVED_PLANNER_NAMES:
        raise ValueError(
            f"planner={planner!r} is no longer a shorthand: planner names the rollout backend, algorithm the "
            f"algorithm. What planner={planner!r} meant (on the world model, scored by the learned reward) is now "
            f"planner='world_model', algorithm={planner!r}, reward='learned'; sitcom-eval's sitcom-{planner} (in the "
            f"simulator, task reward) is planner='envsim', algorithm={planner!r}.")


def _check_policy_actions(policy, env, action_dim: int) -> None:
    """Raises ValueError when the policy's actions cannot be the env's actions."""
    declared = getattr(policy, "action_space", None)
    shape = getattr(declared, "shape", None) or getattr(policy, "action_shape", None)
    if shape is not None:
        if tuple(shape) != tuple(env.action_space.shape):
            raise ValueError(f"Policy {type(policy).__name__} produces actions of shape {tuple(shape)}, "
                             f"but the env expects {tuple(env.action_space.shape)}.")
        return
    # No declared shape: probe with one sample observation. Policies that need a reset
    # env to act (e.g. privileged experts) are checked on their first real step instead.
    from sitcom_gym.planning.base import replicate_observation

    sample_obs = env.observation_space.sample()
    task = getattr(env.unwrapped, "task", None)
    if isinstance(sample_obs, dict) and "instruction" in sample_obs and hasattr(task, "instruction"):
        sample_obs["instruction"] = task.instruction
    try:
        probe = np.asarray(policy.sample(replicate_observation(sample_obs, 1), temperature=0.0))
    except (ValueError, TypeError) as err:  # the policy rejects this env's observations (e.g. image size)
        raise ValueError(f"Policy {type(policy).__name__} cannot act on this env's observations: {err}") from err
    except Exception:
        return
    if probe.shape != (1, action_dim):
        raise ValueError(f"Policy {type(policy).__name__} returned actions of shape {probe.shape[1:]} for one "
                         f"observation, but the env expects ({action_dim},).")


def make_planner(planner, env, reward=None, world_model=None, workers: int = 0, algorithm: str = "sitcom",
                 rollout_temperature: float = 0.0, device: str = "cpu"):
    """The planner the wrapper uses: ``algorithm`` over the ``planner`` backend (see :class:`SITCOM`).

    Args:
        planner: ``"envsim"``, ``"world_model"`` or a :class:`~sitcom_gym.planning.base.Planner`
            object (returned as it is).
        env: the real env.
        reward: the reward's name or object (default: the backend's, as in :class:`SITCOM`).
        world_model: the world model's checkpoint path or name (``"world_model"`` only).
        workers: EnvSim's worker processes (0: in-process).
        algorithm: ``"sitcom"``, ``"cem"`` or ``"mppi"``.
        rollout_temperature: the policy's sampling temperature after each rollout's first
            action (``"sitcom"`` only; 0 is greedy).
        device: the device name the world model and a named learned reward run on.

    Raises:
        ValueError: an unknown planner, algorithm or reward name (0.1.0's ``"cem"``/``"mppi"``
            planner shorthands included), a bad ``rollout_temperature``, a non-zero one for a
            planner that does not roll the policy out, or a device this machine does not have.
        TypeError: ``"envsim"`` on an env that cannot be snapshotted (the message names what is missing).
    """
    from sitcom_gym.planning.base import Planner

    rollout_temperature = check_temperature(rollout_temperature, "rollout_temperature")
    if isinstance(planner, Planner):
        if rollout_temperature:
            raise ValueError(f"rollout_temperature={rollout_temperature!r} applies to a named backend; a planner "
                             f"object ({type(planner).__name__}) takes its own (e.g. EnvSimPlanner("
                             f"rollout_temperature=...)).")
        return planner
    check_planner_name(planner)
    from sitcom_gym.planning.rewards import make_reward

    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}.")
    if rollout_temperature and algorithm != "sitcom":
        raise ValueError(f"rollout_temperature={rollout_temperature!r} applies to the policy-guided algorithm "
                         f"('sitcom'); {algorithm.upper()} rolls out action sequences, not the policy.")
    if planner == "envsim":
        from sitcom_gym.planning.envsim import SimBackend

        backend = SimBackend(workers)
        backend.check(env)
        reward = make_reward(reward or ("task" if is_widowx(env) else "env"), device=device)
    elif planner == "world_model":
        from sitcom_gym.planning.imagined import WorldModelBackend, check_reward_frames, make_world_model_env

        reward = make_reward(reward or "oracle", device=device)
        check_reward_frames(reward, env)
        backend = WorldModelBackend(make_world_model_env(env, world_model, device=device))
    else:
        raise ValueError(f"planner must be one of {PLANNERS} or an object with plan(...), got {planner!r}.")
    if algorithm == "sitcom":
        from sitcom_gym.planning.policy_guided import PolicyGuidedPlanner

        return PolicyGuidedPlanner(backend, reward, rollout_temperature=rollout_temperature)
    from sitcom_gym.planning.trajopt import SamplingPlanner

    return SamplingPlanner(backend, reward, method=algorithm)


def make_sitcom_env(task: str, policy=None, planner="envsim", num_candidates: int = 5, horizon: int = 10,
                    image_size=64, domain: str = "sim", task_max_steps: int | None = None,
                    terminate_on_success: bool = False, render_mode: str | None = "rgb_array",
                    **sitcom_kwargs) -> SITCOM:
    """Entry point of ``SITCOM-<Name>-v0``: ``WidowX-<task>-v0`` (64 px) wrapped in :class:`SITCOM`.

    Every :class:`SITCOM` argument can be overridden through ``gym.make``, e.g.
    ``gym.make("SITCOM-PutCarrot-v0", planner="world_model", num_candidates=10)``.

    The observation holds the ``instruction`` as a ``Text`` space, which Stable-Baselines3
    cannot take; ``gym.wrappers.FilterObservation(gym.make("SITCOM-PutCarrot-v0"), ["image",
    "state"])`` passes SB3's ``check_env`` (the planner inside still reads the instruction).

    Args:
        task: WidowX id suffix (``"PutCarrotOnPlate"``, ...; see ``sitcom_gym.WIDOWX_TASKS``).
        policy: the proposing policy (default: the shipped VLA best for ``planner``, see :class:`SITCOM`).
        image_size, domain, terminate_on_success, render_mode: passed to the task env.
        task_max_steps: real control steps per episode (default: the task's). ``gym.make``'s
            own ``max_episode_steps`` would instead count SITCOM steps (planning decisions).
    """
    from sitcom_gym.registration import WIDOWX_TASKS, widowx_id

    if task not in WIDOWX_TASKS:
        raise ValueError(f"Unknown WidowX task {task!r}; choose one of {sorted(WIDOWX_TASKS)}.")
    extra = {} if task_max_steps is None else {"max_episode_steps": task_max_steps}
    inner = gym.make(widowx_id(task), image_size=image_size, domain=domain,
                     terminate_on_success=terminate_on_success, render_mode=render_mode, **extra)
    return SITCOM(inner, policy, planner=planner, num_candidates=num_candidates, horizon=horizon, **sitcom_kwargs)
