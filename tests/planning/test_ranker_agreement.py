"""Agreement figures of a candidate scorer against the oracle."""

import numpy as np
import pytest


def test_agreement_metrics_count_decisive_decisions_apart_from_near_ties():
    from sitcom_gym.planning.reward_ranker import agreement_metrics

    oracle = [np.array([1.0, 0.99, 0.0]),  # clear (spread 1) but a near-tie at the top
              np.array([1.0, 0.5, 0.0]),  # decisive: the best leads by 0.5
              np.array([0.0, 0.01, 0.02])]  # not clear
    scored = [np.array([0.0, 1.0, 0.0]),  # picks the runner-up of the near-tie
              np.array([1.0, 0.0, 0.0]),  # picks the decisive best
              np.array([1.0, 0.0, 0.0])]
    m = agreement_metrics(oracle, scored, clear_gap=0.05)
    assert (m["clear"], m["decisive"]) == (2, 1)
    assert m["clear_agreement"] == 0.5 and m["decisive_agreement"] == 1.0
    assert m["clear_near_best"] == 1.0  # the near-tie pick is within 0.05 of the best


@pytest.mark.parametrize("removed", [{"feature_set": "tracked"}, {"residual": "pooled_reward"}])
def test_a_ranker_trained_with_a_removed_option_is_refused(tmp_path, removed):
    """The shipped ranker names feature_set 'base' and loads; one trained on a feature set or residual
    that never shipped names the option it needs."""
    import torch

    from sitcom_gym.checkpoint_io import load_checkpoint
    from sitcom_gym.planning.reward_ranker import DEFAULT_RANKER, load_reward_ranker

    state = load_checkpoint(DEFAULT_RANKER)
    assert state["config"]["feature_set"] == "base"
    load_reward_ranker(DEFAULT_RANKER)
    state["config"] = {**state["config"], **removed}
    torch.save(state, tmp_path / "old.pt")
    with pytest.raises(ValueError, match=f"trained with .*{next(iter(removed))}.*retrain the ranker"):
        load_reward_ranker(tmp_path / "old.pt")


def test_scores_and_grasp_logits_are_one_pass_of_forward_and_the_grasp_head():
    import torch

    from sitcom_gym.planning.reward_ranker import RankerConfig, RewardRanker

    torch.manual_seed(0)
    features = ("ee_x", "perceived_reward")
    model = RewardRanker(RankerConfig(features=features, instructions=("put carrot on plate",), grasp_head=True))
    model.reward_mean.fill_(2.0)
    x = torch.randn(3, 5, 2)
    scores, logits = model.scores_and_grasp_logits(x)
    torch.testing.assert_close(scores, model(x))
    torch.testing.assert_close(logits, model.outputs(x)[..., 1])
    assert scores.shape == logits.shape == (3, 5)
    without = RewardRanker(RankerConfig(features=features, instructions=("put carrot on plate",)))
    with pytest.raises(ValueError, match="no grasp head"):
        without.scores_and_grasp_logits(x)
