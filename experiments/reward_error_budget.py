"""Where simulator-free scoring loses agreement with the oracle, quantity by quantity.

    python -m experiments.reward_agreement --first-seed 62000 --save-decisions outputs/decisions_dev62000.npz
    python -m experiments.reward_error_budget outputs/decisions_dev62000.npz

Reads the decisions of an ``experiments.reward_agreement --save-decisions`` file (with the simulator's
truth of every final state: for imagined plans, of their replay) and scores them with the task
reward's formula (:func:`~sitcom_gym.planning.perceived.task_terms`) on the perceived state
(:func:`~sitcom_gym.planning.perceived.perceived_state`), then with one perceived quantity
replaced by the truth, and with every quantity true but one. The quantities: the end
effector (the proprio state; on imagined frames the world model's prediction), the source
and target positions, the grasp and the on-target flags. A true grasp flag also decides where
the formula puts the source (in the fingers or at rest) and its consecutive-grasp flag (the
last five commands closed, as perceived), so "all true" can stay below 100%.
Prints agreement on clear decisions and gap closed, per frame kind, for four perceptions: the
source's start-frame estimate at rest (the default), the source tracked along the plan
(``tracked``), a resting source pooled over the decision's frames (``pooled``), and the pooled
source with the grasp told by the ranker's grasp head (``reward="learned"``, ``--ranker``); then
how often each perception's grasp flag is right and how far its source position is from the truth.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

QUANTITIES = ("ee", "source", "target", "grasped", "on_target")
TRUTH_OF = {"ee": "ee_pos", "source": "source_pos", "target": "target_pos", "grasped": "is_grasped",
            "on_target": "is_success"}


def substituted(state, truth: dict, quantities) -> object:
    """``state`` with the given quantities replaced by the simulator's truth."""
    return dataclasses.replace(state, **{q: np.asarray(truth[TRUTH_OF[q]]) for q in quantities})


PERCEPTIONS = {"start and final frame": {}, "tracked along the plan": {"tracked": True},
               "pooled over the frames": {"pooled": True},
               "pooled, the ranker's grasp head": {"pooled": True, "grasp_head": True}}


def perceive_decision(rollouts, locator, perception: dict, ranker=None):
    """A decision as one perception sees it: its
    :class:`~sitcom_gym.planning.perceived.Perception`, the keyword arguments of
    :func:`~sitcom_gym.planning.perceived.perceived_state` and the perceived grasp flag to use
    (``None``: the formula's rule; with ``grasp_head`` in ``perception``, the ranker's grasp head
    as ``reward="learned"`` reads it, on the ranker's own object head).

    Raises:
        ValueError: ``grasp_head`` without a ranker.
    """
    from sitcom_gym.planning.perceived import perceive

    options = dict(perception)
    if not options.pop("grasp_head", False):
        return perceive(rollouts, locator), options, None
    if ranker is None:
        raise ValueError("The grasp-head perception needs a ranker (RankerReward) with a grasp head.")
    p, features = ranker.perceive(rollouts)
    return p, options, ranker.grasp_flags(features)


def perception_errors(decisions: dict, locator, kind: str, perception: dict, ranker=None) -> dict[str, float]:
    """How the perceived state compares with the truth over every candidate of one frame kind:
    ``grasp_accuracy`` (the grasp flag), ``source_error_cm`` (median distance of the formula's
    source position) and ``source_error_at_rest_cm`` (the same over candidates that hold nothing)."""
    from sitcom_gym.planning.perceived import perceived_state

    same, error, at_rest = [], [], []
    for task_rows in decisions.values():
        for _, rollouts, truth in task_rows.get(kind, []):
            p, options, grasped = perceive_decision(rollouts, locator, perception, ranker)
            state = perceived_state(p, grasped=grasped, **options)
            same.append(state.grasped == np.asarray(truth["is_grasped"], bool))
            distance = np.linalg.norm(state.source - truth["source_pos"], axis=1) * 100
            error.append(distance)
            at_rest.append(distance[~np.asarray(truth["is_grasped"], bool)])
    return {"grasp_accuracy": float(np.mean(np.concatenate(same))),
            "source_error_cm": float(np.median(np.concatenate(error))),
            "source_error_at_rest_cm": float(np.median(np.concatenate(at_rest)))}


def budget(decisions: dict, locator, kind: str, perception: dict, clear_gap: float, ranker=None) -> dict[str, dict]:
    """Row name -> agreement metrics of the formula over every decision of one frame kind
    (``perception`` and ``ranker``: as in :func:`perceive_decision`)."""
    from sitcom_gym.planning.perceived import formula_score, perceived_state
    from sitcom_gym.planning.reward_ranker import agreement_metrics

    rows = {"perceived": ()}
    rows.update({f"true {q}": (q,) for q in QUANTITIES})
    rows.update({f"all true but {q}": tuple(x for x in QUANTITIES if x != q) for q in QUANTITIES})
    rows["all true"] = QUANTITIES
    oracle, scores = [], {name: [] for name in rows}
    for task_rows in decisions.values():
        for o, rollouts, truth in task_rows.get(kind, []):
            oracle.append(o)
            p, options, perceived_grasp = perceive_decision(rollouts, locator, perception, ranker)
            for name, quantities in rows.items():
                # a true grasp flag also moves the source into the fingers and sets "held" and "on target"
                grasped = np.asarray(truth["is_grasped"], bool) if "grasped" in quantities else perceived_grasp
                state = perceived_state(p, grasped=grasped, **options)
                scores[name].append(formula_score(p.spec, substituted(state, truth, [q for q in quantities
                                                                                    if q != "grasped"])))
    return {name: agreement_metrics(oracle, s, clear_gap) for name, s in scores.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("decisions", help="an experiments.reward_agreement --save-decisions file")
    parser.add_argument("--locator", default="sft", help="VLA whose object head perceives the objects")
    parser.add_argument("--ranker", default=None, help="ranker checkpoint whose grasp head (and object head) "
                                                        "make the fourth perception (default: the shipped one, "
                                                        "reward=\"learned\")")
    parser.add_argument("--clear-gap", type=float, default=0.05)
    args = parser.parse_args(argv)

    from experiments.reward_agreement import load_decisions
    from sitcom_gym.planning.perceived import ObjectLocator
    from sitcom_gym.planning.reward_ranker import RankerReward
    from sitcom_gym.trainers.common import progress

    decisions = load_decisions(args.decisions)
    locator = ObjectLocator.from_policy(args.locator)
    ranker = RankerReward(args.ranker, scoring="mlp")  # only its heads are read here
    kinds = sorted({kind for rows in decisions.values() for kind in rows}, reverse=True)  # rendered, imagined
    bar = progress(total=2 * len(kinds) * len(PERCEPTIONS), desc="error budget")  # two passes of every perception
    results = {}
    print(f"The task reward's formula on perceived vs true quantities, decisions of {args.decisions}, "
          f"clear gap {args.clear_gap}\n")
    print("| frames | perception | scored with | clear | same choice on clear | gap closed |")
    print("|---|---|---|---:|---:|---:|")
    for kind in kinds:
        for perception, options in PERCEPTIONS.items():
            for name, m in budget(decisions, locator, kind, options, args.clear_gap, ranker).items():
                results[(kind, perception, name)] = m
                print(f"| {kind} | {perception} | {name} | {m['clear']} | {m['clear_agreement']:.1%} "
                      f"| {m['gap_closed']:.2f} |")
            bar.update(1)
    print("\nThe perceived state against the truth, over every candidate\n")
    print("| frames | perception | grasp flag right | source error, median cm | the same, holding nothing |")
    print("|---|---|---:|---:|---:|")
    for kind in kinds:
        for perception, options in PERCEPTIONS.items():
            e = results[(kind, perception, "errors")] = perception_errors(decisions, locator, kind, options, ranker)
            print(f"| {kind} | {perception} | {e['grasp_accuracy']:.1%} | {e['source_error_cm']:.2f} "
                  f"| {e['source_error_at_rest_cm']:.2f} |")
            bar.update(1)
    bar.close()
    return results


if __name__ == "__main__":
    main()
