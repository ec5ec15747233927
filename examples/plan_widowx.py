"""SITCOM around the shipped compact VLA on a WidowX task.

``gym.make("SITCOM-<Task>-v0")`` is the WidowX task wrapped in :class:`sitcom_gym.SITCOM` with
the shipped SFT policy proposing the candidates. Every ``step(None)`` plans (n candidates, each
rolled out ``horizon`` steps in a simulator copy or in the world model) and executes the best
plan in the real env::

    python examples/plan_widowx.py                          # EnvSim, put carrot on plate
    python examples/plan_widowx.py --planner world_model    # imagine in the learned world model
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import sitcom_gym  # noqa: F401  (registers the ids)


def run_episode(env_id: str = "SITCOM-PutCarrot-v0", planner: str = "envsim", num_candidates: int = 5,
                horizon: int = 10, seed: int = 90_000, max_decisions: int | None = None) -> dict:
    """Plays one planned episode and returns its outcome.

    Args:
        env_id: a ``SITCOM-*`` id (``SITCOM-PutCarrot-v0``, ``SITCOM-PutSpoon-v0``, ...).
        planner: ``"envsim"`` (simulator snapshots) or ``"world_model"`` (the learned dynamics model).
        num_candidates: n, candidates per decision.
        horizon: l, rollout length of each candidate.
        seed: reset seed (90000-99999 are validation seeds; 100000+ are kept for reported tables).
        max_decisions: stop after this many planning decisions (``None``: play the whole episode).

    Returns:
        ``{"success", "decisions", "real_steps", "return"}``.
    """
    env = gym.make(env_id, planner=planner, num_candidates=num_candidates, horizon=horizon)
    obs, info = env.reset(seed=seed)
    decisions = real_steps = 0
    total = 0.0
    done = False
    while not done and (max_decisions is None or decisions < max_decisions):
        obs, reward, terminated, truncated, info = env.step(None)  # plan, then execute the best plan
        plan = info["sitcom"]
        print(f"decision {decisions}: scores {plan['candidate_scores'].round(2)}, chose {plan['chosen_index']}, "
              f"executed {len(plan['executed_actions'])} actions")
        decisions += 1
        real_steps += len(plan["executed_actions"])
        total += reward
        done = terminated or truncated
    env.close()
    return {"success": bool(info["is_success"]), "decisions": decisions, "real_steps": real_steps,
            "return": float(total)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="SITCOM-PutCarrot-v0")
    parser.add_argument("--planner", default="envsim", choices=("envsim", "world_model"))
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--seed", type=int, default=90_000)
    parser.add_argument("--max-decisions", type=int, default=None)
    args = parser.parse_args(argv)
    outcome = run_episode(args.env_id, args.planner, args.num_candidates, args.horizon, args.seed, args.max_decisions)
    print(outcome)
    return outcome


if __name__ == "__main__":
    main()
