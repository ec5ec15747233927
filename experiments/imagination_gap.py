"""What planning needs from a world model: imagined plans against simulated ones, step by step.

Start states come from the SFT policy's *own* episodes (``--start-episodes`` per task, the
first half, rounded up, greedy and the rest at temperature 1) on validation seeds, where
planning starts. From each, the same ``n`` first actions (drawn
at the planner's temperature) are rolled out ``l`` steps twice with the same greedy
follow-up policy: in the simulator (the EnvSim plan) and in the world model (the
imagined plan). The imagined plan's actions are then replayed in the simulator, so every
imagined step has a rendered twin. Per task and per step ``l = 1..horizon``:

* **regret**: task reward of the EnvSim plan minus that of the imagined plan (replayed),
  candidate by candidate (same first action), and per decision (EnvSim's best minus the
  best imagined plan's, both scored by the oracle); with the EnvSim oracle spread (best
  minus worst candidate) for scale. Positive regret = imagination loses reward;
* **imagined spread**: the oracle spread of the replayed imagined plans. Oracle scoring keeps the
  best of them, so a world model whose plans vary more than EnvSim's can score above it;
* **picks**: how often the oracle-scored imagined plans pick EnvSim's best candidate, over
  the decisions whose EnvSim spread is clear (> ``--clear``);
* **position errors (cm)**: imagined end-effector vs the replayed true one; the VLA object
  head's source estimate on the imagined frame vs on the rendered frame, and the rendered
  frame's estimate vs the true source position (how good the reading itself is);
* **action disagreement (mm)**: the policy's greedy translation on the imagined frame vs on
  the rendered frame of the same step;
* **frame error**: the mean absolute pixel difference (0-255) of the imagined frame and its
  rendered twin;
* **degraded-simulator controls** (``--noisy-sim``, ``--blurred-sim``): the EnvSim plan again,
  its follow-up policy reading the rendered frames with i.i.d. Gaussian pixel noise of each given
  sigma (0-255 units), or blurred by a Gaussian of each given sigma (pixels). Their frame error
  (measured), regret and same-pick rate against the clean EnvSim plan are the ceiling of a world
  model whose frames are that close to the rendered ones, with errors of that kind: how much of
  the gap the policy's own sensitivity to its frames explains;
* **motion**: the mean translation of the plans' actions (EnvSim's and the imagined ones, mm) and how
  far the end effector has travelled from the start state (cm): along the EnvSim plan, along the
  imagined plan replayed in the simulator, and in imagination;
* **gained-simulator controls** (``--gained-sim``): the EnvSim plan again, the follow-up policy's
  translations scaled by each given gain. A gain above 1 that scores above the EnvSim plan
  (negative candidate regret) says the policy's follow-ups move too little, so a world model that
  under-predicts motion, and so draws longer follow-ups, can outscore the simulator.

Pooled figures carry 95% bootstrap intervals that resample whole start episodes within each
task and start temperature (decisions of one episode are related, so they are drawn together).

Closed loop (as WorldGym reports it): the SFT policy acts for a whole episode inside the
world model from the reset observation; its actions are replayed in the simulator, and the
outcome is compared with the real greedy episode from the same seed (success rates and the
per-task Pearson r of the final task reward).

Usage::

    python -m experiments.imagination_gap --world-model sitcom_gym/checkpoints/dynamics_finetuned.pt
    python -m experiments.imagination_gap --world-model base --states-per-task 4 --closed-loop-seeds 2
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import ACTION_DIM, EVALUATION_SEED_START, STATE_DIM, VALIDATION_SEED_START

VALIDATION_SEED = 92_000  # inside the validation range 90000-99999; never evaluation seeds
SAME_PICK_TARGET = 0.60  # issue 13: pick EnvSim's candidate in >= 60% of the clear decisions


def _task_reward(info: dict) -> float:
    return float(sum(info["reward_terms"].values()))


def _batch(frames, states, instruction: str) -> dict:
    return {"image": frames, "state": states, "instruction": [instruction] * len(frames)}


def start_states(env, policy, seed: int, count: int, temperature: float, rng) -> list[tuple]:
    """``count`` (sim state, obs) pairs from one policy episode, spread over its steps; each obs carries what
    the robot reports (``robot_start``: the controller's target and, after the first, the step before it),
    as a world-model backend starts from."""
    from sitcom_gym.planning.imagined import robot_start
    from sitcom_gym.policies.protocol import stack_observations

    obs, _ = env.reset(seed=seed)
    visited = [(env.unwrapped.get_sim_state(), robot_start(env, obs))]
    limit = env.spec.max_episode_steps if env.spec is not None else 60
    for _ in range(limit - 1):
        if temperature > 0:
            action = policy.sample(stack_observations([obs]), temperature)[0]
        else:
            action = policy.act(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
        visited.append((env.unwrapped.get_sim_state(), robot_start(env, obs)))
    picks = rng.choice(len(visited), size=min(count, len(visited)), replace=False)
    return [visited[i] for i in sorted(picks)]


def start_episodes(episodes: int, states: int) -> list[tuple[float, int]]:
    """The start episodes of a task: the first half (rounded up) greedy, the rest at temperature 1.

    Args:
        episodes: how many episodes.
        states: how many start states in all, shared out as evenly as the count allows, the
            later episodes taking the extra ones (an episode may get none).

    Returns:
        ``(temperature, start states)`` per episode.
    """
    counts = [len(part) for part in np.array_split(np.arange(states), episodes)][::-1]
    return [(0.0 if j < (episodes + 1) // 2 else 1.0, count) for j, count in enumerate(counts)]


def noisy_frames(sigma: float, rng: np.random.Generator):
    """An observation transform that adds i.i.d. Gaussian pixel noise to the frame.

    Args:
        sigma: the noise's standard deviation, in 0-255 units; the noisy frame is rounded and
            clipped back to uint8.
        rng: where the noise is drawn from.

    Returns:
        ``perceive(obs) -> obs`` with a noisy copy of ``obs["image"]`` (the rest unchanged).
    """

    def perceive(obs: dict) -> dict:
        image = np.asarray(obs["image"], np.float32) + rng.normal(0.0, sigma, np.shape(obs["image"]))
        return {**obs, "image": np.clip(np.rint(image), 0, 255).astype(np.uint8)}

    return perceive


def blurred_frames(sigma: float):
    """An observation transform that blurs the frame with a Gaussian of ``sigma`` pixels.

    Args:
        sigma: the blur's standard deviation, in pixels (> 0).

    Returns:
        ``perceive(obs) -> obs`` with a blurred copy of ``obs["image"]`` (the rest unchanged).
    """
    import cv2

    def perceive(obs: dict) -> dict:
        return {**obs, "image": cv2.GaussianBlur(np.ascontiguousarray(obs["image"]), (0, 0), sigma)}

    return perceive


def gained_follow_ups(gain: float):
    """An action transform that scales the translation of a follow-up action by ``gain``.

    Args:
        gain: the factor (> 0); rotation and gripper are unchanged.

    Returns:
        ``adjust(action) -> action``, a scaled copy.
    """

    def adjust(action):
        action = np.array(action, np.float32, copy=True)
        action[:3] *= gain
        return action

    return adjust


# prefix -> (what, unit)
CONTROL_KINDS = {"noisy": ("noise", "/255"), "blurred": ("blur", " px"), "gained": ("gain", "x")}
FRAME_CONTROLS = ("noisy", "blurred")  # the controls that degrade frames (plotted against frame error)


def control_kind(prefix: str) -> tuple[str, str]:
    """``"noisy4_"`` -> ``("noisy", "4")``: a control's kind and its sigma as written."""
    for kind in CONTROL_KINDS:
        if prefix.startswith(kind) and prefix.endswith("_"):
            return kind, prefix[len(kind):-1]
    raise ValueError(f"{prefix!r} is not a control's prefix.")


def control_label(prefix: str) -> str:
    """A control's label: ``"noisy4_"`` -> ``"noise 4/255"``, ``"blurred0.5_"`` -> ``"blur 0.5 px"``,
    ``"gained1.5_"`` -> ``"gain 1.5x"``."""
    kind, sigma = control_kind(prefix)
    what, unit = CONTROL_KINDS[kind]
    return f"{what} {sigma}{unit}"


def sim_plans(env, start, first_actions, policy, horizon: int, follow: bool, perceive=None, adjust=None):
    """Rolls each candidate in the simulator from ``start``.

    With ``follow`` the candidate's later actions come from the greedy policy on the rendered
    frames (the EnvSim plan), passed through ``perceive`` when given (a noisy control), and each
    such action through ``adjust`` when given (a gained control); without,
    ``first_actions`` is a full ``(n, horizon, 7)`` plan to replay. Returns actions, per-step
    rewards, states, frames and true source positions; with ``perceive`` also ``perceived_mae``,
    the per-step mean absolute difference of the perceived and the rendered frames.
    """
    from sitcom_gym.data.replay import current_object_positions

    base = env.unwrapped
    n = len(first_actions)
    out = {"actions": np.zeros((n, horizon, ACTION_DIM), np.float32), "reward": np.zeros((n, horizon)),
           "state": np.zeros((n, horizon, STATE_DIM), np.float32), "source": np.zeros((n, horizon, 3)),
           "frames": None}
    perceived_error = np.zeros((n, horizon))
    frames = []
    for i in range(n):
        base.set_sim_state(start)
        action = first_actions[i] if follow else first_actions[i, 0]
        row = []
        for t in range(horizon):
            out["actions"][i, t] = action
            obs, _, _, _, info = base.step(action)
            out["reward"][i, t] = _task_reward(info)
            out["state"][i, t] = obs["state"]
            out["source"][i, t] = current_object_positions(base)[:3]
            row.append(obs["image"])
            seen = obs
            if follow and perceive is not None:
                seen = perceive(obs)
                perceived_error[i, t] = np.abs(seen["image"].astype(np.float32) - obs["image"]).mean()
            if t + 1 < horizon:
                action = policy.act(seen) if follow else first_actions[i, t + 1]
                if follow and adjust is not None:
                    action = adjust(action)
        frames.append(np.stack(row))
    base.set_sim_state(start)
    out["frames"] = np.stack(frames)  # (n, horizon, H, W, 3)
    if perceive is not None:
        out["perceived_mae"] = perceived_error.mean(0)
    return out


def imagined_plans(model, obs, first_actions, policy, horizon: int):
    """The same candidates imagined in the world model, follow-ups from the greedy policy."""
    import torch

    from sitcom_gym.world_model.history import observation_history, previous_step

    n = len(first_actions)
    frames = model.frames_to_tensor(np.repeat(np.asarray(obs["image"])[None], n, 0))
    state = torch.from_numpy(np.repeat(np.asarray(obs["state"], np.float32)[None], n, 0))
    history = observation_history(obs).expand(n, -1)
    actions = np.zeros((n, horizon, ACTION_DIM), np.float32)
    images, states = [], []
    action = np.asarray(first_actions, np.float32)
    with torch.no_grad():
        for t in range(horizon):
            actions[:, t] = action
            previous, action_t = state, torch.from_numpy(action)
            frames, state = model.step(frames, state, action_t, history)
            history = previous_step(action_t, previous, state, history)
            images.append(model.tensor_to_frames(frames))
            states.append(state.numpy().copy())
            if t + 1 < horizon:
                action = policy.sample(_batch(images[-1], states[-1], str(obs["instruction"])), temperature=0.0)
    return {"actions": actions, "frames": np.stack(images, 1), "state": np.stack(states, 1)}


def locate_sources(policy, frames: np.ndarray) -> np.ndarray:
    """World xyz of the source object that the VLA's object head reads off ``(N, H, W, 3)`` frames."""
    import torch

    images = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255.0)
    with torch.inference_mode():
        norm = policy.model.locate(images).numpy()[:, :3]
    return norm * policy.state_std[:3] + policy.state_mean[:3]


def greedy_translation(policy, frames, states, instruction: str) -> np.ndarray:
    return policy.sample(_batch(frames, states, instruction), temperature=0.0)[:, :3]


def _pick_figures(r_env: np.ndarray, r_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decision regret and same-pick of the plans scored ``r_other`` against EnvSim's ``r_env``."""
    horizon = r_env.shape[1]
    regret = r_env.max(0) - r_other[r_other.argmax(0), np.arange(horizon)]
    return regret, (r_other.argmax(0) == r_env.argmax(0)).astype(float)


def decision_metrics(env, model, policy, start, obs, first_actions, horizon: int,
                     controls: dict | None = None) -> dict:
    """Every per-step figure of one decision.

    Args:
        env: the task env; its simulator state is restored to ``start`` afterwards.
        model: the world model.
        policy: the greedy follow-up policy.
        start: the simulator state of the decision.
        obs: the observation at ``start``.
        first_actions: ``(n, 7)`` candidate first actions.
        horizon: plan length l.
        controls: ``{prefix: (perceive, adjust)}``, the simulator controls (``noisy{sigma}_``,
            ``blurred{sigma}_``, ``gained{gain}_``): the frame transform their follow-up policy
            reads through and the transform of its actions (either may be None).

    Returns:
        Arrays of length ``horizon``: the world model's figures, and for each control
        ``{prefix}candidate_regret``, ``{prefix}decision_regret``, ``{prefix}same_pick`` and
        ``{prefix}frame_mae`` (zero where the frames are not transformed).
    """
    envsim = sim_plans(env, start, first_actions, policy, horizon, follow=True)
    imagined = imagined_plans(model, obs, first_actions, policy, horizon)
    replay = sim_plans(env, start, imagined["actions"], policy, horizon, follow=False)
    n = len(first_actions)
    flat = lambda a: a.reshape(n * horizon, *a.shape[2:])  # noqa: E731
    src_imagined = locate_sources(policy, flat(imagined["frames"])).reshape(n, horizon, 3)
    src_rendered = locate_sources(policy, flat(replay["frames"])).reshape(n, horizon, 3)
    instruction = str(obs["instruction"])
    act_imagined = greedy_translation(policy, flat(imagined["frames"]), flat(imagined["state"]), instruction)
    act_rendered = greedy_translation(policy, flat(replay["frames"]), flat(replay["state"]), instruction)
    r_env, r_wm = envsim["reward"], replay["reward"]
    decision_regret, same_pick = _pick_figures(r_env, r_wm)
    figures = {}
    for name, (perceive, adjust) in (controls or {}).items():
        plans = sim_plans(env, start, first_actions, policy, horizon, follow=True, perceive=perceive, adjust=adjust)
        figures[name + "candidate_regret"] = (r_env - plans["reward"]).mean(0)
        figures[name + "decision_regret"], figures[name + "same_pick"] = _pick_figures(r_env, plans["reward"])
        figures[name + "frame_mae"] = plans.get("perceived_mae", np.zeros(horizon))
    start_ee = np.asarray(obs["state"], np.float32)[:3]
    travel = lambda states: 100 * np.linalg.norm(states[..., :3] - start_ee, axis=-1).mean(0)  # noqa: E731
    translation = lambda actions: 1000 * np.linalg.norm(actions[..., :3], axis=-1).mean(0)  # noqa: E731
    return {
        "candidate_regret": (r_env - r_wm).mean(0),
        "decision_regret": decision_regret,
        "spread": r_env.max(0) - r_env.min(0),
        "imagined_spread": r_wm.max(0) - r_wm.min(0),
        "same_pick": same_pick,
        **figures,
        "ee_cm": 100 * np.linalg.norm(imagined["state"][..., :3] - replay["state"][..., :3], axis=-1).mean(0),
        "source_imagined_vs_rendered_cm": 100 * np.linalg.norm(src_imagined - src_rendered, axis=-1).mean(0),
        "source_rendered_vs_true_cm": 100 * np.linalg.norm(src_rendered - replay["source"], axis=-1).mean(0),
        "action_mm": 1000 * np.linalg.norm(act_imagined - act_rendered, axis=-1).reshape(n, horizon).mean(0),
        "frame_mae": np.abs(imagined["frames"].astype(np.float32) - replay["frames"]).mean((0, 2, 3, 4)),
        "envsim_translation_mm": translation(envsim["actions"]),
        "imagined_translation_mm": translation(imagined["actions"]),
        "envsim_ee_travel_cm": travel(envsim["state"]),
        "replayed_ee_travel_cm": travel(replay["state"]),
        "imagined_ee_travel_cm": travel(imagined["state"]),
    }


def closed_loop(env, model, policy, seed: int) -> dict:
    """Real greedy episode vs the greedy episode imagined from the same reset, replayed in the sim."""
    import torch

    from sitcom_gym.world_model.history import previous_step

    obs, _ = env.reset(seed=seed)
    start = env.unwrapped.get_sim_state()
    limit = env.spec.max_episode_steps if env.spec is not None else 60
    real_info, real_obs = None, obs
    for _ in range(limit):
        real_obs, _, terminated, truncated, real_info = env.unwrapped.step(policy.act(real_obs))
        if terminated:
            break
    frames = model.frames_to_tensor(np.asarray(obs["image"])[None])
    state = torch.from_numpy(np.asarray(obs["state"], np.float32)[None])
    batch = _batch(np.asarray(obs["image"])[None], state.numpy(), str(obs["instruction"]))
    actions, history = [], None
    with torch.no_grad():
        for _ in range(limit):
            action = policy.sample(batch, temperature=0.0)
            actions.append(action[0])
            previous, action_t = state, torch.from_numpy(action)
            frames, state = model.step(frames, state, action_t, history)
            history = previous_step(action_t, previous, state, history)
            batch = _batch(model.tensor_to_frames(frames), state.numpy().copy(), str(obs["instruction"]))
    env.unwrapped.set_sim_state(start)
    info = None
    for action in actions:
        _, _, terminated, _, info = env.unwrapped.step(action)
        if terminated:
            break
    return {"real_success": bool(real_info["is_success"]), "real_reward": _task_reward(real_info),
            "imagined_success": bool(info["is_success"]), "imagined_reward": _task_reward(info)}


def run(args) -> dict:
    import gymnasium as gym
    import torch

    import sitcom_gym
    from sitcom_gym.planning.base import replicate_observation
    from sitcom_gym.planning.imagined import load_world_model
    from sitcom_gym.policies import load_policy

    torch.set_num_threads(args.threads)
    model = load_world_model(args.world_model)
    policy = load_policy(args.policy, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    # One stream per control, apart from rng: the decisions match those of a run without controls.
    controls = {f"noisy{sigma:g}_": (noisy_frames(sigma, np.random.default_rng([args.seed, 1, i])), None)
                for i, sigma in enumerate(args.noisy_sim)}
    controls.update({f"blurred{sigma:g}_": (blurred_frames(sigma), None) for sigma in args.blurred_sim})
    controls.update({f"gained{gain:g}_": (None, gained_follow_ups(gain)) for gain in args.gained_sim})
    report = {"world_model": args.world_model, "policy": args.policy, "num_candidates": args.num_candidates,
              "horizon": args.horizon, "temperature": args.temperature, "clear": args.clear,
              "states_per_task": args.states_per_task, "start_episodes": args.start_episodes,
              "noisy_sim": list(args.noisy_sim), "blurred_sim": list(args.blurred_sim),
              "gained_sim": list(args.gained_sim), "tasks": {}}
    t0 = time.perf_counter()
    for k, suffix in enumerate(args.tasks):
        env = gym.make(sitcom_gym.widowx_id(suffix), image_size=model.image_size)
        decisions, episodes, temperatures = [], [], []
        for j, (temperature, count) in enumerate(start_episodes(args.start_episodes, args.states_per_task)):
            seed = args.first_seed + 100 * k + j
            for start, obs in start_states(env, policy, seed, count, temperature, rng):
                policy.seed(int(rng.integers(2**31)))
                observed = {k: obs[k] for k in ("image", "state", "instruction")}  # without the robot's report
                first = policy.sample(replicate_observation(observed, args.num_candidates), args.temperature)
                decisions.append(decision_metrics(env, model, policy, start, obs, first, args.horizon,
                                                  controls))
                episodes.append(j)
                temperatures.append(temperature)
        loops = [closed_loop(env, model, policy, args.first_seed + 100 * k + 50 + i)
                 for i in range(args.closed_loop_seeds)]
        env.close()
        report["tasks"][suffix] = summarise(decisions, loops, args.clear, episodes, temperatures)
        print(f"{suffix}: {len(decisions)} decisions, {len(loops)} closed-loop episodes "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    report["all"] = summarise_tasks(report["tasks"], args.clear)
    report["seconds"] = time.perf_counter() - t0
    return report


def _plan_sets(figures) -> list[str]:
    """The prefixes of the plan sets scored against EnvSim: ``""`` (the world model) and the controls'."""
    return [k[:-len("same_pick")] for k in figures if k.endswith("same_pick")]


def _same_pick_clear(picks: np.ndarray, clear: np.ndarray) -> list[float]:
    return [float(picks[clear[:, t], t].mean()) if clear[:, t].any() else float("nan") for t in range(picks.shape[1])]


def _add_regret_over_spread(summary: dict, plan_sets: list[str]) -> None:
    for prefix in plan_sets:
        summary[f"{prefix}regret_over_spread"] = (np.asarray(summary[f"{prefix}decision_regret"]) / np.maximum(
            np.asarray(summary["spread"]), 1e-9)).tolist()


def summarise(decisions: list[dict], loops: list[dict], clear: float, episodes: list[int] | None = None,
              temperatures: list[float] | None = None) -> dict:
    """One task's figures.

    Args:
        decisions: :func:`decision_metrics` of each decision.
        loops: :func:`closed_loop` of each closed-loop episode.
        clear: the EnvSim spread above which a decision is clear.
        episodes: each decision's start episode (default: all from one).
        temperatures: the temperature of each decision's start episode (default: all 0).

    Returns:
        Per-step means, pick rates on clear decisions, the closed-loop figures and, under
        ``_raw``, the per-decision arrays the pooled figures and intervals are made from.
    """
    plan_sets = _plan_sets(decisions[0])
    pick_keys = [f"{prefix}same_pick" for prefix in plan_sets]
    out = {"per_step_means": [k for k in decisions[0] if k not in pick_keys], "plan_sets": plan_sets}
    out.update({k: np.mean([d[k] for d in decisions], 0).tolist() for k in out["per_step_means"]})
    spread = np.stack([d["spread"] for d in decisions])
    clear_mask = spread > clear
    out["clear_decisions"] = clear_mask.sum(0).tolist()
    out["decisions"] = len(decisions)
    out["_raw"] = {"spread": spread.tolist(), "episode": list(episodes or [0] * len(decisions)),
                   "start_temperature": list(temperatures or [0.0] * len(decisions))}
    for prefix in plan_sets:
        out["_raw"][f"{prefix}decision_regret"] = np.stack([d[f"{prefix}decision_regret"] for d in decisions]).tolist()
        picks = np.stack([d[f"{prefix}same_pick"] for d in decisions])
        out[f"{prefix}same_pick_clear"] = _same_pick_clear(picks, clear_mask)
        out["_raw"][f"{prefix}same_pick"] = picks.tolist()
    _add_regret_over_spread(out, plan_sets)
    real = np.array([r["real_reward"] for r in loops])
    imagined = np.array([r["imagined_reward"] for r in loops])
    out["closed_loop"] = {
        "episodes": len(loops),
        "real_success": float(np.mean([r["real_success"] for r in loops])) if loops else float("nan"),
        "imagined_success": float(np.mean([r["imagined_success"] for r in loops])) if loops else float("nan"),
        "success_agreement": float(np.mean([r["real_success"] == r["imagined_success"] for r in loops]))
        if loops else float("nan"),
        "reward_pearson_r": float(np.corrcoef(real, imagined)[0, 1]) if len(loops) > 2 and real.std() > 0
        and imagined.std() > 0 else float("nan"),
    }
    return out


def summarise_tasks(tasks: dict, clear_spread: float) -> dict:
    """All tasks pooled: per-step means over every decision and the clear-decision pick rates."""
    first = next(iter(tasks.values()))
    raw = {k: np.concatenate([np.asarray(t["_raw"][k]) for t in tasks.values()]) for k in first["_raw"]}
    raw["task"] = np.concatenate([[i] * len(t["_raw"]["spread"]) for i, t in enumerate(tasks.values())])
    weights = np.array([t["decisions"] for t in tasks.values()], float)
    pooled = {k: np.average([t[k] for t in tasks.values()], axis=0, weights=weights).tolist()
              for k in first["per_step_means"]}
    pooled["plan_sets"] = first["plan_sets"]
    clear = raw["spread"] > clear_spread
    for prefix in first["plan_sets"]:
        pooled[f"{prefix}same_pick_clear"] = _same_pick_clear(raw[f"{prefix}same_pick"], clear)
    pooled["clear_decisions"] = clear.sum(0).tolist()
    _add_regret_over_spread(pooled, first["plan_sets"])
    pooled["ci95"] = bootstrap_intervals(raw, clear_spread, first["plan_sets"])
    pooled["ci95_min_episodes"] = min(len(episodes) for episodes in episode_strata(raw).values())
    return pooled


def bootstrap_intervals(raw: dict, clear_spread: float, plan_sets: list[str], resamples: int = 2000,
                        seed: int = 0) -> dict:
    """95% percentile intervals of the pooled figures at each step, start episodes resampled.

    Each resample draws, within every stratum (a task and a start temperature), as many start
    episodes as it has, with replacement, and takes all of their decisions: decisions of one
    episode share its states, so drawing them one by one would make the intervals too narrow.
    With few episodes per stratum the intervals are too narrow all the same (with 2 there are
    3 distinct draws); :func:`episode_strata` says how many each stratum has.

    Args:
        raw: per-decision ``(decisions, horizon)`` arrays: ``spread`` and, for each plan set,
            ``{prefix}decision_regret`` and ``{prefix}same_pick``; optional per-decision ``task``,
            ``start_temperature`` and ``episode`` ids (without an ``episode`` every decision is
            its own episode).
        clear_spread: the EnvSim spread above which a decision is clear.
        plan_sets: the plan sets' prefixes (``""`` for the world model, then the controls').
        resamples: bootstrap resamples.
        seed: the resampling seed.

    Returns:
        ``{prefix}regret_over_spread`` (the pooled mean regret over the pooled mean spread) and
        ``{prefix}same_pick_clear``, each a ``[low, high]`` pair per step (NaN where a step has no
        clear decision).
    """
    spread = np.asarray(raw["spread"], float)
    episodes_of_stratum = episode_strata(raw)
    regret = {prefix: np.asarray(raw[f"{prefix}decision_regret"], float) for prefix in plan_sets}
    picks = {prefix: np.asarray(raw[f"{prefix}same_pick"], float) for prefix in plan_sets}
    rng = np.random.default_rng(seed)
    figures = {f"{prefix}{name}": [] for prefix in plan_sets for name in ("regret_over_spread", "same_pick_clear")}
    for _ in range(resamples):
        rows = np.concatenate([episodes[j] for episodes in episodes_of_stratum.values()
                               for j in rng.integers(len(episodes), size=len(episodes))])
        clear = spread[rows] > clear_spread
        clear_count = clear.sum(0)
        mean_spread = np.maximum(spread[rows].mean(0), 1e-9)
        for prefix in plan_sets:
            figures[f"{prefix}regret_over_spread"].append(regret[prefix][rows].mean(0) / mean_spread)
            figures[f"{prefix}same_pick_clear"].append(
                np.where(clear_count > 0, (picks[prefix][rows] * clear).sum(0) / np.maximum(clear_count, 1), np.nan))
    return {name: [np.nanpercentile(column, [2.5, 97.5]).tolist() if np.isfinite(column).any()
                   else [float("nan")] * 2 for column in np.asarray(samples).T]
            for name, samples in figures.items()}


def episode_strata(raw: dict) -> dict:
    """The decisions' rows grouped by start episode within each stratum (task, start temperature).

    Args:
        raw: per-decision arrays; optional ``task``, ``start_temperature`` and ``episode`` ids
            (without an ``episode`` every decision is its own episode).

    Returns:
        ``{(task, start temperature): [rows of one episode, ...]}``.
    """
    count = len(raw["spread"])
    strata = zip(np.asarray(raw.get("task", np.zeros(count))).tolist(),
                 np.asarray(raw.get("start_temperature", np.zeros(count))).tolist())
    rows_of_episode = {}
    for i, (stratum, episode) in enumerate(zip(strata, np.asarray(raw.get("episode", np.arange(count))).tolist())):
        rows_of_episode.setdefault((stratum, episode), []).append(i)
    episodes_of_stratum = {}
    for (stratum, _), rows in rows_of_episode.items():
        episodes_of_stratum.setdefault(stratum, []).append(np.asarray(rows))
    return episodes_of_stratum


def to_markdown(report: dict) -> str:
    lines = [f"world model {report['world_model']}, policy {report['policy']}, n={report['num_candidates']}, "
             f"l=1..{report['horizon']}, clear spread > {report['clear']}", ""]
    cols = ["l", "cand. regret", "dec. regret", "spread", "imag. spread", "dec. regret / spread", "same pick (clear)",
            "EE cm", "src img-vs-rend cm", "src rend-vs-true cm", "action mm", "frame MAE",
            "transl. mm EnvSim / imag.", "EE travel cm EnvSim / replayed / imag."]
    controls = [prefix for prefix in report["all"]["plan_sets"] if prefix]
    for prefix in controls:
        cols += [f"sim, {control_label(prefix)}: {figure}"
                 for figure in ("frame MAE", "cand. regret", "dec. regret / spread", "same pick (clear)")]
    for name, t in list(report["tasks"].items()) + [("all tasks", report["all"])]:
        lines += [f"### {name}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for i in range(report["horizon"]):
            lines.append(f"| {i + 1} | {t['candidate_regret'][i]:.3f} | {t['decision_regret'][i]:.3f} | "
                         f"{t['spread'][i]:.3f} | {t['imagined_spread'][i]:.3f} | {t['regret_over_spread'][i]:.2f} | "
                         f"{t['same_pick_clear'][i]:.2f} "
                         f"({t['clear_decisions'][i]}) | {t['ee_cm'][i]:.2f} | "
                         f"{t['source_imagined_vs_rendered_cm'][i]:.2f} | {t['source_rendered_vs_true_cm'][i]:.2f} | "
                         f"{t['action_mm'][i]:.2f} | {t['frame_mae'][i]:.2f} | "
                         f"{t['envsim_translation_mm'][i]:.2f} / {t['imagined_translation_mm'][i]:.2f} | "
                         f"{t['envsim_ee_travel_cm'][i]:.2f} / {t['replayed_ee_travel_cm'][i]:.2f} / "
                         f"{t['imagined_ee_travel_cm'][i]:.2f} |"
                         + "".join(f" {t[prefix + 'frame_mae'][i]:.2f} | {t[prefix + 'candidate_regret'][i]:.3f} | "
                                   f"{t[prefix + 'regret_over_spread'][i]:.2f} | "
                                   f"{t[prefix + 'same_pick_clear'][i]:.2f} |" for prefix in controls))
        if "ci95" in t:
            last, fewest = report["horizon"] - 1, t["ci95_min_episodes"]
            caveat = f" (only {fewest} episodes in a task's greedy or T=1 half: too narrow)" if fewest < 5 else ""
            lines += ["", f"95% bootstrap intervals over start episodes at l={report['horizon']}{caveat}: "
                      + "; ".join(f"{key} [{v[last][0]:.2f}, {v[last][1]:.2f}]" for key, v in t["ci95"].items())]
        if "closed_loop" in t:
            c = t["closed_loop"]
            lines += ["", f"closed loop: {c['episodes']} episodes, real success {c['real_success']:.2f}, imagined "
                          f"(replayed) {c['imagined_success']:.2f}, agreement {c['success_agreement']:.2f}, "
                          f"final-reward r = {c['reward_pearson_r']:.2f}"]
        lines.append("")
    return "\n".join(lines)


def plot_noise_ceiling(report: dict, path: str | Path) -> Path:
    """Plots the same-pick rate at the last step against the frame error there, per plan set.

    A degraded simulator's frame error is the measured mean absolute difference of the frames
    its follow-up policy read and the rendered ones; the world model's, that of its imagined and
    rendered frames. Error bars are the 95% bootstrap intervals.

    Args:
        report: the experiment's report (as ``results.json`` holds it).
        path: the PNG to write (atomically).

    Returns:
        ``path``.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sitcom_gym.atomic import atomic_write_bytes

    pooled, last = report["all"], report["horizon"] - 1

    def points(prefixes: list[str]) -> tuple[list[float], list[float], np.ndarray]:
        errors = [pooled[f"{prefix}frame_mae"][last] for prefix in prefixes]
        picks = [100 * pooled[f"{prefix}same_pick_clear"][last] for prefix in prefixes]
        bounds = np.array([[100 * v for v in pooled["ci95"][f"{prefix}same_pick_clear"][last]] for prefix in prefixes])
        return errors, picks, np.abs(bounds.T - np.array(picks))

    fig, ax = plt.subplots(figsize=(5, 3.4))
    controls = [p for p in pooled["plan_sets"] if p]
    for kind, marker in zip(FRAME_CONTROLS, "o^"):
        of_kind = sorted((p for p in controls if control_kind(p)[0] == kind), key=lambda p: float(control_kind(p)[1]))
        if of_kind:
            x, y, yerr = points(of_kind)
            ax.errorbar(x, y, yerr=yerr, marker=marker, capsize=3,
                        label=f"simulator, follow-ups on {kind} frames")
    x, y, yerr = points([""])
    ax.errorbar(x, y, yerr=yerr, marker="s", color="C3", capsize=3, label="world model")
    ax.axhline(100 * SAME_PICK_TARGET, color="grey", ls="--", lw=1, label="issue 13's target")
    ax.set_xlabel(f"mean absolute frame error at l={report['horizon']} (0-255)")
    ax.set_ylabel("picks EnvSim's candidate (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world-model", default=None, help="checkpoint path, 'base' or 'finetuned' (default: shipped)")
    parser.add_argument("--policy", default="sft")
    parser.add_argument("--tasks", nargs="+", default=["PutSpoonOnTowel", "PutCarrotOnPlate", "StackGreenOnYellow",
                                                       "PutEggplantInBasket"])
    parser.add_argument("--states-per-task", type=int, default=16, help="start states (decisions) per task")
    parser.add_argument("--start-episodes", type=int, default=2,
                        help="episodes per task the start states come from: the first half (rounded up) greedy, "
                             "the rest at T=1")
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--temperature", type=float, default=1.0, help="first-action temperature")
    parser.add_argument("--clear", type=float, default=0.05, help="EnvSim spread above which a decision is clear")
    parser.add_argument("--closed-loop-seeds", type=int, default=8, help="closed-loop episodes per task")
    parser.add_argument("--first-seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noisy-sim", type=float, nargs="*", default=[], metavar="SIGMA",
                        help="pixel-noise sigmas (0-255) of noisy-simulator controls: EnvSim plans whose follow-up "
                             "policy reads noisy rendered frames, scored against the clean EnvSim plan")
    parser.add_argument("--blurred-sim", type=float, nargs="*", default=[], metavar="SIGMA",
                        help="blur sigmas (pixels) of blurred-simulator controls, as --noisy-sim")
    parser.add_argument("--gained-sim", type=float, nargs="*", default=[], metavar="GAIN",
                        help="translation gains of gained-simulator controls: EnvSim plans whose follow-up "
                             "translations are scaled by GAIN, scored against the plain EnvSim plan")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=None, help="write results.json, results.md (and, with controls, "
                                                    "noise_ceiling.png) here")
    args = parser.parse_args(argv)
    bad = [sigma for sigma in args.noisy_sim if not 0 <= sigma <= 255]
    if bad:
        raise ValueError(f"--noisy-sim {bad[0]:g} is not a pixel-noise sigma in 0-255.")
    bad = [sigma for sigma in args.blurred_sim if not 0 < sigma <= 64]
    if bad:
        raise ValueError(f"--blurred-sim {bad[0]:g} is not a blur sigma in (0, 64] pixels.")
    bad = [gain for gain in args.gained_sim if not 0 < gain <= 4]
    if bad:
        raise ValueError(f"--gained-sim {bad[0]:g} is not a translation gain in (0, 4].")
    for flag, sigmas in (("--noisy-sim", args.noisy_sim), ("--blurred-sim", args.blurred_sim),
                         ("--gained-sim", args.gained_sim)):
        labels = [f"{sigma:g}" for sigma in sigmas]
        repeated = [label for i, label in enumerate(labels) if label in labels[:i]]
        if repeated:
            raise ValueError(f"{flag} {repeated[0]} is given twice.")
    if not 1 <= args.start_episodes <= 50:
        raise ValueError(f"--start-episodes {args.start_episodes} must be 1-50: a task's seeds from +50 on are the "
                         f"closed loop's.")
    last_seed = args.first_seed + 100 * (len(args.tasks) - 1) + 50 + args.closed_loop_seeds
    if not (VALIDATION_SEED_START <= args.first_seed and last_seed < EVALUATION_SEED_START):
        raise ValueError(f"--first-seed {args.first_seed} must keep every episode in the validation range "
                         f"{VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1}.")
    if min(args.states_per_task, args.num_candidates, args.horizon) < 1 or args.closed_loop_seeds < 0:
        raise ValueError("--states-per-task, --num-candidates and --horizon must be >= 1, "
                         "--closed-loop-seeds >= 0.")
    report = run(args)
    text = to_markdown(report)
    print(text)
    if args.out:
        from sitcom_gym.atomic import atomic_write_text

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "results.json", json.dumps(report, indent=1))
        atomic_write_text(out / "results.md", text)
        if args.noisy_sim or args.blurred_sim:
            plot_noise_ceiling(report, out / "noise_ceiling.png")
    return report


if __name__ == "__main__":
    main()
