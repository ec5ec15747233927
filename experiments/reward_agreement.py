"""How often simulator-free rewards pick the same candidate as the oracle (simulator) reward.

    python -m experiments.reward_agreement                       # validation seeds, shipped models
    python -m experiments.reward_agreement --world-model outputs/runs/dynamics/dynamics.pt
    python -m experiments.reward_agreement --min-clear 5 --max-episodes 1 --no-world-model   # quick look
    python -m experiments.reward_agreement --from-saved outputs/agreement_val.npz    # a --save file's table again
    python -m experiments.reward_agreement --save-decisions outputs/decisions_val.npz   # keep the decisions too
    python -m experiments.reward_agreement --from-decisions outputs/decisions_val.npz --scorers learned:PATH

Fresh decisions of the shipped policy on validation seeds (``--first-seed``, default
90000; the rewards train on seeds < 90000). At every SITCOM decision the policy samples
``n`` first actions, each rolled out ``horizon`` steps:

* rendered: EnvSim rollouts; the oracle is the task reward of each real final state;
* imagined: world-model rollouts from the same state and first actions; the oracle
  replays each imagined plan in the simulator.

Every scorer sees only what a reward gets on a robot (the start observation, the plan's
actions, the final frames and proprio states, never the simulator):

* ``learned``: the shipped ranker (``reward="learned"``, ``--ranker``): the task reward's
  formula with its grasp head's flag; ``learned-mlp``: the same ranker's own score;
  ``learned:PATH`` and ``learned-mlp:PATH`` add the ranker checkpoint at PATH as a scorer of
  its own, to compare two rankers on the same decisions;
* ``perceived``: the task reward's formula on the SFT VLA's object estimates;
  ``perceived-pooled`` reads a resting source from every frame of the decision;
* ``frame``: the earlier frame + instruction CNN (``--frame-model``).

Agreement = the scorer's pick is one of the oracle's best (ties count). Most decisions
are near-ties, so the rates are given on "clear" decisions (oracle spread >
``--clear-gap``), with the fraction of the oracle's best-minus-worst gap the pick closes
(random: ~0.5), how often the pick is within ``--clear-gap`` of the oracle's best (a near-tie
with it), the agreement on the "decisive" clear decisions (the oracle's best leads its
runner-up by more than ``--clear-gap``) and the mean Spearman correlation over all decisions. Episodes run until
every task has ``--min-clear`` clear decisions on both kinds of frames (at most
``--max-episodes``); each executes EnvSim's oracle-best plan. Cost: milliseconds per
decision of each scorer, against the world model's imagination time of the same decisions.

``--save-decisions`` keeps every decision as a reward sees it (start observation, actions, final
frames, every step's proprio state) with its oracle scores and, for diagnostics only, the
simulator's truth of each final state (end effector, source and target positions, grasp,
success; for imagined plans, of their replay). ``--from-decisions`` scores such a file's
decisions with ``--scorers``, so scorers compare on the same decisions without running episodes.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import numpy as np

from sitcom_gym.catalog import EVALUATION_SEED_START, TASK_MODULES, VALIDATION_SEED_START

ALL_TASKS = ",".join(TASK_MODULES)


def robot_view(rollouts):
    """The rollouts as a reward sees them without a simulator: the start observation, the plan's
    actions, the final frames and every step's proprio state (no real_env, no final_infos)."""
    from sitcom_gym.planning.base import Rollouts

    obs, final = rollouts.initial_obs, rollouts.final_obs
    n = rollouts.num_candidates
    return Rollouts(initial_obs=obs, actions=rollouts.actions, states=rollouts.states, final_obs={
        "image": np.asarray(final["image"]), "state": np.asarray(final["state"], np.float32),
        "instruction": [obs["instruction"]] * n})


def build_scorers(names, ranker, frame_model):
    from sitcom_gym.planning.perceived import PerceivedReward
    from sitcom_gym.planning.reward_ranker import RankerReward
    from sitcom_gym.planning.rewards import LearnedReward

    make = {"learned": lambda: RankerReward(ranker), "learned-mlp": lambda: RankerReward(ranker, scoring="mlp"),
            "perceived": PerceivedReward, "perceived-pooled": lambda: PerceivedReward(pooled=True),
            "frame": lambda: LearnedReward(frame_model)}
    def ranker_at(name):  # learned:PATH or learned-mlp:PATH
        kind, path = name.split(":", 1)
        return RankerReward(path, scoring="mlp" if kind == "learned-mlp" else "formula")

    unknown = [n for n in names if n not in make and n.split(":", 1)[0] not in ("learned", "learned-mlp")]
    if unknown:
        raise SystemExit(f"Unknown scorer(s) {unknown}; choose from {sorted(make)}, learned:PATH or "
                         f"learned-mlp:PATH.")
    return {name: ranker_at(name) if ":" in name else make[name]() for name in names}


def agreement_table(records: dict, clear_gap: float) -> dict:
    """Prints the agreement table of ``records[task][kind]`` = list of ``(oracle scores, {scorer: scores})``
    per task and pooled; returns ``{(kind, task, scorer): metrics}``."""
    from sitcom_gym.planning.reward_ranker import agreement_metrics

    kinds = list(next(iter(records.values())))
    scorers = list(next(r for t in records for k in kinds for r in records[t][k])[1])
    print("| frames | task | scorer | decisions | clear | same choice on clear | chance on clear "
          f"| gap closed on clear | within {clear_gap} of the best on clear | decisive "
          f"(best leads the runner-up by > {clear_gap}) | same choice on decisive | mean Spearman "
          f"| same choice (all) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    results = {}
    for kind in kinds:
        for task in list(records) + ["all"]:
            rows = [r for t in records for r in records[t][kind]] if task == "all" else records[task][kind]
            for name in scorers:
                m = agreement_metrics([o for o, _ in rows], [s[name] for _, s in rows], clear_gap)
                results[(kind, task, name)] = m
                print(f"| {kind} | {task} | {name} | {m['decisions']} | {m['clear']} | {m['clear_agreement']:.1%} "
                      f"| {m['clear_chance']:.1%} | {m['gap_closed']:.2f} | {m['clear_near_best']:.1%} "
                      f"| {m['decisive']} | {m['decisive_agreement']:.1%} | {m['spearman']:.2f} "
                      f"| {m['agreement']:.1%} |")
    return results


def save_records(path, records: dict) -> None:
    """Writes every decision's oracle and scorer scores to ``path`` (.npz, atomically): keys
    ``task/kind/oracle`` and ``task/kind/scorer``, one row per decision."""
    from sitcom_gym.atomic import atomic_save_npz

    arrays = {}
    for task, kinds in records.items():
        for kind, rows in kinds.items():
            arrays[f"{task}/{kind}/oracle"] = np.array([o for o, _ in rows])
            for name in (rows[0][1] if rows else {}):
                arrays[f"{task}/{kind}/{name}"] = np.array([s[name] for _, s in rows])
    atomic_save_npz(path, arrays)


def load_records(path) -> dict:
    """The ``records`` of a :func:`save_records` file (scorer names may contain ``/``, as ``learned:PATH``)."""
    records: dict = {}
    with np.load(path) as data:
        oracles = [k for k in data.files if k.endswith("/oracle")]
        for key in oracles:
            task, kind = key.split("/")[:2]
            prefix = f"{task}/{kind}/"
            names = [k[len(prefix):] for k in data.files if k.startswith(prefix) and k != key]
            records.setdefault(task, {})[kind] = [
                (data[key][i], {name: data[prefix + name][i] for name in names}) for i in range(len(data[key]))]
    if not records:
        raise ValueError(f"{path} holds no decisions (no 'task/kind/oracle' arrays).")
    return records


def score_all(scorers: dict, rollouts, seconds: dict) -> dict:
    """``{scorer: (n,) scores}`` of one decision; appends each scorer's time to ``seconds[scorer]``."""
    scores = {}
    for name, scorer in scorers.items():
        t0 = time.perf_counter()
        scores[name] = np.asarray(scorer.score(rollouts), np.float64)
        seconds[name].append(time.perf_counter() - t0)
    return scores


def bar_over(bar, rows):
    """Yields ``rows``, advancing the progress ``bar`` by one each."""
    for row in rows:
        yield row
        bar.update(1)


def print_costs(seconds: dict) -> None:
    """Each scorer's time per decision: the median and the 90th percentile, in ms."""
    print("\n| scorer | ms per decision (median) | ms (90th percentile) |")
    print("|---|---|---|")
    for name, ts in seconds.items():
        print(f"| {name} | {1000 * np.median(ts):.1f} | {1000 * np.percentile(ts, 90):.1f} |")


# A saved decision's arrays and where each lives in its Rollouts: (attribute, observation key or None).
DECISION_FIELDS = {"instruction": ("initial_obs", "instruction"), "initial_image": ("initial_obs", "image"),
                   "initial_state": ("initial_obs", "state"), "actions": ("actions", None),
                   "final_images": ("final_obs", "image"), "final_states": ("final_obs", "state"),
                   "states": ("states", None)}
TRUTH_FIELDS = ("ee_pos", "source_pos", "target_pos", "is_grasped", "is_success")


def replaying_oracle():
    """The oracle reward of imagined plans, keeping its last rollouts and replayed infos (``last``,
    ``last_infos``): the truth of each imagined plan without a second replay."""
    from sitcom_gym.planning.rewards import OracleReward, task_reward_of

    class ReplayingOracle(OracleReward):
        def score(self, rollouts):
            self.last, self.last_infos = rollouts, self.replay(rollouts)
            return np.array([task_reward_of(info) for info in self.last_infos])

    return ReplayingOracle()


def truth_of(infos: list[dict]) -> dict:
    """The simulator's truth of each candidate's final state (diagnostics only; no scorer reads it)."""
    return {f: np.array([info[f] for info in infos]) for f in TRUTH_FIELDS}


def save_decisions(path, decisions: dict) -> None:
    """Writes ``decisions[task][kind]`` = list of ``(oracle scores, robot_view rollouts, truth)`` to ``path``
    (.npz, atomically): keys ``task/kind/FIELD``, one row per decision, so scorers can be compared
    on the same decisions later (``--from-decisions``) without running episodes."""
    from sitcom_gym.atomic import atomic_save_npz

    arrays = {}
    for task, kinds in decisions.items():
        for kind, rows in kinds.items():
            if not rows:
                continue
            values = {"oracle": [o for o, _, _ in rows]}
            for field, (attribute, key) in DECISION_FIELDS.items():
                values[field] = [getattr(r, attribute) if key is None else getattr(r, attribute)[key]
                                 for _, r, _ in rows]
            values.update({f"truth_{f}": [t[f] for _, _, t in rows] for f in TRUTH_FIELDS})
            for field, value in values.items():
                arrays[f"{task}/{kind}/{field}"] = np.stack([np.asarray(v) for v in value])
    atomic_save_npz(path, arrays)


def load_decisions(path) -> dict:
    """The decisions of a :func:`save_decisions` file: ``[task][kind]`` = list of ``(oracle, rollouts, truth)``."""
    from sitcom_gym.planning.base import Rollouts

    decisions: dict = {}
    with np.load(path) as data:
        for key in [k for k in data.files if k.endswith("/oracle")]:
            task, kind = key.split("/")[:2]
            fields = ("oracle", *DECISION_FIELDS, *(f"truth_{f}" for f in TRUTH_FIELDS))
            missing = [f for f in fields if f"{task}/{kind}/{f}" not in data.files]
            if missing:
                raise ValueError(f"{path} is not a --save-decisions file of this code: {task}/{kind} lacks "
                                 f"{missing}.")
            get = {f: data[f"{task}/{kind}/{f}"] for f in fields}
            rows = []
            for i in range(len(get["oracle"])):
                parts: dict = {"initial_obs": {}, "final_obs": {}}
                for field, (attribute, key) in DECISION_FIELDS.items():
                    value = str(get[field][i]) if field == "instruction" else get[field][i]
                    if key is None:
                        parts[attribute] = value
                    else:
                        parts[attribute][key] = value
                rows.append((get["oracle"][i], robot_view(Rollouts(**parts)),
                             {f: get[f"truth_{f}"][i] for f in TRUTH_FIELDS}))
            decisions.setdefault(task, {})[kind] = rows
    if not decisions:
        raise ValueError(f"{path} holds no decisions (no 'task/kind/oracle' arrays).")
    return decisions


def load_candidate_sets(paths) -> dict:
    """The candidate sets of ``trainers/reward_candidates.py`` files as decisions:
    ``[task][kind]`` = list of ``(oracle, rollouts, None)`` (no simulator truth), both frame kinds.

    Raises:
        FileNotFoundError: a file is missing. ValueError: a file without imagined candidates or
            state trajectories (the trainer's :func:`load_candidate_files` names what it lacks).
    """
    import sys

    from sitcom_gym.planning.perceived import task_spec
    from sitcom_gym.trainers.reward_ranker import decision_rollouts, load_candidate_files

    data, _ = load_candidate_files(paths, sys.maxsize, ("rendered", "imagined"), trajectories=True)
    decisions: dict = {}
    for i, instruction in enumerate(data["instructions"]):
        for kind, oracle in (("rendered", data["rewards"][i]), ("imagined", data["wm_rewards"][i])):
            decisions.setdefault(task_spec(str(instruction)).name, {}).setdefault(kind, []).append(
                (np.asarray(oracle, np.float64), robot_view(decision_rollouts(data, i, kind)), None))
    return decisions


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="sft")
    parser.add_argument("--tasks", default=ALL_TASKS)
    parser.add_argument("--scorers", default="learned,perceived,frame")
    parser.add_argument("--ranker", default=None, help="ranker checkpoint (default: the shipped one)")
    parser.add_argument("--frame-model", default=None, help="frame reward-model checkpoint (default: shipped)")
    parser.add_argument("--world-model", default="finetuned", help="world model name or checkpoint path")
    parser.add_argument("--no-world-model", action="store_true")
    parser.add_argument("--min-clear", type=int, default=30, help="clear decisions per task and frame kind")
    parser.add_argument("--max-episodes", type=int, default=30, help="episodes per task at most")
    parser.add_argument("--episodes", type=int, default=None,
                        help="exactly this many episodes per task (instead of --min-clear / --max-episodes)")
    parser.add_argument("--decisions", type=int, default=0, help="planning decisions per episode at most (0: all)")
    parser.add_argument("--num-candidates", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--first-seed", type=int, default=VALIDATION_SEED_START)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--clear-gap", type=float, default=0.05,
                        help="oracle best-minus-worst reward above which a decision counts as clear")
    parser.add_argument("--save", default=None, help="write every decision's scores to this .npz")
    parser.add_argument("--from-saved", default=None,
                        help="print the agreement table of a --save file (no episodes run, no timings)")
    parser.add_argument("--save-decisions", default=None,
                        help="write every decision as a reward sees it (frames, states, actions, oracle) to this .npz")
    parser.add_argument("--from-decisions", default=None,
                        help="score the decisions of a --save-decisions file with --scorers (no episodes run)")
    parser.add_argument("--from-candidates", default=None,
                        help="score the candidate sets of trainers/reward_candidates.py files (comma-separated) "
                             "with --scorers: decisions on training seeds, fresh only to a reward not trained on them")
    args = parser.parse_args(argv)
    given = [flag for flag, value in (("--from-saved", args.from_saved), ("--from-decisions", args.from_decisions),
                                      ("--from-candidates", args.from_candidates)) if value]
    if len(given) > 1:
        parser.error(f"choose one of {given}")
    if args.from_saved:
        records = load_records(args.from_saved)
        print(f"Scorers vs oracle, decisions of {args.from_saved}, clear gap {args.clear_gap}\n")
        return agreement_table(records, args.clear_gap)
    if args.from_decisions or args.from_candidates:
        scorers = build_scorers(args.scorers.split(","), args.ranker, args.frame_model)
        seconds = {name: [] for name in scorers}
        source = args.from_decisions or args.from_candidates
        decisions = (load_decisions(source) if args.from_decisions else load_candidate_sets(source.split(",")))
        from sitcom_gym.trainers.common import progress

        bar = progress(total=sum(len(rows) for kinds in decisions.values() for rows in kinds.values()),
                       desc="scoring decisions")
        records = {}
        for task, kinds in decisions.items():
            for kind, rows in kinds.items():
                records.setdefault(task, {})[kind] = [(oracle, score_all(scorers, rollouts, seconds))
                                                      for oracle, rollouts, _ in bar_over(bar, rows)]
        bar.close()
        print(f"Scorers vs oracle, decisions of {source}, clear gap {args.clear_gap}\n")
        results = agreement_table(records, args.clear_gap)
        print_costs(seconds)
        if args.save:
            save_records(args.save, records)
        return results
    if args.episodes is not None:
        args.max_episodes, args.min_clear = args.episodes, float("inf")
    if args.first_seed >= EVALUATION_SEED_START:
        print(f"note: seeds >= {EVALUATION_SEED_START} are evaluation seeds; choose nothing on these numbers.")

    import torch

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.base import replicate_observation
    from sitcom_gym.planning.factory import EnvSimPlanner, WorldModelPlanner
    from sitcom_gym.planning.imagined import make_world_model_env
    from sitcom_gym.planning.rewards import RecordingReward
    from sitcom_gym.policies.adapters import load_policy

    torch.set_num_threads(args.threads)
    policy = load_policy(args.policy, seed=0)
    scorers = build_scorers(args.scorers.split(","), args.ranker, args.frame_model)
    envsim = EnvSimPlanner(reward=RecordingReward("task"))
    n, horizon = args.num_candidates, args.horizon
    kinds = ("rendered",) if args.no_world_model else ("rendered", "imagined")
    # records[task][kind] = list of (oracle scores, {scorer: scores}); seconds[scorer] = per-decision times
    records = {t: {k: [] for k in kinds} for t in args.tasks.split(",")}
    seconds = {name: [] for name in scorers}
    imagine_seconds, episodes = [], {}
    decisions_out = {t: {k: [] for k in kinds} for t in records} if args.save_decisions else None
    for task, rows in records.items():
        env = WidowXEnv(task, image_size=64)
        wm_planner = None if args.no_world_model else WorldModelPlanner(
            make_world_model_env(env, args.world_model), reward=replaying_oracle())
        episode = 0
        while episode < args.max_episodes and min(
                sum(o.max() - o.min() > args.clear_gap for o, _ in rows[k]) for k in kinds) < args.min_clear:
            obs, _ = env.reset(seed=args.first_seed + episode)
            policy.reset()
            policy.seed(args.first_seed + episode)
            decisions = env.task.max_episode_steps // horizon
            for _ in range(min(decisions, args.decisions) if args.decisions else decisions):
                first = policy.sample(replicate_observation(obs, n), temperature=args.temperature)
                sim = envsim.plan_first_actions(env, obs, first, policy, horizon, return_rollouts=True)
                views = {"rendered": (sim.scores, robot_view(envsim.reward.last))}
                if wm_planner is not None:
                    # (a world model that reads history starts from the env's robot_feedback(): its last step)
                    wm = wm_planner.plan_first_actions(env, obs, first, policy, horizon, return_rollouts=True)
                    imagine_seconds.append(wm.timings["rollout"])
                    views["imagined"] = (wm.scores, robot_view(wm_planner.reward.last))
                for kind, (oracle, rollouts) in views.items():
                    rows[kind].append((np.asarray(oracle, np.float64), score_all(scorers, rollouts, seconds)))
                if decisions_out is not None:  # with the simulator's truth of every final state
                    truths = {"rendered": envsim.reward.last.final_infos}
                    if wm_planner is not None:
                        truths["imagined"] = wm_planner.reward.last_infos
                    for kind, (oracle, rollouts) in views.items():
                        decisions_out[task][kind].append((np.asarray(oracle, np.float64), rollouts,
                                                          truth_of(truths[kind])))
                for a in sim.actions[sim.best_index]:
                    obs, *_ = env.step(a)
            episode += 1
        episodes[task] = episode
        print(f"  {task}: {episode} episodes, {len(rows['rendered'])} decisions, clear "
              + ", ".join(f"{k} {sum(o.max() - o.min() > args.clear_gap for o, _ in rows[k])}" for k in kinds),
              flush=True)
        env.close()

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    print(f"\nScorers vs oracle: policy {args.policy!r}, n={n}, horizon={horizon}, temperature={args.temperature}, "
          f"seeds from {args.first_seed}, world model {args.world_model!r}, clear gap {args.clear_gap}, "
          f"commit {commit}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}\n")
    results = agreement_table(records, args.clear_gap)
    print_costs(seconds)
    if imagine_seconds:
        print(f"| (world-model imagination of the same decisions) | {1000 * np.median(imagine_seconds):.0f} "
              f"| {1000 * np.percentile(imagine_seconds, 90):.0f} |")
    if args.save:
        save_records(args.save, records)
    if args.save_decisions:
        save_decisions(args.save_decisions, decisions_out)
    return results


if __name__ == "__main__":
    main()
