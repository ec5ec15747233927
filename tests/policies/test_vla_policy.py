import numpy as np
import pytest
import torch
from policy_helpers import make_obs, repeat_obs

from sitcom_gym.policies.adapters import load_policy
from sitcom_gym.policies.protocol import Policy
from sitcom_gym.policies.vla import VLAPolicy


def test_protocol_shapes_and_temperature(tiny_vla):
    assert isinstance(tiny_vla, Policy)
    obs = make_obs()
    action = tiny_vla.act(obs)
    assert action.shape == (7,) and action.dtype == np.float32
    batch = repeat_obs(obs, 25)
    greedy = tiny_vla.sample(batch, temperature=0.0)
    assert greedy.shape == (25, 7)
    assert np.all(greedy == greedy[0]) and np.allclose(greedy[0], action)
    hot = tiny_vla.sample(batch, temperature=5.0)
    assert hot.shape == (25, 7) and len(np.unique(hot, axis=0)) > 20
    assert np.all(hot >= tiny_vla.action_tokenizer.low - 1e-6) and np.all(hot <= tiny_vla.action_tokenizer.high + 1e-6)


def test_batch_is_vectorised_consistently(tiny_vla):
    batch = make_obs(n=5, seed=3)
    greedy = tiny_vla.sample(batch, 0.0)
    singles = [tiny_vla.act({k: (v[i] if isinstance(v, list) else v[i]) for k, v in batch.items()}) for i in range(5)]
    np.testing.assert_allclose(greedy, np.stack(singles), atol=1e-6)
    actions, state = tiny_vla.predict(make_obs(), deterministic=True)
    assert actions.shape == (1, 7) and state is None
    assert tiny_vla.predict(batch, deterministic=False)[0].shape == (5, 7)


def test_seeded_sampling_is_reproducible(tiny_vla):
    batch = repeat_obs(make_obs(), 8)
    tiny_vla.seed(7)
    first = tiny_vla.sample(batch, 1.0)
    tiny_vla.seed(7)
    assert np.array_equal(first, tiny_vla.sample(batch, 1.0))


def test_rejects_other_image_size_and_bad_input(tiny_vla):
    with pytest.raises(ValueError, match="64x64"):
        tiny_vla.act(make_obs(size=128))
    with pytest.raises(ValueError, match="temperature"):
        tiny_vla.sample(make_obs(n=2), temperature=-1.0)
    obs = make_obs()
    obs["state"] = np.zeros(6, np.float32)
    with pytest.raises(ValueError, match="state"):
        tiny_vla.act(obs)


def test_checkpoint_round_trip(tiny_vla, tmp_path):
    path = tiny_vla.save(tmp_path / "vla.pt", meta={"name": "tiny"})
    loaded = load_policy(path)
    batch = make_obs(n=4, seed=5)
    assert np.array_equal(loaded.sample(batch, 0.0), tiny_vla.sample(batch, 0.0))
    assert loaded.name == "tiny"


def test_corrupted_and_mismatched_checkpoints_fail_clearly(tiny_vla, tmp_path):
    path = tiny_vla.save(tmp_path / "vla.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match="corrupted"):
        VLAPolicy.load(truncated)

    state = torch.load(path, weights_only=False)
    state["config"]["d_model"] = 48  # config says one architecture, weights are another
    torch.save(state, tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match="do not match"):
        VLAPolicy.load(tmp_path / "mismatch.pt")

    state = torch.load(path, weights_only=False)
    state["config"]["num_layers"] = 3
    torch.save(state, tmp_path / "unknown_key.pt")
    with pytest.raises(ValueError, match="num_layers"):
        VLAPolicy.load(tmp_path / "unknown_key.pt")

    state = torch.load(path, weights_only=False)
    state["format_version"] = 99
    torch.save(state, tmp_path / "version.pt")
    with pytest.raises(ValueError, match="format version"):
        VLAPolicy.load(tmp_path / "version.pt")

    torch.save({"kind": "dynamics", "model": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="'dynamics'"):
        VLAPolicy.load(tmp_path / "other.pt")


def test_load_policy_names_and_paths(tmp_path):
    with pytest.raises(ValueError, match="Unknown policy 'large'"):
        load_policy("large")
    with pytest.raises(FileNotFoundError, match="No policy checkpoint"):
        load_policy(tmp_path / "missing.pt")


# The shipped checkpoints' greedy action bins on make_obs(): pinned so a checkpoint that loads other
# weights, or a policy that ignores them, fails.
SHIPPED_GREEDY_BINS = {"base": [2, 226, 110, 253, 255, 138, 2], "sft": [0, 116, 43, 254, 125, 128, 0],
                       "sft-imagination": [34, 255, 87, 253, 169, 143, 248]}


@pytest.mark.parametrize("name", ["base", "sft", "sft-imagination"])
def test_shipped_checkpoints_load_by_name(name):
    from sitcom_gym.policies.adapters import CHECKPOINT_DIR, SHIPPED

    if not (CHECKPOINT_DIR / SHIPPED[name]).is_file():
        pytest.skip(f"{SHIPPED[name]} not built yet")
    policy = load_policy(name, seed=0)
    assert policy.model.config.image_size == 64
    assert policy.num_parameters() < 5_000_000
    obs = make_obs(instruction="put carrot on plate")
    greedy = policy.sample(repeat_obs(obs, 5), 0.0)
    assert greedy.shape == (5, 7) and np.all(greedy == greedy[0])
    np.testing.assert_array_equal(greedy[0], policy.act(obs))
    assert policy.action_tokenizer.encode(greedy[:1])[0].tolist() == SHIPPED_GREEDY_BINS[name]
    assert len(np.unique(policy.sample(repeat_obs(obs, 5), 3.0), axis=0)) > 1


def test_architecture_variants_run_and_reject_bad_configs():
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    images, words, state = torch.rand(3, 3, 64, 64), torch.ones(3, 6, dtype=torch.long), torch.zeros(3, 7)
    for kwargs in (dict(stem="patch", patch_size=8), dict(pool_text=False), dict(use_state=False, keypoints=8)):
        model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, max_words=6, **kwargs))
        assert model(images, words, state).shape == (3, 7, 256)
    with pytest.raises(ValueError, match="power-of-two"):
        VLAConfig(patch_size=12).validate()
    with pytest.raises(ValueError, match="keypoints"):
        VLAConfig(stem="patch", keypoints=4).validate()


def test_object_head_predicts_six_numbers_per_frame():
    import torch

    from sitcom_gym.policies.vla import OBJECT_DIM, CompactVLA, VLAConfig

    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=4, object_head=True))
    images, words = torch.rand(3, 3, 64, 64), torch.ones(3, 16, dtype=torch.long)
    logits, objects = model(images, words, torch.zeros(3, 7), return_objects=True)
    assert logits.shape == (3, 7, 256) and objects.shape == (3, OBJECT_DIM)
    torch.testing.assert_close(model(images, words, torch.zeros(3, 7)), logits)


def test_object_head_needs_keypoints_and_exists_only_when_configured():
    import torch

    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    with pytest.raises(ValueError, match="object_head reads the keypoints"):
        CompactVLA(VLAConfig(object_head=True, keypoints=0))
    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=4))
    with pytest.raises(ValueError, match="no object head"):
        model(torch.rand(1, 3, 64, 64), torch.ones(1, 16, dtype=torch.long), torch.zeros(1, 7), return_objects=True)


def test_locate_matches_the_object_head_of_a_full_forward_pass():
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=4, object_head=True)).eval()
    images = torch.rand(2, 3, 64, 64)
    _, objects = model(images, torch.ones(2, 16, dtype=torch.long), torch.zeros(2, 7), return_objects=True)
    torch.testing.assert_close(model.locate(images), objects)


def test_object_head_can_read_the_instruction():
    """With object_text the same image gives different object estimates for different instructions."""
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    torch.manual_seed(0)
    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=4, object_head=True, object_text=True)).eval()
    images = torch.rand(1, 3, 64, 64).expand(2, -1, -1, -1)
    words = torch.tensor([[1, 2, 0, 0], [3, 4, 5, 0]])
    located = model.locate(images, words)
    assert not torch.allclose(located[0], located[1])
    _, objects = model(images, words, torch.zeros(2, 7), return_objects=True)
    torch.testing.assert_close(located, objects)
    with pytest.raises(ValueError, match="reads the instruction"):
        model.locate(images)
    with pytest.raises(ValueError, match="object_text feeds the object head"):
        VLAConfig(keypoints=4, object_text=True).validate()


def test_a_checkpoint_with_the_removed_keypoint_upsampling_loads_only_at_its_neutral_value():
    """The imagination-tolerant SFT VLA (saved before the option was removed) stored keypoint_upsample=1 (no upsampling) and loads; any other value names it."""
    from sitcom_gym.catalog import SHIPPED_POLICIES, shipped_checkpoint
    from sitcom_gym.checkpoint_io import load_checkpoint

    state = load_checkpoint(shipped_checkpoint(SHIPPED_POLICIES["sft-imagination"]))
    assert state["config"]["keypoint_upsample"] == 1
    VLAPolicy.from_state_dict(state)
    state["config"] = dict(state["config"], keypoint_upsample=4)
    with pytest.raises(ValueError, match="keypoint_upsample=4 is an option this code no longer has"):
        VLAPolicy.from_state_dict(state)


@pytest.mark.parametrize("object_text", [False, True])
def test_locate_parameters_are_exactly_what_locate_depends_on(object_text):
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig

    model = CompactVLA(VLAConfig(d_model=32, depth=1, heads=2, keypoints=4, object_head=True, object_text=object_text))
    words = torch.tensor([[1, 2, 3] + [0] * (model.config.max_words - 3)] * 2)
    model.locate(torch.rand(2, 3, 64, 64), words).square().sum().backward()
    used = {id(p) for p in model.parameters() if p.grad is not None and p.grad.abs().sum() > 0}
    assert used == {id(p) for p in model.locate_parameters()}
    with pytest.raises(ValueError, match="no object head"):
        CompactVLA(VLAConfig(d_model=32, depth=1, heads=2)).locate_parameters()
