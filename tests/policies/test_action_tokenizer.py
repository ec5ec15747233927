import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer


def _tokenizer():
    rng = np.random.default_rng(1)
    data = np.concatenate([rng.normal(0, 0.02, (500, 6)), rng.choice([-1.0, 1.0], (500, 1))], 1)
    return ActionTokenizer.fit(data), data


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_round_trip_within_one_bin(unit):
    tok, _ = _tokenizer()
    action = tok.low + np.asarray(unit) * (tok.high - tok.low)
    decoded = tok.decode(tok.encode(action))
    assert decoded.shape == (7,)
    assert np.all(np.abs(decoded - action) <= tok.bin_width / 2 + 1e-6)


def test_percentile_bounds_clip_outliers_and_tokens_span_bins():
    tok, data = _tokenizer()
    np.testing.assert_allclose(tok.low, np.percentile(data, 1, axis=0))
    np.testing.assert_allclose(tok.high, np.percentile(data, 99, axis=0))
    tokens = tok.encode(np.array([[10.0] * 7, [-10.0] * 7]))
    assert tokens.tolist() == [[255] * 7, [0] * 7]
    np.testing.assert_allclose(tok.decode(tokens)[0], tok.high - tok.bin_width / 2, rtol=1e-5)
    assert tok.encode(data).min() >= 0 and tok.encode(data).max() <= 255


def test_state_dict_round_trip_and_bad_input():
    tok, data = _tokenizer()
    again = ActionTokenizer.from_state_dict(tok.state_dict())
    assert np.array_equal(again.encode(data), tok.encode(data))
    with pytest.raises(ValueError, match="shape"):
        ActionTokenizer.fit(np.zeros((5, 6)))
    with pytest.raises(ValueError, match=r"\[0, 256\)"):
        tok.decode(np.full(7, 256))
    with pytest.raises(ValueError, match="high >= low"):
        ActionTokenizer(np.ones(7), np.zeros(7))


def test_word_tokenizer_pads_and_maps_unknown_words():
    words = WordTokenizer.build(["put carrot on plate", "Put the spoon on the towel."], max_length=6)
    ids = words.encode(["put the carrot on the plate now", "put spoon on towel"])
    assert ids.shape == (2, 6)
    assert ids[0].tolist() == [words.index[w] for w in ["put", "the", "carrot", "on", "the", "plate"]]
    assert ids[1, 4:].tolist() == [0, 0]
    assert words.encode("put eggplant")[0, 1] == 1  # unknown word
    with pytest.raises(TypeError, match="str"):
        words.encode([3])
