"""The BridgeV2 reader on tiny synthetic samples written in the published layouts."""

import pickle

import numpy as np
import pytest
from PIL import Image

from sitcom_gym.data import bridge_v2
from sitcom_gym.data.episodes import list_episodes, read_episode

T = 4  # actions per trajectory


def _trajectory(rng):
    states = rng.normal(0, 0.1, (T + 1, 7)).astype(np.float32)
    actions = rng.normal(0, 0.01, (T, 7)).astype(np.float32)
    actions[:, 6] = [1.0, 1.0, 0.0, 0.0]  # BridgeV2 gripper: 1 open, 0 closed
    images = rng.integers(0, 256, (T + 1, 48, 64, 3), dtype=np.uint8)
    return states, actions, images


def _write_raw(root, rng, instruction="put the carrot on the plate", index=0):
    traj = root / "toykitchen1" / "put_carrot" / "00" / "2023-05-01_10-00-00" / "raw" / "traj_group0" / f"traj{index}"
    (traj / "images0").mkdir(parents=True)
    states, actions, images = _trajectory(rng)
    for t, image in enumerate(images):
        Image.fromarray(image).save(traj / "images0" / f"im_{t}.jpg", quality=95)
    with open(traj / "obs_dict.pkl", "wb") as fh:
        pickle.dump({"full_state": states, "time_stamp": np.arange(T + 1)}, fh)
    with open(traj / "policy_out.pkl", "wb") as fh:
        pickle.dump([{"actions": a} for a in actions], fh)
    if instruction:
        (traj / "lang.txt").write_text(f"{instruction}\nconfidence: 1\n")
    return traj, states, actions


def test_raw_trajectory_folder(tmp_path):
    rng = np.random.default_rng(0)
    traj, states, actions = _write_raw(tmp_path, rng)
    ep = bridge_v2.read_raw_trajectory(traj, image_size=64)
    assert ep.images.shape == (T + 1, 64, 64, 3) and ep.images.dtype == np.uint8
    np.testing.assert_allclose(ep.states, states)
    np.testing.assert_allclose(ep.actions[:, :6], actions[:, :6])
    assert ep.actions[:, 6].tolist() == [1.0, 1.0, -1.0, -1.0]  # mapped to the env's [-1, 1]
    assert ep.instruction == "put the carrot on the plate"
    assert ep.success and ep.meta["success_assumed"]
    assert bridge_v2.find_raw_trajectories(tmp_path) == [traj]


def test_numpy_export_and_convert(tmp_path):
    rng = np.random.default_rng(1)
    trajectories = []
    for _ in range(2):
        states, actions, images = _trajectory(rng)
        obs = [{"images0": images[t], "state": states[t], "time_stamp": t} for t in range(T)]
        nxt = [{"images0": images[t + 1], "state": states[t + 1], "time_stamp": t + 1} for t in range(T)]
        trajectories.append({"observations": obs, "next_observations": nxt, "actions": list(actions),
                             "terminals": [0] * T, "language": ["stack the green block on the yellow block"]})
    export = tmp_path / "bridge_np" / "toykitchen1" / "train" / "out.npy"
    export.parent.mkdir(parents=True)
    np.save(export, np.array(trajectories, dtype=object), allow_pickle=True)

    episodes = bridge_v2.read_numpy_export(export, image_size=32)
    assert len(episodes) == 2
    assert episodes[0].images.shape == (T + 1, 32, 32, 3)
    np.testing.assert_allclose(episodes[1].states[-1], trajectories[1]["next_observations"][-1]["state"])
    assert episodes[0].instruction == "stack the green block on the yellow block"

    written = bridge_v2.convert(tmp_path / "bridge_np", tmp_path / "episodes", image_size=64)
    files = list_episodes(tmp_path / "episodes")
    assert written == 2 and len(files) == 2
    again = read_episode(files[0])
    assert again.images.shape == (T + 1, 64, 64, 3) and again.instruction == episodes[0].instruction


def test_convert_skips_unlabeled_and_reader_rejects_bad_data(tmp_path):
    rng = np.random.default_rng(2)
    _write_raw(tmp_path / "raw", rng, instruction="", index=0)
    _write_raw(tmp_path / "raw2", rng, instruction="put the spoon on the towel", index=1)
    assert bridge_v2.convert(tmp_path / "raw", tmp_path / "out") == 0
    assert bridge_v2.convert(tmp_path / "raw2", tmp_path / "out2") == 1

    traj, _, _ = _write_raw(tmp_path / "bad", rng)
    with open(traj / "policy_out.pkl", "wb") as fh:
        pickle.dump([np.zeros(7)] * (T + 3), fh)  # too many actions for the images and states
    with pytest.raises(ValueError, match="states of shape"):
        bridge_v2.read_raw_trajectory(traj)
    with pytest.raises(FileNotFoundError):
        bridge_v2.find_raw_trajectories(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="No BridgeV2 trajectories"):
        list(bridge_v2.iter_bridge_v2(tmp_path / "out2"))  # episode files, not BridgeV2
