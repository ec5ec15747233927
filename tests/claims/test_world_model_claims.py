"""RESULTS' Table 2 claim: the shipped world model beats copying the input frame on L1, OFL and drift.

On the stored held-out fixture (``fixtures/world_model_heldout.npz``, ``make_fixtures.py``: 12
episodes of 48 steps on validation seeds 94200-94211, the noisy expert and the SFT VLA at T=1 and
greedy on each task, as Table 2's held-out data mixes them), with ``world_model.evaluate``'s own
draws (256 transitions, 48 windows, as Table 2), one-step predictions, copy baseline and open-loop
drift.

Margins, set from RESULTS before the fixture was first scored (Table 2: L1 1.05 against copying's
2.49, 0.42x; OFL 0.077 against 0.289, 0.27x; drift at l=10 0.219x, issue 13's target 0.35x):

* one-step L1 (0-255) at most 0.6x copying's;
* one-step OFL at most 0.5x copying's;
* drift at l=10 (mean |pixel error| after 10 open-loop steps on the recorded actions) at most
  0.35x copying's, the target RESULTS reports met.

FID is not claimed (RESULTS: 12.45 against copying's 11.10, the target missed), so no test pins it.

Negative controls: the same checks on the shipped model with its weights re-initialised (an
untrained model: copies its input up to the arm it paints) and with every weight tensor's entries
shuffled; each must miss every margin.
"""

import numpy as np
import pytest
from claim_support import BROKEN_KINDS, WORLD_MODEL_FIXTURE, broken_world_model, load_heldout_episodes

MARGINS = {"l1": 0.6, "ofl": 0.5, "drift_10": 0.35}  # the model's figure / copying's, at most
# Table 2's sample sizes: one-step transitions and 10-step windows drawn (seeded) from the episodes
TRANSITIONS, DRIFT_WINDOWS = 256, 48


@pytest.fixture(scope="module")
def heldout():
    return load_heldout_episodes(WORLD_MODEL_FIXTURE)


def quality(model, data) -> dict:
    """``{figure: (model's, copying's)}``: one-step L1 and OFL on ``TRANSITIONS`` transitions of ``data``
    and the drift at l=10 on ``DRIFT_WINDOWS`` windows, drawn as ``world_model.evaluate`` draws them."""
    import torch

    from sitcom_gym.world_model.evaluate import COPY, drift, heldout_transitions, one_step_predictions
    from sitcom_gym.world_model.metrics import optical_flow_loss

    torch.set_num_threads(2)
    rng = np.random.default_rng(0)
    pairs, imgs, states, actions = heldout_transitions(data, TRANSITIONS, rng)
    start, true_next = imgs[:, 0], imgs[:, 1]
    pred, _ = one_step_predictions(model, start, states[:, 0], actions[:, 0], data.history(pairs))

    def l1(x):
        return float(np.abs(x.astype(np.float32) - true_next).mean())

    errors, _ = drift({"model": model}, data, 10, DRIFT_WINDOWS, rng)
    per_step = errors["per_step_l1_255"]
    return {"l1": (l1(pred), l1(start)),
            "ofl": (optical_flow_loss(start, true_next, pred), optical_flow_loss(start, true_next, start)),
            "drift_10": (per_step["model"][9], per_step[COPY][9])}


def ratios(figures: dict) -> dict:
    return {name: model / copy for name, (model, copy) in figures.items()}


def test_fixture_is_held_out_and_small(heldout):
    from sitcom_gym.catalog import seed_split

    seeds = [int(name.rsplit("_", 1)[1]) for name in heldout.names]
    assert {seed_split(s) for s in seeds} == {"validation"}
    assert heldout.num_transitions >= 2 * TRANSITIONS and len(heldout.windows(10)) >= 4 * DRIFT_WINDOWS
    assert WORLD_MODEL_FIXTURE.stat().st_size < 3 * 2**20


@pytest.mark.slow
def test_shipped_world_model_beats_copying_the_input_frame(heldout):
    from sitcom_gym.world_model import load_packaged

    figures = quality(load_packaged("finetuned"), heldout)
    got = ratios(figures)
    assert all(got[name] <= MARGINS[name] for name in MARGINS), (figures, got)


@pytest.mark.slow
@pytest.mark.parametrize("kind", BROKEN_KINDS)
def test_world_model_claim_negative_control(heldout, kind):
    """A broken world model misses every margin the shipped one is held to."""
    got = ratios(quality(broken_world_model(kind), heldout))
    assert all(got[name] > MARGINS[name] for name in MARGINS), got
