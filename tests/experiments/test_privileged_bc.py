"""experiments/privileged_bc.py: behaviour cloning from true object positions on short expert episodes."""

import re

import numpy as np

from experiments import privileged_bc
from sitcom_gym.catalog import TASK_MODULES


def test_a_tiny_run_trains_and_evaluates_every_task(expert_episodes, tmp_path, capsys):
    from sitcom_gym.data.episodes import list_episodes, read_episode

    frames = sum(len(read_episode(path).actions) for path in list_episodes(expert_episodes))
    config = tmp_path / "sft.yaml"
    config.write_text(f"data_dirs: [{expert_episodes}]\n")  # the SFT config's data and filters
    results = privileged_bc.main(["--config", str(config), "--steps", "3", "--episodes", "1", "--seeds", "90000"])
    assert list(results) == [90000]
    assert list(results[90000]) == [*TASK_MODULES, "mean"]
    assert all(results[90000][task]["episodes"] == 1 for task in TASK_MODULES)
    lines = capsys.readouterr().out.splitlines()
    assert re.fullmatch(rf"{frames} frames of 4 episodes, 3 steps, final loss [\d.]+", lines[0])
    assert lines[1].startswith("seeds 90000..: put_carrot_on_plate: ") and lines[1].endswith("(success / partial)")
    assert all(f"{task}: " in lines[1] for task in TASK_MODULES)


def test_the_policy_reads_the_env_s_object_positions():
    import torch

    from sitcom_gym.data.replay import current_object_positions
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.policies.tokenizer import ActionTokenizer

    env = WidowXEnv("put_carrot_on_plate", image_size=32)
    obs, _ = env.reset(seed=90_000)
    tasks = [obs["instruction"]]
    x = privileged_bc.features(obs["state"][None], current_object_positions(env)[None], tasks, tasks)
    assert x.shape == (1, 7 + 6 + 3 + 3 + 1)
    np.testing.assert_allclose(x[0, 13:16], current_object_positions(env)[:3] - obs["state"][:3], rtol=1e-6)
    tokenizer = ActionTokenizer.fit(np.random.default_rng(0).uniform(-0.05, 0.05, (50, 7)))
    net = torch.nn.Linear(x.shape[1], 7 * tokenizer.num_bins)
    mean, std = np.zeros(x.shape[1], np.float32), np.ones(x.shape[1], np.float32)
    policy = privileged_bc.PrivilegedPolicy(net, tokenizer, mean, std, tasks)
    policy.env = env
    np.testing.assert_array_equal(policy.objects(obs), current_object_positions(env)[None])
    action = policy.act(obs)
    assert action.shape == (7,) and np.all(np.isfinite(action))
    env.close()
