"""Planning never disturbs the real world: randomized trials of the SITCOM wrapper.

Each trial draws a task, a reset seed, ``n``, the horizon ``l``, a planner kind
(EnvSim in-process, EnvSim with 2 worker processes, the world-model planner with oracle
scoring (which replays candidates in the real simulator), torchrl CEM or MPPI on the world
model) and an execute mode (``"plan"`` or ``k``), runs a few SITCOM steps from a random
point of an episode, and checks:

1. planning: the real env's full simulator state (``SimState``: MuJoCo state, task
   counters, RNG) right after ``plan`` returns, i.e. just before execution, is bit-identical
   to its state before planning, and so is the rendered observation;
2. replay: replaying every executed action on a fresh env reset with the same seed gives
   exactly the wrapper's returned observation (image and state arrays), rewards, flags
   and simulator state.

A trial "differs" when either check fails anywhere in it. The world models are small and
randomly initialised: planning quality is irrelevant here, only what planning touches.

    python benchmarks/no_disturbance.py [--trials 1000] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

TASK_IDS = ("WidowX-PutCarrotOnPlate-v0", "WidowX-PutSpoonOnTowel-v0", "WidowX-StackGreenOnYellow-v0",
            "WidowX-PutEggplantInBasket-v0")
PLANNERS = ("envsim", "envsim_workers", "world_model", "cem", "mppi")
IMAGE_SIZE = 32


class NoisyReach:
    """A small Policy: steer the gripper to a goal from ``obs["state"]``; samples add seeded noise."""

    def __init__(self, goal, seed: int):
        self.goal = np.asarray(goal, np.float32)
        self.rng = np.random.default_rng(seed)

    def _greedy(self, states):
        states = np.asarray(states, np.float32)
        out = np.zeros((len(states), 7), np.float32)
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


class WatchedPlanner:
    """Wraps a planner; records whether the real env was left bit-identical by each ``plan``."""

    def __init__(self, inner):
        self.inner = inner
        self.needs_first_actions = getattr(inner, "needs_first_actions", True)
        self.violations: list[str] = []
        self.calls = 0

    def plan(self, real_env, obs, first_actions, policy, horizon, return_rollouts=False):
        env = real_env.unwrapped
        before = env.get_sim_state()
        image_before = env.observation()["image"]
        result = self.inner.plan(real_env, obs, first_actions, policy, horizon, return_rollouts=return_rollouts)
        self.calls += 1
        if not env.get_sim_state().equals(before):
            self.violations.append(f"plan call {self.calls}: sim state changed")
        elif not np.array_equal(env.observation()["image"], image_before):
            self.violations.append(f"plan call {self.calls}: rendered observation changed")
        return result


class Planners:
    """Builds (and caches: worker pools and models are costly) the planners of each kind."""

    def __init__(self):
        self._cache = {}
        self._model = None

    def model(self):
        if self._model is None:
            import torch

            from sitcom_gym.world_model.dynamics import DynamicsConfig, PatchDynamicsModel

            torch.manual_seed(0)
            self._model = PatchDynamicsModel(DynamicsConfig(image_size=IMAGE_SIZE, patch_size=8, dim=32, heads=2,
                                                            encoder_layers=1, decoder_layers=1, mlp_ratio=2)).eval()
            # Non-zero heads, so imagined frames move and candidates differ.
            with torch.no_grad():
                for head in (self._model.patch_head, self._model.state_head):
                    head.weight.normal_(0, 0.02)
        return self._model

    def get(self, kind: str, env):
        from sitcom_gym.planning.envsim import EnvSimPlanner
        from sitcom_gym.planning.imagined import TorchRLPlanner, WorldModelPlanner, make_world_model_env

        if kind == "envsim":
            return EnvSimPlanner(reward="task")
        if kind == "envsim_workers":
            key = (kind, env.unwrapped.task.name)
            if key not in self._cache:
                self._cache[key] = EnvSimPlanner(reward="task", workers=2)
            return self._cache[key]
        if kind == "world_model":
            return WorldModelPlanner.for_env(env, world_model=self.model(), reward="oracle")
        import torch

        def reward_fn(pixels, state, action):  # imagined reward: stay near a point
            return -torch.linalg.norm(state[:, :3] - torch.tensor([0.3, 0.0, 0.1]), dim=-1)

        wm = make_world_model_env(env, self.model(), reward_fn=reward_fn)
        return TorchRLPlanner(wm, method=kind, optim_steps=2, num_candidates=8, top_k=2)

    def close(self):
        for planner in self._cache.values():
            planner.close()


def draw_trial(rng) -> dict:
    horizon = int(rng.integers(1, 7))
    execute = "plan" if rng.random() < 0.5 else int(rng.integers(1, horizon + 1))
    kind = str(rng.choice(PLANNERS, p=[0.4, 0.1, 0.3, 0.1, 0.1]))
    return {"env_id": str(rng.choice(TASK_IDS)), "seed": int(rng.integers(0, 2**31 - 1)),
            "n": int(rng.integers(1, 7)), "horizon": horizon, "execute": execute, "planner": kind,
            "warmup_steps": int(rng.integers(0, 12)), "sitcom_steps": int(rng.integers(1, 4)),
            "temperature": float(rng.choice([0.0, 0.5, 1.0, 2.0])),
            "goal": [float(rng.uniform(0.2, 0.4)), float(rng.uniform(-0.15, 0.15)), float(rng.uniform(0.03, 0.15))],
            "own_action": bool(rng.random() < 0.3)}


def run_trial(trial: dict, planners: Planners) -> list[str]:
    """Runs one trial; returns the differences found (empty: none)."""
    import gymnasium as gym

    import sitcom_gym  # noqa: F401
    from sitcom_gym.wrapper import SITCOM

    env = gym.make(trial["env_id"], image_size=IMAGE_SIZE)
    policy = NoisyReach(trial["goal"], seed=trial["seed"])
    watched = WatchedPlanner(planners.get(trial["planner"], env))
    wrapped = SITCOM(env, policy, planner=watched, num_candidates=trial["n"], horizon=trial["horizon"],
                     temperature=trial["temperature"], execute=trial["execute"])
    obs, _ = wrapped.reset(seed=trial["seed"])
    executed, rewards = [], []
    for _ in range(trial["warmup_steps"]):  # start planning from a random point of the episode
        a = policy.act(obs)
        obs, r, term, trunc, _ = env.step(a)
        executed.append(np.asarray(a, np.float32))
        rewards.append(r)
    wrapped._obs = obs  # the wrapper plans from the real env's latest observation
    info, counts = {}, []
    own_rng = np.random.default_rng(trial["seed"])
    for _ in range(trial["sitcom_steps"]):
        own = own_rng.uniform(-0.05, 0.05, 7).astype(np.float32) if trial["own_action"] else None
        obs, r, term, trunc, info = wrapped.step(own)
        executed.extend(np.asarray(a, np.float32) for a in info["executed_actions"])
        counts.append(len(info["executed_actions"]))
        rewards.append(r)
        if term or trunc:
            break
    final_state = env.unwrapped.get_sim_state()
    problems = list(watched.violations)

    fresh = gym.make(trial["env_id"], image_size=IMAGE_SIZE)
    replay_obs, _ = fresh.reset(seed=trial["seed"])
    replay_rewards, replay_info = [], {}
    for a in executed:
        replay_obs, r, _, _, replay_info = fresh.step(a)
        replay_rewards.append(r)
    if not (np.array_equal(replay_obs["image"], obs["image"]) and np.array_equal(replay_obs["state"], obs["state"])):
        problems.append("replayed observation differs from the wrapper's")
    if not fresh.unwrapped.get_sim_state().equals(final_state):
        problems.append("replayed sim state differs")
    # Rewards: each warm-up step's, then each SITCOM step's sum over the actions it executed.
    n_warm = trial["warmup_steps"]
    bounds = np.cumsum([n_warm] + counts)
    replay_grouped = replay_rewards[:n_warm] + [sum(replay_rewards[lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])]
    if replay_grouped != rewards:
        problems.append(f"replayed rewards differ: {replay_grouped} vs {rewards}")
    for flag in ("is_success", "is_grasped", "consecutive_grasp", "partial_success", "moved_correct_obj"):
        if info and replay_info.get(flag) != info.get(flag):
            problems.append(f"replayed flag {flag} differs")
    fresh.close()
    wrapped.close() if trial["planner"] != "envsim_workers" else env.close()
    return problems


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)  # tiny models: a second thread only spins on a shared machine
    rng = np.random.default_rng(args.seed)
    planners = Planners()
    differ, by_kind, t0 = 0, {}, time.perf_counter()
    try:
        for i in range(args.trials):
            trial = draw_trial(rng)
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
          f"({time.perf_counter() - t0:.0f}s; seed {args.seed})")
    for kind, (count, bad) in sorted(by_kind.items()):
        print(f"  {kind:15s} {count:5d} trials, {bad} differ")
    return 0 if differ == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
