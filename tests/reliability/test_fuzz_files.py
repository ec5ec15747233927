"""Fuzzed files: malformed YAML configs, damaged checkpoints and episode files end in clear errors.

A damaged file must either fail with ``ValueError`` naming it, or (when the damage hit
bytes nothing reads) load with exactly the original contents: never a silent change.
"""

import json

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sitcom_gym.data.episodes import FLAGS, Episode, read_episode, write_episode
from sitcom_gym.trainers.collect import CollectConfig
from sitcom_gym.trainers.common import load_checkpoint, load_yaml, parse_config, save_checkpoint

import fuzz_inputs

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


# ---------------------------------------------------------------------- YAML configs
@FUZZ
@given(text=st.text(max_size=80))
def test_any_text_is_a_mapping_or_a_value_error(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    try:
        data = load_yaml(path)
    except ValueError as err:
        assert str(path) in str(err)
    else:
        assert isinstance(data, dict)


@FUZZ
@given(field=st.sampled_from(["episodes_per_task", "noise", "seed", "image_size", "tasks", "keep_failures", "out"]),
       value=st.one_of(st.lists(st.integers(), min_size=1, max_size=3), st.dictionaries(st.text(max_size=3),
                       st.integers(), min_size=1, max_size=2), st.text(alphabet="abcxyz!?", min_size=1, max_size=5)))
def test_wrong_types_name_the_field(tmp_path, field, value):
    path = tmp_path / "c.yaml"
    path.write_text(json.dumps({field: value}))  # JSON is YAML
    try:
        cfg = parse_config(CollectConfig, ["--config", str(path)])
    except ValueError as err:
        assert field in str(err) or "task" in str(err), str(err)
    else:  # only a value that really is of the field's type may pass
        assert field in ("tasks", "out") and isinstance(getattr(cfg, field), (str, tuple))
        assert not isinstance(value, dict)


def test_alias_bomb_is_refused_quickly(tmp_path):
    lines = ["tasks:", "  - &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"  - &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="alias"):
        parse_config(CollectConfig, ["--config", str(path)])


def test_missing_and_binary_config_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        parse_config(CollectConfig, ["--config", str(tmp_path / "nope.yaml")])
    (tmp_path / "bin.yaml").write_bytes(bytes(range(256)))
    with pytest.raises(ValueError, match="bin.yaml"):
        load_yaml(tmp_path / "bin.yaml")


# ---------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    state = {"kind": "toy", "step": 5, "model": {"w": torch.randn(16, 16), "b": torch.randn(16)},
             "rng": np.random.default_rng(2).bit_generator.state}
    path = save_checkpoint(tmp_path_factory.mktemp("ckpt") / "toy.pt", state)
    return path, state


def _damaged(raw: bytes, cut, flips) -> bytes:
    data = bytearray(raw[:cut] if cut is not None else raw)
    for pos, bit in flips:
        if data:
            data[pos % len(data)] ^= 1 << bit
    return bytes(data)


damage = dict(cut=st.none() | st.integers(0, 10**6), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)),
                                                                  max_size=3))


@FUZZ
@given(**damage)
def test_damaged_checkpoint_fails_or_loads_unchanged(tmp_path, checkpoint, cut, flips):
    source, state = checkpoint
    raw = source.read_bytes()
    data = _damaged(raw, cut, flips)
    path = tmp_path / "damaged.pt"
    path.write_bytes(data)
    try:
        loaded = load_checkpoint(path, expected_kind="toy")
    except ValueError as err:
        assert str(path) in str(err)
    else:
        assert loaded["step"] == 5 and loaded["rng"] == state["rng"]
        assert all(torch.equal(loaded["model"][k], state["model"][k]) for k in state["model"])


def test_checkpoint_kind_and_missing_file(tmp_path, checkpoint):
    with pytest.raises(ValueError, match="expected 'vla'"):
        load_checkpoint(checkpoint[0], expected_kind="vla")
    with pytest.raises(FileNotFoundError, match="none.pt"):
        load_checkpoint(tmp_path / "none.pt")


# ---------------------------------------------------------------------- episode files
@pytest.fixture(scope="module")
def episode_file(tmp_path_factory):
    rng = np.random.default_rng(0)
    t = 4
    ep = Episode(images=rng.integers(0, 255, (t + 1, 16, 16, 3), dtype=np.uint8),
                 states=rng.normal(size=(t + 1, 7)).astype(np.float32), actions=rng.normal(size=(t, 7)).astype(np.float32),
                 rewards=rng.normal(size=t).astype(np.float32), reward_terms={"reach": np.ones(t, np.float32)},
                 flags={k: rng.random(t) < 0.5 for k in FLAGS}, instruction="put carrot on plate", meta={"seed": 1})
    return write_episode(tmp_path_factory.mktemp("ep") / "episode.hdf5", ep), ep


@FUZZ
@given(**damage)
def test_damaged_episode_fails_or_reads_unchanged(tmp_path, episode_file, cut, flips):
    source, ep = episode_file
    path = tmp_path / "damaged.hdf5"
    path.write_bytes(_damaged(source.read_bytes(), cut, flips))
    try:
        got = read_episode(path)
    except ValueError as err:
        assert str(path) in str(err)
    else:
        for name in ("images", "states", "actions", "rewards"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ep, name))
        assert got.meta == ep.meta and got.instruction == ep.instruction
        assert got.flags.keys() == ep.flags.keys() and all(np.array_equal(got.flags[k], ep.flags[k]) for k in FLAGS)
        np.testing.assert_array_equal(got.reward_terms["reach"], ep.reward_terms["reach"])


def test_fuzz_file_families_handle_every_case():
    for family in ("yaml_config", "checkpoint", "episode"):
        result = fuzz_inputs.run_family(family, 40, seed=5)
        assert result["tried"] == 40 and result["handled"] == 40, result["failures"]


@pytest.mark.parametrize("needle", [b"put carrot on plate", b'{"seed": 1}'])
def test_a_flipped_bit_in_the_text_attributes_is_caught(tmp_path, episode_file, needle):
    source, _ = episode_file
    raw = bytearray(source.read_bytes())
    at = raw.find(needle)
    assert at >= 0
    raw[at + 2] ^= 0x20  # e.g. 't' -> 'T': still valid UTF-8 and JSON-free text, so only a checksum sees it
    path = tmp_path / "flipped.hdf5"
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="CRC-32|corrupted"):
        read_episode(path)
