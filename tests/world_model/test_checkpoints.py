"""Dynamics checkpoints: the shipped files load and predict as they always did, every format a
checkpoint was ever written in loads through the migrations, and what cannot load says why."""

import numpy as np
import pytest
import torch
from make_fixtures import FIXTURE, shipped_outputs

from sitcom_gym.catalog import SHIPPED_WORLD_MODELS, shipped_checkpoint
from sitcom_gym.checkpoint_io import load_checkpoint
from sitcom_gym.world_model.checkpoints import CHECKPOINT_VERSION, MIGRATIONS, upgraded
from sitcom_gym.world_model.config import ConvFiLMConfig, PatchTransformerConfig
from sitcom_gym.world_model.conv import ConvDynamicsModel
from sitcom_gym.world_model.dynamics import DynamicsModel, load_packaged
from sitcom_gym.world_model.patch import PatchDynamicsModel

# The fields of the flat version-0 config, as each release wrote them (the commit that first did).
PATCH_FIELDS = dict(image_size=32, patch_size=8, dim=32, heads=2, encoder_layers=1, decoder_layers=1, mlp_ratio=2)
# a conv model's flat config also held the patch transformer's fields, at their defaults
CONV_FIELDS = dict(image_size=32, patch_size=4, dim=96, heads=4, encoder_layers=2, decoder_layers=2, mlp_ratio=2,
                   composite=True, channels=8, encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=16)
CONV_OPTIONS = dict(arm_input="", background=False, history=False)
V0_CONV_FORMATS = {  # every field the release wrote
    "6c18716": dict(arch="conv_film", **CONV_FIELDS),
    "6233cbc": dict(arch="conv_film", **CONV_FIELDS, flow=False),
    "3da76a8": dict(arch="conv_film", **CONV_FIELDS, flow=False, paint_arm="", **CONV_OPTIONS),
    "d4e6a29": dict(arch="conv_film", **CONV_FIELDS, flow=False, paint_arm="", **CONV_OPTIONS, proprio_hidden=0),
}


def _v0(model, config: dict) -> dict:
    """``model``'s checkpoint as a pre-1.0 release wrote it, with that release's flat ``config``."""
    return {"kind": "sitcom_dynamics", "config": config, "image_size": model.image_size, "model": model.state_dict(),
            "trained_steps": 3}


def _predictions(model, frames):
    return model.predict(frames, np.zeros((3, 7)), np.full((3, 7), 0.01), np.full((3, 17), 0.01))


@pytest.mark.parametrize("name", sorted(SHIPPED_WORLD_MODELS))
def test_shipped_checkpoints_predict_what_they_always_did(name):
    """Against fixtures/shipped_outputs.npz (tests/world_model/make_fixtures.py): at the world-model
    refactor of issue 41 these were bitwise the outputs of the code before it."""
    stored = np.load(FIXTURE)
    outputs = shipped_outputs(load_packaged(name))
    for key, value in outputs.items():
        expected = stored[f"{name}/{key}"]
        if value.dtype == np.uint8:  # a float kernel of another CPU may round a pixel the other way
            assert np.abs(value.astype(int) - expected).max() <= 1, key
            assert (value != expected).mean() < 1e-3, key
        else:
            np.testing.assert_allclose(value, expected, rtol=1e-5, atol=1e-4, err_msg=key)


@pytest.mark.parametrize("name, arch", [("base", "patch_transformer"), ("finetuned", "conv_film")])
def test_shipped_checkpoints_are_format_0_and_upgrade_to_their_architecture(name, arch):
    state = load_checkpoint(shipped_checkpoint(SHIPPED_WORLD_MODELS[name]))
    assert "format_version" not in state  # written before 1.0: loaded through the migration
    new = upgraded(state)
    assert new["format_version"] == CHECKPOINT_VERSION and new["arch"] == arch and "image_size" not in new
    assert new["trained_steps"] == state["trained_steps"]  # the extras stay
    model = load_packaged(name)
    assert model.config.arch == arch and not model.training
    if arch == "conv_film":  # the shipped options
        assert (model.config.arm_input, model.config.background, model.config.history,
                model.config.proprio_hidden) == ("sim", True, True, 512)


def test_a_checkpoint_is_written_at_the_current_version_with_its_config_alone(conv_model, frames):
    state = conv_model.checkpoint_state(trained_steps=3)
    assert (state["format_version"], state["arch"], state["trained_steps"]) == (CHECKPOINT_VERSION, "conv_film", 3)
    assert set(state["config"]) == {"image_size", "patch_size", "channels", "encoder_blocks", "middle_blocks",
                                    "decoder_blocks", "cond_dim", "arm_input", "background", "history",
                                    "proprio_hidden"}
    assert upgraded(state) is state  # nothing to migrate
    np.testing.assert_array_equal(_predictions(DynamicsModel.from_checkpoint(state), frames)[0],
                                  _predictions(conv_model, frames)[0])
    assert len(MIGRATIONS) == CHECKPOINT_VERSION  # one migration into each version after 0


def test_every_patch_transformer_format_loads(tiny_model, frames):
    state = _v0(tiny_model, {**PATCH_FIELDS, "composite": True})  # 122a6a3 (the shipped base's format)
    loaded = PatchDynamicsModel.from_checkpoint(state)
    assert type(loaded) is PatchDynamicsModel and loaded.config == PatchTransformerConfig(**PATCH_FIELDS)
    np.testing.assert_array_equal(_predictions(loaded, frames)[0], _predictions(tiny_model, frames)[0])
    # the first release (86b4037) had no compositing mask: a model 1.0 no longer builds
    with pytest.raises(ValueError, match="without the compositing mask .*before 122a6a3"):
        DynamicsModel.from_checkpoint(_v0(tiny_model, PATCH_FIELDS))
    with pytest.raises(ValueError, match="without the compositing mask"):
        DynamicsModel.from_checkpoint(_v0(tiny_model, {**PATCH_FIELDS, "composite": False}))


@pytest.mark.parametrize("release", sorted(V0_CONV_FORMATS))
def test_every_conv_format_loads_as_its_own_architecture(release, conv_model, frames):
    state = _v0(conv_model, dict(V0_CONV_FORMATS[release]))
    loaded = PatchDynamicsModel.from_checkpoint(state)  # whichever class it is called on
    assert type(loaded) is ConvDynamicsModel and loaded.config == conv_model.config
    np.testing.assert_array_equal(_predictions(loaded, frames)[0], _predictions(conv_model, frames)[0])
    np.testing.assert_array_equal(_predictions(loaded, frames)[1], _predictions(conv_model, frames)[1])


def test_a_format_0_conv_model_with_its_options_on_keeps_them(conv_model, frames):
    reading = DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), add_history=True)
    with torch.no_grad():
        torch.nn.init.normal_(reading.history_in.weight, std=0.5)
    config = {**V0_CONV_FORMATS["3da76a8"], "history": True}
    loaded = DynamicsModel.from_checkpoint(_v0(reading, config))
    assert loaded.reads_history
    np.testing.assert_array_equal(_predictions(loaded, frames)[1], _predictions(reading, frames)[1])


@pytest.mark.parametrize("change, message", [
    (dict(flow=True), "flow=True, an option sitcom-gym 1.0 removed"),
    (dict(paint_arm="sim"), "paint_arm='sim', an option sitcom-gym 1.0 removed"),
    (dict(arch="unet3d"), "unknown dynamics architecture 'unet3d'"),
    (dict(wings=2), r"fields this code does not know: \['wings'\]"),
])
def test_format_0_checkpoints_that_cannot_load_say_why(change, message, conv_model):
    with pytest.raises(ValueError, match=message):
        DynamicsModel.from_checkpoint(_v0(conv_model, {**V0_CONV_FORMATS["3da76a8"], **change}))


def test_current_checkpoints_that_cannot_load_say_why(conv_model):
    state = conv_model.checkpoint_state()
    with pytest.raises(ValueError, match="format version 2; this code reads versions 0 to 1"):
        DynamicsModel.from_checkpoint({**state, "format_version": 2})
    with pytest.raises(ValueError, match=r"missing \['history'\], unknown \['wings'\]"):
        config = {k: v for k, v in state["config"].items() if k != "history"}
        DynamicsModel.from_checkpoint({**state, "config": {**config, "wings": 2}})
    with pytest.raises(ValueError, match="expected 'sitcom_dynamics'"):
        DynamicsModel.from_checkpoint({**state, "kind": "sitcom_vla"})
    with pytest.raises(ValueError, match="must be even"):
        DynamicsModel.from_checkpoint({**state, "config": {**state["config"], "image_size": 24, "patch_size": 8}})


def test_growing_is_for_conv_checkpoints(tiny_model, conv_model):
    with pytest.raises(ValueError, match="history is a conv_film option; checkpoint <dict> is a patch_transformer"):
        DynamicsModel.from_checkpoint(tiny_model.checkpoint_state(), add_history=True)
    with pytest.raises(ValueError, match="arm_input, background are conv_film options"):
        DynamicsModel.from_checkpoint(tiny_model.checkpoint_state(), arm_input="sim", add_background=True)
    with pytest.raises(ValueError, match="arm_input must be '' or a visual domain"):
        DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), arm_input="mars")
    grown = DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), add_history=True, add_proprio=8)
    assert grown.config == ConvFiLMConfig(**{**conv_model.config.__dict__, "history": True, "proprio_hidden": 8})
