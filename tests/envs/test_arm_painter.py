"""The arm painter: the arm alone at a proprio state, pixel for pixel as the task env draws it."""

import numpy as np
import pytest

from sitcom_gym.envs import WidowXEnv
from sitcom_gym.envs.arm_painter import ArmPainter
from sitcom_gym.envs.expert import ScriptedExpert


@pytest.fixture(scope="module")
def painter():
    p = ArmPainter("sim", 64)
    yield p
    p.close()


def test_painted_arm_matches_the_env_render_along_an_episode(painter):
    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    obs, _ = env.reset(seed=3)
    expert = ScriptedExpert(env, noise=0.1, seed=0)
    mismatched, masks = [], []
    for _ in range(25):
        rgb, mask = painter.paint(obs["state"][None])
        assert mask[0].mean() > 0.02  # the arm is in view
        differs = np.abs(rgb[0].astype(int) - obs["image"].astype(int)).max(-1) > 8
        mismatched.append(differs[mask[0]].mean())
        masks.append(mask[0])
        obs, *_ = env.step(expert.act(obs))
    env.close()
    # Arm pixels agree with the simulator's frame except where the carrot hides the gripper
    # (and the ~0.1 mm servo lag); a painter at the wrong pose or camera misses most of them.
    assert np.mean(mismatched) < 0.05 and np.max(mismatched) < 0.15
    assert np.mean(masks[0] != masks[-1]) > 0.01  # the painted arm follows the state


def test_paint_is_batched_and_free_of_history(painter):
    states = np.array([[0.25, 0.0, 0.16, 0, 0, 0, 1.0], [0.35, 0.1, 0.05, 0, 0, 0.5, 0.0]])
    rgb, mask = painter.paint(states)
    assert rgb.shape == (2, 64, 64, 3) and rgb.dtype == np.uint8 and mask.shape == (2, 64, 64)
    assert (mask[0] != mask[1]).any()
    again, again_mask = painter.paint(states[::-1])
    np.testing.assert_array_equal(again[::-1], rgb)
    np.testing.assert_array_equal(again_mask[::-1], mask)
    # Off the arm both frames are the same bare table: the painter holds no task objects.
    off_arm = ~mask[0] & ~mask[1]
    np.testing.assert_array_equal(rgb[0][off_arm], rgb[1][off_arm])


@pytest.mark.parametrize("bad", [np.zeros(7), np.zeros((2, 6)), np.full((1, 7), np.nan)])
def test_bad_states_are_rejected(painter, bad):
    with pytest.raises(ValueError, match="finite \\(B, 7\\)"):
        painter.paint(bad)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="image_size"):
        ArmPainter("sim", 0)
    with pytest.raises(ValueError, match="mars"):
        ArmPainter("mars", 64)
