"""RESULTS' learned-reward claim: the shipped ranker (``reward="learned"``) picks the oracle's candidate
well above chance.

On the stored candidate sets (``fixtures/ranker_candidate_sets.npz``, ``make_fixtures.py``): 60
clear decisions per kind, 15 per task, of SITCOM (n=5, l=10, T=1) with the shipped SFT VLA on
validation seeds (94300+ rendered, 94400+ imagined), the oracle's scores stored with them:
``rendered`` (EnvSim rollouts, task reward) and ``imagined`` (the shipped world model's rollouts,
oracle replay). The learned reward comes from the planning reward factory and sees only what it
sees when planning (start observation, actions, final frames, proprio states).

Agreement: the share of clear decisions on which the reward's pick is one of the oracle's best
(``reward_ranker.agreement_metrics``, RESULTS' definition); chance is about 20% (five candidates).
Margins, set from RESULTS before the fixture was first scored (rendered 85.3% on validation
decisions and 74.2% on held-out ones, imagined 61.9% and 61.2%): at least 50% on rendered and 40%
on imagined decisions, each at least twice the fixture's chance. A scorer at chance clears 40% of
60 decisions about 1% of the time.

Negative controls (each must stay below the margin): a constant scorer, a seeded random scorer, and
the learned reward negated.
"""

import numpy as np
import pytest
from claim_support import CLEAR_GAP, RANKER_FIXTURE, load_candidate_sets

MARGINS = {"rendered": 0.5, "imagined": 0.4}  # clear-decision agreement with the oracle, at least
KINDS = tuple(MARGINS)


@pytest.fixture(scope="module")
def candidate_sets():
    return load_candidate_sets(RANKER_FIXTURE)


@pytest.fixture(scope="module")
def learned_scores(candidate_sets):
    """The shipped learned reward's scores of every stored decision, per kind."""
    from sitcom_gym.planning.rewards import make_reward

    reward = make_reward("learned")
    return {kind: [np.asarray(reward.score(rollouts), np.float64) for _, rollouts in rows]
            for kind, rows in candidate_sets.items()}


def agreement(candidate_sets, kind: str, scores) -> dict:
    from sitcom_gym.planning.reward_ranker import agreement_metrics

    return agreement_metrics([oracle for oracle, _ in candidate_sets[kind]], scores, CLEAR_GAP)


def test_fixture_holds_clear_decisions_of_every_task(candidate_sets):
    from sitcom_gym.catalog import WIDOWX_TASKS

    assert RANKER_FIXTURE.stat().st_size < 3 * 2**20
    with np.load(RANKER_FIXTURE) as data:
        tasks = {kind: data[f"{kind}/task"].tolist() for kind in KINDS}
    for kind in KINDS:
        rows = candidate_sets[kind]
        assert sorted(set(tasks[kind])) == sorted(WIDOWX_TASKS) and len(rows) == len(tasks[kind]) >= 60
        m = agreement(candidate_sets, kind, [np.zeros(len(o)) for o, _ in rows])
        assert m["clear"] == len(rows)  # every stored decision is clear
        assert MARGINS[kind] >= 2 * m["clear_chance"], m  # the margin is well above this fixture's chance


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_learned_reward_picks_the_oracles_candidate_well_above_chance(candidate_sets, learned_scores, kind):
    m = agreement(candidate_sets, kind, learned_scores[kind])
    assert m["clear_agreement"] >= MARGINS[kind], m


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("control", ["constant", "random", "negated learned reward"])
def test_learned_reward_claim_negative_control(candidate_sets, learned_scores, kind, control):
    """A scorer that knows nothing (or the opposite) stays below the margin the learned reward clears."""
    rng = np.random.default_rng(0)
    scores = {"constant": lambda s: np.zeros_like(s), "random": lambda s: rng.normal(size=s.shape),
              "negated learned reward": lambda s: -s}[control]
    m = agreement(candidate_sets, kind, [scores(s) for s in learned_scores[kind]])
    assert m["clear_agreement"] < MARGINS[kind], m
