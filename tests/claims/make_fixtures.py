"""Writes the claim tests' stored fixtures under ``tests/claims/fixtures/`` from validation seeds.

    .venv/bin/python tests/claims/make_fixtures.py             # both files
    .venv/bin/python tests/claims/make_fixtures.py --only world_model

* ``world_model_heldout.npz``: held-out world-model transitions. Episodes recorded from reset on
  validation seeds (no world model trained on them), as Table 2's held-out data mixes them: the
  scripted expert with action noise 0.15 (the ``wm_expert_noisy`` collection's) and the shipped
  SFT VLA sampled at T=1 and greedy, on each of the four tasks, the first ``STEPS`` control steps of
  each: frames (64x64), proprio states and actions.
* ``ranker_candidate_sets.npz``: SITCOM decisions (n=5, l=10, T=1) of the shipped SFT VLA, as the
  reward sees them (start observation, the candidates' actions, final frames and every step's
  proprio state) with the oracle's score of each candidate: ``rendered``, rolled out in simulator
  copies and scored by the task reward (SITCOM-EnvSim), and ``imagined``, rolled out in the shipped
  world model and scored by oracle replay (SITCOM-World-Model). Only clear decisions (the oracle's
  best and worst differ by more than ``CLEAR_GAP``) are kept, ``DECISIONS_PER_TASK`` per task and
  kind, the first ones of consecutive episodes from the kind's first seed.

Deterministic: every episode, sample and planner is seeded, with one torch thread. Rerun it only
when the shipped checkpoints are replaced on purpose (and rerun the claim tests).
"""

from __future__ import annotations

import argparse

import numpy as np
# run as a script, so its folder is on the path
from claim_support import (CLEAR_GAP, PLAN, RANKER_FIRST_SEED, RANKER_FIXTURE, WORLD_MODEL_FIRST_SEED,
                           WORLD_MODEL_FIXTURE)

TASKS = ("PutCarrotOnPlate", "PutSpoonOnTowel", "StackGreenOnYellow", "PutEggplantInBasket")
STEPS = 48  # control steps recorded per world-model episode
EXPERT_NOISE = 0.15
DECISIONS_PER_TASK = 15  # clear decisions per task and kind in the ranker fixture
MAX_EPISODES = 40  # per task and kind, before giving up on DECISIONS_PER_TASK


def _check_validation(seed: int) -> int:
    from sitcom_gym.catalog import seed_split

    if seed_split(seed) != "validation":
        raise ValueError(f"The claim fixtures use validation seeds (90000-99999) only, got {seed}.")
    return seed


def record_episode(task: str, driver: str, seed: int) -> dict:
    """The first ``STEPS`` steps of one episode from reset: frames, states and actions."""
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.envs.expert import ScriptedExpert
    from sitcom_gym.policies.factory import make_policy
    from sitcom_gym.policies.protocol import stack_observations

    env = gym.make(sitcom_gym.widowx_id(task), image_size=64)
    obs, _ = env.reset(seed=_check_validation(seed))
    if driver == "expert":
        expert = ScriptedExpert(env, noise=EXPERT_NOISE, seed=seed)
        act = expert.act
    else:
        policy = make_policy("sft-imagination", env, seed=seed)  # the SFT VLA these fixtures were made with
        policy.reset()
        temperature = {"sft_t1": 1.0, "sft_greedy": 0.0}[driver]
        act = (lambda o: policy.sample(stack_observations([o]), temperature=temperature)[0])
    images, states, actions = [obs["image"]], [obs["state"]], []
    for _ in range(STEPS):
        action = np.asarray(act(obs), np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        images.append(obs["image"])
        states.append(obs["state"])
        actions.append(action)
        if terminated or truncated:
            break
    env.close()
    return {"images": np.stack(images).astype(np.uint8), "states": np.stack(states).astype(np.float32),
            "actions": np.stack(actions).astype(np.float32), "name": f"{task}/{driver}/seed_{seed}"}


def world_model_fixture() -> dict:
    episodes = []
    seed = WORLD_MODEL_FIRST_SEED
    for task in TASKS:
        for driver in ("expert", "sft_t1", "sft_greedy"):
            episodes.append(record_episode(task, driver, seed))
            seed += 1
            print(f"  {episodes[-1]['name']}: {len(episodes[-1]['actions'])} steps", flush=True)
    return {"images": np.concatenate([e["images"] for e in episodes]),
            "states": np.concatenate([e["states"] for e in episodes]),
            "actions": np.concatenate([e["actions"] for e in episodes]),
            "steps": np.array([len(e["actions"]) for e in episodes], np.int64),
            "names": np.array([e["name"] for e in episodes])}


def _decision_row(rollouts, scores) -> dict:
    obs, final = rollouts.initial_obs, rollouts.final_obs
    return {"instruction": str(obs["instruction"]), "initial_image": np.asarray(obs["image"], np.uint8),
            "initial_state": np.asarray(obs["state"], np.float32),
            "actions": np.asarray(rollouts.actions, np.float32),
            "final_images": np.asarray(final["image"], np.uint8),
            "final_states": np.asarray(final["state"], np.float32),
            "states": np.asarray(rollouts.states, np.float32), "oracle": scores}


def candidate_sets(kind: str) -> list[dict]:
    """``DECISIONS_PER_TASK`` clear decisions per task of SITCOM episodes on ``kind``'s backend."""
    import gymnasium as gym

    from sitcom_gym.catalog import SITCOM_TASKS  # importing the package registers the SITCOM ids
    from sitcom_gym.planning.rewards import RecordingReward

    names = {suffix: name for name, suffix in SITCOM_TASKS.items()}
    planner, reward = {"rendered": ("envsim", "task"), "imagined": ("world_model", "oracle")}[kind]
    rows, seed = [], RANKER_FIRST_SEED[kind]
    for task in TASKS:
        recorder = RecordingReward(reward)  # keeps the rollouts of the decision it last scored
        env = gym.make(f"SITCOM-{names[task]}-v0", planner=planner, reward=recorder, **PLAN)
        kept, episodes = [], 0
        while len(kept) < DECISIONS_PER_TASK and episodes < MAX_EPISODES:
            env.reset(seed=_check_validation(seed))
            done = False
            while not done and len(kept) < DECISIONS_PER_TASK:
                _, _, terminated, truncated, info = env.step(None)  # one decision (the whole plan executed)
                done = terminated or truncated
                scores = np.asarray(info["sitcom"]["candidate_scores"], np.float64)
                if scores.max() - scores.min() > CLEAR_GAP:
                    kept.append({"task": task, **_decision_row(recorder.last, scores)})
            seed += 1
            episodes += 1
        env.close()
        if len(kept) < DECISIONS_PER_TASK:
            raise RuntimeError(f"{kind} {task}: {len(kept)} clear decisions in {episodes} episodes.")
        print(f"  {kind} {task}: {len(kept)} clear decisions from {episodes} episodes", flush=True)
        rows += kept
    return rows


def ranker_fixture() -> dict:
    arrays = {}
    for kind in ("rendered", "imagined"):
        rows = candidate_sets(kind)
        for field in rows[0]:
            arrays[f"{kind}/{field}"] = np.stack([np.asarray(r[field]) for r in rows])
    return arrays


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("world_model", "ranker"), default=None)
    args = parser.parse_args(argv)

    import torch

    from sitcom_gym.atomic import atomic_save_npz

    torch.set_num_threads(1)
    for name, path, make in (("world_model", WORLD_MODEL_FIXTURE, world_model_fixture),
                             ("ranker", RANKER_FIXTURE, ranker_fixture)):
        if args.only not in (None, name):
            continue
        print(f"{name}:", flush=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_save_npz(path, make())
        print(f"{path}: {path.stat().st_size / 2**20:.2f} MiB", flush=True)


if __name__ == "__main__":
    main()
