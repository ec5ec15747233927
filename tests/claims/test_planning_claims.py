"""README's planning gains: SITCOM-EnvSim and SITCOM-World-Model (oracle) around the shipped SFT VLA
succeed more often than the SFT VLA alone ("Planning adds +20.8 points with EnvSim and +17.7 with the
world model", Table 1).

Paired: each arm runs the same 24 validation episodes, StackGreenOnYellow on seeds 94100-94123
(``claim_support.PLANNING_SEEDS``), through the evaluation runner's episode function
(``sitcom_gym.eval.runner.run_episode``, what ``sitcom-eval`` runs) in Table 1's setting: n=5, l=10,
proposals at T=1, the whole plan executed, 60-step episodes. The statistic is the paired success gap
(planner minus SFT, episode by episode), in points.

How the task, the seeds, the statistic and the margin were chosen, before these seeds ran:

* The task: the stack task shows the largest planning gain in RESULTS (SFT 41.7 -> EnvSim 68.8,
  World Model 68.8% on 96 evaluation episodes; SFT 38.9 -> World Model 78.5% on 144 validation
  episodes), so a few episodes resolve it.
* The seeds: validation seeds that no choice of a shipped checkpoint or setting saw.
* The statistic and margin: a pilot on other validation seeds (90000-90015, 16 episodes) gave the
  gaps +56 (EnvSim) and +38 points (World Model) in success, +38 and +38 in partial success, and
  +198 and +135 in summed task reward, every statistic about 0.75-1.1 standard deviations of its
  per-episode difference: partial success and summed task reward (dominated by the on-target
  bonus) are no steadier here than success, so the test reads success, the README's own unit. The
  margin is +10 points, about half the README's average gains: with a per-episode standard
  deviation of about 0.5 the gap's paired standard error over 24 episodes is about 10 points, so
  the expected gaps on this task (+27 to +56) clear it with about two standard errors or more.
* The negative controls in the pilot (EnvSim proposing with a uniform random policy; the World Model
  planner on the shipped model with its weights re-initialised or shuffled) succeeded in 0 of 16
  episodes, gaps of -31 points.

Negative controls, on the same 24 episodes: the same statistic stays below the margin for EnvSim
around a random proposal policy and for the World Model planner on the shipped model with its
weight tensors' entries shuffled (``claim_support.broken_world_model``).

Table 1's SFT row over its base row (26.0 against 0.0%) is held to the same margin on the same
episodes (RESULTS: base 0.0% on every task; SFT 33.3 and 41.7% on the stack task over 24 and 96
evaluation episodes), with a uniform random policy in place of the SFT VLA as its negative control.
"""

import pytest
from claim_support import PLAN, PLANNING_SEEDS, EpisodePool, broken_world_model, paired_gap, save_world_model

from sitcom_gym.eval.methods import default_proposal_policy

TASK = "StackGreenOnYellow"
MARGIN = 0.10  # the paired success gap to SFT, at least (a share: 0.10 is +10 points)


@pytest.fixture(scope="module")
def episodes():
    pool = EpisodePool(TASK, PLANNING_SEEDS)
    yield pool
    pool.close()


@pytest.fixture(scope="module")
def sft(episodes):
    return episodes.results("sft", method="sft")


def success_gap(arm, sft) -> tuple[float, str]:
    """The paired success gap and a line with every paired gap, for the assertion's message."""
    gaps = {field: paired_gap(arm, sft, field) for field in ("success", "partial_success", "return")}
    return gaps["success"][0], ", ".join(f"{f} {m:+.3f} ({se:.3f})" for f, (m, se) in gaps.items())


def test_planning_seeds_are_validation_seeds():
    from sitcom_gym.catalog import seed_split

    assert len(PLANNING_SEEDS) == 24 and {seed_split(s) for s in PLANNING_SEEDS} == {"validation"}


@pytest.mark.slow
def test_sft_beats_the_base_vla(episodes, sft):
    gap, gaps = success_gap(sft, episodes.results("base", method="base"))
    assert gap >= MARGIN, gaps


@pytest.mark.slow
def test_sft_claim_negative_control_random_policy(episodes):
    """A uniform random policy in the SFT VLA's place does not clear the margin over the base VLA."""
    gap, gaps = success_gap(episodes.results("random", method="random"), episodes.results("base", method="base"))
    assert gap < MARGIN, gaps


@pytest.mark.slow
@pytest.mark.parametrize("method", ["sitcom-envsim", "sitcom-wm"])
def test_planning_around_sft_beats_sft_alone(episodes, sft, method):
    policy = default_proposal_policy(method)  # each planner's shipped proposal policy, as in Table 1
    gap, gaps = success_gap(episodes.results(method, method=method, policy=policy, **PLAN), sft)
    assert gap >= MARGIN, gaps


@pytest.mark.slow
def test_envsim_claim_negative_control_random_proposals(episodes, sft):
    """EnvSim around a uniform random policy (proposals and rollouts) does not clear the margin."""
    arm = episodes.results("sitcom-envsim random", method="sitcom-envsim", policy="random", **PLAN)
    gap, gaps = success_gap(arm, sft)
    assert gap < MARGIN, gaps


@pytest.mark.slow
def test_world_model_claim_negative_control_broken_model(episodes, sft, tmp_path_factory):
    """The World Model planner on the shipped model with shuffled weights does not clear the margin."""
    path = save_world_model(broken_world_model("permuted"), tmp_path_factory.mktemp("broken") / "permuted.pt")
    arm = episodes.results("sitcom-wm permuted", method="sitcom-wm", policy=default_proposal_policy("sitcom-wm"),
                           world_model=str(path), **PLAN)
    gap, gaps = success_gap(arm, sft)
    assert gap < MARGIN, gaps
