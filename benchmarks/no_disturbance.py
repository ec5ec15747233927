"""Planning never disturbs the real world: randomized trials of the SITCOM wrapper, every backend.

Each trial draws a planner kind, an env of that kind's family, a reset seed, ``n``, the
horizon ``l``, an execute mode (``"plan"`` or ``k``), runs a few SITCOM steps from a random
point of an episode, and checks:

1. planning: the real env's full simulator snapshot right after ``plan`` returns, i.e. just
   before execution, is bit-identical to its snapshot before planning (WidowX: ``SimState``,
   MuJoCo state, task counters, RNG, and the rendered observation; Gymnasium MuJoCo envs:
   MuJoCo state, derived quantities, the env's attributes and RNG; dm_control: physics, step
   counter, task RNG);
2. replay: replaying every executed action on a fresh env reset with the same seed gives
   exactly the wrapper's returned observation, rewards, flags and simulator snapshot.

Planner kinds (backend x algorithm): WidowX tasks with Algorithm 1 on simulator snapshots
(in-process, 2 worker processes), on the world model with oracle scoring (which replays
candidates in the real simulator; with and without painting the arm, which renders a model
of its own), CEM/MPPI on the world model and on the simulator;
Gymnasium MuJoCo envs (Reacher-v5, Hopper-v5) with Algorithm 1 on snapshots (in-process,
2 workers) and CEM; dm_control tasks (reacher-easy, cartpole-swingup) with Algorithm 1 and
MPPI. The world models are small and randomly initialised: planning quality is irrelevant
here, only what planning touches.

    python -m benchmarks.no_disturbance [--trials 1000] [--seed 0] [--kinds cem_sim,gym_cem]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sitcom_gym.catalog import ACTION_DIM
from sitcom_gym.registration import WIDOWX_TASKS, widowx_id

TASK_IDS = tuple(widowx_id(name) for name in WIDOWX_TASKS)
FAMILIES = {"widowx": TASK_IDS, "gym": ("Reacher-v5", "Hopper-v5"),
            "dmc": ("DMC-reacher-easy-v0", "DMC-cartpole-swingup-v0")}
# kind -> (env family, probability of being drawn)
PLANNERS = {"envsim": ("widowx", 0.25), "envsim_workers": ("widowx", 0.08), "world_model": ("widowx", 0.12),
            "world_model_painted": ("widowx", 0.08),
            "cem_wm": ("widowx", 0.05), "mppi_wm": ("widowx", 0.05), "cem_sim": ("widowx", 0.05),
            "mppi_sim": ("widowx", 0.04), "gym_envsim": ("gym", 0.09), "gym_envsim_workers": ("gym", 0.03),
            "gym_cem": ("gym", 0.04), "dmc_envsim": ("dmc", 0.08), "dmc_mppi": ("dmc", 0.04)}
IMAGE_SIZE = 32


class NoisyReach:
    """A small Policy: steer the gripper to a goal from ``obs["state"]``; samples add seeded noise."""

    def __init__(self, goal, seed: int):
        self.goal = np.asarray(goal, np.float32)
        self.rng = np.random.default_rng(seed)

    def _greedy(self, states):
        states = np.asarray(states, np.float32)
        out = np.zeros((len(states), ACTION_DIM), np.float32)
        out[:, :3] = np.clip(self.goal - states[:, :3], -0.05, 0.05)
        out[:, 6] = np.where(np.linalg.norm(self.goal - states[:, :3], axis=1) < 0.03, -1.0, 1.0)
        return out

    def act(self, obs):
        return self._greedy(np.asarray(obs["state"])[None])[0]

    def sample(self, obs_batch, temperature=1.0):
        out = self._greedy(obs_batch["state"])
        if temperature > 0:
            out[:, :6] += self.rng.normal(0, 0.03 * temperature, (len(out), 6)).astype(np.float32)
        return np.clip(out, -1, 1)

    def reset(self):
        pass

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)


class NoisyLinear:
    """A small Policy for array observations: ``tanh(W obs)`` scaled to the bounds; samples add seeded noise."""

    def __init__(self, obs_dim: int, low, high, seed: int):
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        self.weights = np.random.default_rng(seed).normal(0, 0.3, (len(self.low), obs_dim))
        self.rng = np.random.default_rng(seed)

    def _greedy(self, obs):
        scale = (self.high - self.low) / 2
        return (np.tanh(np.asarray(obs, np.float64) @ self.weights.T) * scale + (self.high + self.low) / 2
                ).astype(np.float32)

    def act(self, obs):
        return self._greedy(np.asarray(obs)[None])[0]

    def sample(self, obs_batch, temperature=1.0):
        out = self._greedy(obs_batch)
        if temperature > 0:
            out += self.rng.normal(0, 0.1 * temperature, out.shape).astype(np.float32) * (self.high - self.low) / 2
        return np.clip(out, self.low, self.high)

    def reset(self):
        pass

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)


def snapshot(env):
    from sitcom_gym.planning.snapshots import snapshots_for

    base = env.unwrapped
    return snapshots_for(base).get(base)


class WatchedPlanner:
    """Wraps a planner; records whether the real env was left bit-identical by each ``plan``."""

    def __init__(self, inner):
        self.inner = inner
        if callable(getattr(inner, "seed", None)):
            self.seed = inner.seed
        self.violations: list[str] = []
        self.calls = 0

    def plan(self, real_env, obs, policy, horizon, **kwargs):
        env = real_env.unwrapped
        before = snapshot(env)
        rendered = callable(getattr(env, "observation", None))  # WidowX: the camera image too
        image_before = env.observation()["image"] if rendered else None
        result = self.inner.plan(real_env, obs, policy, horizon, **kwargs)
        self.calls += 1
        if not snapshot(env).equals(before):
            self.violations.append(f"plan call {self.calls}: sim state changed")
        elif rendered and not np.array_equal(env.observation()["image"], image_before):
            self.violations.append(f"plan call {self.calls}: rendered observation changed")
        return result


class StayNear:
    """A toy reward on imagined final states: stay near a point (for CEM/MPPI on the world model)."""

    def score(self, rollouts):
        state = np.asarray(rollouts.final_obs["state"])
        return -np.linalg.norm(state[:, :3] - np.array([0.3, 0.0, 0.1]), axis=1)


class Planners:
    """Builds (and caches: worker pools and models are costly) the planners of each kind."""

    def __init__(self):
        self._cache = {}
        self._models = {}

    def model(self, arm_input: str = ""):
        """A tiny world model; with ``arm_input`` a conv model that renders the arm at each predicted
        state (its own MuJoCo renderer, as the shipped world model), else a patch transformer."""
        if arm_input not in self._models:
            import torch

            from sitcom_gym.world_model import (ConvDynamicsModel, ConvFiLMConfig, PatchDynamicsModel,
                                                PatchTransformerConfig)

            torch.manual_seed(0)
            if arm_input:
                model = ConvDynamicsModel(ConvFiLMConfig(image_size=IMAGE_SIZE, patch_size=8, channels=8,
                                                         encoder_blocks=0, middle_blocks=1, decoder_blocks=0,
                                                         cond_dim=16, arm_input=arm_input)).eval()
                heads = (model.head, model.state_head[-1])
            else:
                model = PatchDynamicsModel(PatchTransformerConfig(image_size=IMAGE_SIZE, patch_size=8, dim=32, heads=2,
                                                                  encoder_layers=1, decoder_layers=1)).eval()
                heads = (model.patch_head, model.state_head)
            # Non-zero heads, so imagined frames move and candidates differ.
            with torch.no_grad():
                for head in heads:
                    head.weight.normal_(0, 0.02)
            self._models[arm_input] = model
        return self._models[arm_input]

    def get(self, kind: str, env):
        from sitcom_gym.planning.envsim import SimBackend
        from sitcom_gym.planning.factory import EnvSimPlanner, WorldModelPlanner
        from sitcom_gym.planning.imagined import WorldModelBackend, make_world_model_env
        from sitcom_gym.planning.rewards import EnvReward
        from sitcom_gym.planning.trajopt import SamplingPlanner

        if kind in ("envsim", "gym_envsim", "dmc_envsim"):
            return EnvSimPlanner(reward="task" if kind == "envsim" else "env")
        if kind in ("envsim_workers", "gym_envsim_workers"):
            key = (kind, env.spec.id)
            if key not in self._cache:
                self._cache[key] = EnvSimPlanner(reward="task" if kind == "envsim_workers" else "env", workers=2)
            return self._cache[key]
        if kind in ("world_model", "world_model_painted"):
            model = self.model(arm_input="sim" if kind == "world_model_painted" else "")
            return WorldModelPlanner.for_env(env, world_model=model, reward="oracle")
        method = kind.split("_")[-1] if kind.startswith(("gym_", "dmc_")) else kind.split("_")[0]
        if kind.endswith("_wm"):
            backend, reward = WorldModelBackend(make_world_model_env(env, self.model())), StayNear()
        else:
            backend, reward = SimBackend(), ("task" if kind.endswith("_sim") else EnvReward(discount=0.95))
        return SamplingPlanner(backend, reward, method=method, iterations=2, elites=2)

    def close(self):
        for planner in self._cache.values():
            planner.close()


def draw_trial(rng, kinds=None) -> dict:
    """One random trial; its planner kind is drawn from ``kinds`` (default all) by their probabilities."""
    horizon = int(rng.integers(1, 7))
    execute = "plan" if rng.random() < 0.5 else int(rng.integers(1, horizon + 1))
    weights = np.array([PLANNERS[k][1] for k in (kinds or PLANNERS)])
    if kinds:  # renormalised only for a subset, so the default draws stay those of earlier runs
        weights = weights / weights.sum()
    kind = str(rng.choice(list(kinds or PLANNERS), p=weights))
    return {"env_id": str(rng.choice(FAMILIES[PLANNERS[kind][0]])), "seed": int(rng.integers(0, 2**31 - 1)),
            "n": int(rng.integers(1, 7)), "horizon": horizon, "execute": execute, "planner": kind,
            "warmup_steps": int(rng.integers(0, 12)), "sitcom_steps": int(rng.integers(1, 4)),
            "temperature": float(rng.choice([0.0, 0.5, 1.0, 2.0])),
            "goal": [float(rng.uniform(0.2, 0.4)), float(rng.uniform(-0.15, 0.15)), float(rng.uniform(0.03, 0.15))],
            "own_action": bool(rng.random() < 0.3)}


def make_env(env_id: str):
    import gymnasium as gym

    import sitcom_gym  # noqa: F401  (registers the ids)

    return gym.make(env_id, image_size=IMAGE_SIZE) if env_id.startswith("WidowX-") else gym.make(env_id)


def make_policy(trial: dict, env):
    if trial["env_id"].startswith("WidowX-"):
        return NoisyReach(trial["goal"], seed=trial["seed"])
    space = env.action_space
    return NoisyLinear(env.observation_space.shape[0], space.low, space.high, seed=trial["seed"])


def _same_obs(a, b) -> bool:
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in ("image", "state"))
    return np.array_equal(a, b)


def run_trial(trial: dict, planners: Planners) -> list[str]:
    """Runs one trial; returns the differences found (empty: none)."""
    from sitcom_gym.wrapper import SITCOM

    env = make_env(trial["env_id"])
    policy = make_policy(trial, env)
    watched = WatchedPlanner(planners.get(trial["planner"], env))
    wrapped = SITCOM(env, policy, planner=watched, num_candidates=trial["n"], horizon=trial["horizon"],
                     temperature=trial["temperature"], execute=trial["execute"])
    obs, _ = wrapped.reset(seed=trial["seed"])
    executed, rewards, ended = [], [], False
    for _ in range(trial["warmup_steps"]):  # start planning from a random point of the episode
        a = policy.act(obs)
        obs, r, term, trunc, _ = env.step(a)
        executed.append(np.asarray(a, np.float32))
        rewards.append(r)
        if term or trunc:
            ended = True
            break
    n_warm = len(executed)
    wrapped._obs = obs  # the wrapper plans from the real env's latest observation
    info, counts = {}, []
    own_rng = np.random.default_rng(trial["seed"])
    space = env.action_space
    for _ in range(0 if ended else trial["sitcom_steps"]):
        own = None
        if trial["own_action"]:
            own = (own_rng.uniform(-0.05, 0.05, ACTION_DIM) if trial["env_id"].startswith("WidowX-")
                   else own_rng.uniform(space.low, space.high) * 0.5).astype(np.float32)
        obs, r, term, trunc, info = wrapped.step(own)
        executed.extend(np.asarray(a, np.float32) for a in info["sitcom"]["executed_actions"])
        counts.append(len(info["sitcom"]["executed_actions"]))
        rewards.append(r)
        if term or trunc:
            break
    final_state = snapshot(env)
    problems = list(watched.violations)

    fresh = make_env(trial["env_id"])
    replay_obs, _ = fresh.reset(seed=trial["seed"])
    replay_rewards, replay_info = [], {}
    for a in executed:
        replay_obs, r, _, _, replay_info = fresh.step(a)
        replay_rewards.append(r)
    if not _same_obs(replay_obs, obs):
        problems.append("replayed observation differs from the wrapper's")
    if not snapshot(fresh).equals(final_state):
        problems.append("replayed sim state differs")
    # Rewards: each warm-up step's, then each SITCOM step's sum over the actions it executed.
    bounds = np.cumsum([n_warm] + counts)
    replay_grouped = replay_rewards[:n_warm] + [sum(replay_rewards[lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])]
    if replay_grouped != rewards:
        problems.append(f"replayed rewards differ: {replay_grouped} vs {rewards}")
    for flag in ("is_success", "is_grasped", "consecutive_grasp", "partial_success", "moved_correct_obj"):
        if info and replay_info.get(flag) != info.get(flag):
            problems.append(f"replayed flag {flag} differs")
    fresh.close()
    wrapped.close() if trial["planner"] not in ("envsim_workers", "gym_envsim_workers") else env.close()
    return problems


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kinds", default="", help=f"comma-separated planner kinds to draw from (default all: "
                                                    f"{', '.join(PLANNERS)})")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(PLANNERS))
    if unknown:
        parser.error(f"unknown planner kinds {unknown}; use some of {list(PLANNERS)}")
    import torch

    torch.set_num_threads(1)  # tiny models: a second thread only spins on a shared machine
    rng = np.random.default_rng(args.seed)
    planners = Planners()
    differ, by_kind, t0 = 0, {}, time.perf_counter()
    try:
        for i in range(args.trials):
            trial = draw_trial(rng, kinds)
            problems = run_trial(trial, planners)
            stats = by_kind.setdefault(trial["planner"], [0, 0])
            stats[0] += 1
            if problems:
                differ += 1
                stats[1] += 1
                print(f"trial {i} {trial}: {problems}", flush=True)
            if (i + 1) % 100 == 0:
                print(f"... {i + 1} trials, {differ} differ ({time.perf_counter() - t0:.0f}s)", flush=True)
    finally:
        planners.close()
    print(f"no-disturbance trials: {args.trials} run, {differ} differ "
          f"({time.perf_counter() - t0:.0f}s; seed {args.seed}; kinds {', '.join(kinds) or 'all'})")
    for kind, (count, bad) in sorted(by_kind.items()):
        print(f"  {kind:19s} {count:5d} trials, {bad} differ")
    return 0 if differ == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
