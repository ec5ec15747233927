import gymnasium as gym
import numpy as np
import pytest
from policy_helpers import make_obs, repeat_obs

from sitcom_gym.policies.adapters import CallablePolicy, OpenVLAPolicy, SB3Policy
from sitcom_gym.policies.protocol import Policy

LOW, HIGH = np.array([-0.05] * 6 + [-1.0]), np.array([0.05] * 6 + [1.0])


def _check_protocol(policy, n=6):
    assert isinstance(policy, Policy)
    obs = make_obs()
    action = policy.act(obs)
    assert action.shape == (7,) and np.all(np.isfinite(action))
    batch = repeat_obs(obs, n)
    greedy = policy.sample(batch, temperature=0.0)
    assert greedy.shape == (n, 7) and np.allclose(greedy, greedy[0], atol=1e-6)  # batched matmuls may differ in the last bit
    np.testing.assert_allclose(greedy[0], action, atol=1e-6)
    hot = policy.sample(batch, temperature=2.0)
    assert hot.shape == (n, 7) and len(np.unique(hot, axis=0)) == n
    policy.reset()


def test_callable_adapter_with_noise_model():
    calls = []
    policy = CallablePolicy(lambda obs: np.full(7, 0.01, np.float32), noise_std=0.01, action_low=LOW,
                            action_high=HIGH, reset_fn=lambda: calls.append(1), seed=0, name="constant")
    _check_protocol(policy)
    assert calls  # reset reached the wrapped function's state
    hot = policy.sample(repeat_obs(make_obs(), 500), temperature=100.0)
    assert np.all(hot >= LOW - 1e-7) and np.all(hot <= HIGH + 1e-7)


def test_callable_adapter_without_noise_is_deterministic_and_validates():
    policy = CallablePolicy(lambda obs: np.zeros(7), name="zeros")
    assert np.all(policy.sample(repeat_obs(make_obs(), 3), 1.0) == 0)
    with pytest.raises(ValueError, match="Policy bad returned actions of shape"):
        CallablePolicy(lambda obs: np.zeros(6), name="bad").act(make_obs())
    with pytest.raises(ValueError, match="Policy nan returned non-finite"):
        CallablePolicy(lambda obs: np.full(7, np.nan), name="nan").act(make_obs())
    with pytest.raises(ValueError, match="noise_std"):
        CallablePolicy(lambda obs: np.zeros(7), noise_std=-1.0)


class _StateEnv(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (7,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)

    def reset(self, *, seed=None, options=None):
        return np.zeros(7, np.float32), {}

    def step(self, action):
        return np.zeros(7, np.float32), 0.0, False, False, {}


def test_sb3_adapter_selects_state():
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", _StateEnv(), n_steps=8, batch_size=8, seed=0, device="cpu")
    _check_protocol(SB3Policy(model, obs_transform=lambda obs: obs["state"], name="ppo"))
    with pytest.raises(TypeError, match="predict"):
        SB3Policy(object())


def test_openvla_adapter_on_tiny_local_checkpoint(tmp_path):
    pytest.importorskip("transformers")
    from tiny_openvla import write_tiny_openvla

    folder = write_tiny_openvla(tmp_path / "tiny-openvla")
    policy = OpenVLAPolicy.from_pretrained(folder, unnorm_key="bridge_orig")
    _check_protocol(policy, n=4)
    hot = policy.sample(repeat_obs(make_obs(), 4), temperature=2.0)
    assert np.all(np.abs(hot[:, :6]) <= 0.05 + 1e-6)
    with pytest.raises(FileNotFoundError, match="config.json"):
        OpenVLAPolicy.from_pretrained(tmp_path / "nowhere")
