"""Adapters that turn policies people already have into the SITCOM :class:`Policy` protocol.

* :class:`CallablePolicy` — any ``obs -> action`` function, with an optional Gaussian noise
  model so a deterministic policy still proposes n different candidates.
* :class:`SB3Policy` — a Stable-Baselines3 model (``predict(deterministic=...)``) with an
  optional observation transform (SB3 cannot take a ``Text`` space).
* :class:`OpenVLAPolicy` — an OpenVLA-style ``transformers`` checkpoint in a local folder
  (``predict_action(..., unnorm_key=, do_sample=, temperature=)``), optional extra ``openvla``.
* :func:`load_policy` — the shipped compact VLAs by name (``"base"``, ``"sft"``) or any
  compact-VLA checkpoint path.

:func:`~sitcom_gym.policies.factory.make_policy` picks the adapter for whatever a caller passes.

Every adapter validates its actions on the way out with a clear error naming the policy.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from sitcom_gym.catalog import ACTION_DIM, CHECKPOINT_DIR
from sitcom_gym.catalog import SHIPPED_POLICIES as SHIPPED

from .protocol import batch_size, check_actions, check_temperature


def _unbatch(obs_batch, i: int):
    """Observation ``i`` of a batch (a dict of batches or one array)."""
    if not isinstance(obs_batch, dict):
        return np.asarray(obs_batch)[i]
    return {k: (v[i] if isinstance(v, list) else np.asarray(v)[i]) for k, v in obs_batch.items()}


def _batch_of_one(obs):
    """A batch holding one observation."""
    if not isinstance(obs, dict):
        return np.asarray(obs)[None]
    return {k: ([v] if isinstance(v, str) else np.asarray(v)[None]) for k, v in obs.items()}


def _action_bounds(low, high, dim: int):
    if low is None and high is None:
        return None, None
    low = np.broadcast_to(np.asarray(low, np.float32), (dim,)).copy()
    high = np.broadcast_to(np.asarray(high, np.float32), (dim,)).copy()
    if np.any(high < low):
        raise ValueError(f"action bounds need high >= low, got {low.tolist()} / {high.tolist()}.")
    return low, high


class CallablePolicy:
    """Any function ``obs -> action`` as a Policy.

    ``sample`` adds Gaussian noise of std ``noise_std * temperature`` around the function's
    action, so temperature 0 gives the function's action for every candidate.

    Args:
        fn: the policy function (one observation -> action).
        noise_std: std of the candidate noise at temperature 1; scalar or per dimension.
        action_low, action_high: clip noisy actions into these bounds (e.g. the env's).
        action_dim: size of an action (default: from the bounds or a per-dimension
            ``noise_std``, else the WidowX 7).
        reset_fn: called by ``reset`` (for stateful functions such as a scripted expert).
        seed: seed of the noise generator (``seed`` reseeds it; the SITCOM wrapper does at
            ``reset(seed=...)``).
        name: how errors refer to this policy.
    """

    def __init__(self, fn: Callable[[dict], np.ndarray], noise_std=0.0, action_low=None, action_high=None,
                 reset_fn: Callable[[], None] | None = None, seed: int | None = None, name: str | None = None,
                 action_dim: int | None = None):
        if not callable(fn):
            raise TypeError(f"CallablePolicy needs a callable, got {type(fn).__name__}.")
        if action_dim is None:
            sized = [np.size(v) for v in (action_low, action_high) if v is not None and np.ndim(v) >= 1]
            sized += [np.size(noise_std)] if np.ndim(noise_std) >= 1 else []
            action_dim = sized[0] if sized else ACTION_DIM
        self.action_dim = int(action_dim)
        std = np.broadcast_to(np.asarray(noise_std, dtype=np.float32), (self.action_dim,)).copy()
        if not (np.all(np.isfinite(std)) and np.all(std >= 0)):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}.")
        self.fn, self.noise_std, self.reset_fn = fn, std, reset_fn
        self.action_low, self.action_high = _action_bounds(action_low, action_high, self.action_dim)
        self.seed(seed)
        self.name = name or getattr(fn, "__name__", type(fn).__name__)

    def seed(self, seed: int | None) -> None:
        """Reseeds the candidate noise (``None``: nondeterministic)."""
        self.rng = np.random.default_rng(seed)

    def act(self, obs) -> np.ndarray:
        return check_actions(self.fn(obs), (self.action_dim,), self.name)

    def sample(self, obs_batch, temperature: float = 1.0) -> np.ndarray:
        temperature = check_temperature(temperature)
        n = batch_size(obs_batch)
        actions = np.stack([self.act(_unbatch(obs_batch, i)) for i in range(n)]) if n else \
            np.zeros((0, self.action_dim))
        if temperature > 0 and np.any(self.noise_std > 0):
            actions = actions + self.rng.normal(size=actions.shape) * self.noise_std * temperature
        if self.action_low is not None:
            actions = np.clip(actions, self.action_low, self.action_high)
        return check_actions(actions, (n, self.action_dim), self.name)

    def reset(self) -> None:
        if self.reset_fn is not None:
            self.reset_fn()


class SB3Policy:
    """A Stable-Baselines3 model as a Policy.

    ``act`` calls ``predict(deterministic=True)``; ``sample`` at temperature > 0 calls
    ``predict(deterministic=False)`` (the model's own action distribution; SB3 has no
    temperature, so any positive temperature samples at the model's std). Temperature 0
    is greedy for every candidate.

    Args:
        model: anything with SB3's ``predict(observation, deterministic=...)``.
        obs_transform: maps a batch of env observations (dict with a leading batch axis)
            to what the model takes, e.g. ``lambda o: o["state"]``.
        name: how errors refer to this policy.
        action_dim: size of an action (default: from the model's ``action_space``, else 7).
    """

    def __init__(self, model, obs_transform: Callable[[dict], object] | None = None, name: str | None = None,
                 action_dim: int | None = None):
        if not callable(getattr(model, "predict", None)):
            raise TypeError(f"SB3Policy needs a model with a predict method, got {type(model).__name__}.")
        self.model, self.obs_transform = model, obs_transform
        self.name = name or f"sb3-{type(model).__name__}"
        if action_dim is None:
            shape = getattr(getattr(model, "action_space", None), "shape", None)
            action_dim = int(np.prod(shape)) if shape else ACTION_DIM
        self.action_dim = int(action_dim)

    def _predict(self, obs_batch, deterministic: bool) -> np.ndarray:
        n, dim = batch_size(obs_batch), self.action_dim
        model_obs = self.obs_transform(obs_batch) if self.obs_transform is not None else obs_batch
        actions, _ = self.model.predict(model_obs, deterministic=deterministic)
        return check_actions(np.asarray(actions).reshape(n, -1) if np.size(actions) == n * dim else actions,
                             (n, dim), self.name)

    def act(self, obs) -> np.ndarray:
        return self._predict(_batch_of_one(obs), deterministic=True)[0]

    def sample(self, obs_batch, temperature: float = 1.0) -> np.ndarray:
        return self._predict(obs_batch, deterministic=check_temperature(temperature) == 0)

    def reset(self) -> None:
        """SB3 feed-forward policies keep no episode state."""


class OpenVLAPolicy:
    """An OpenVLA-style checkpoint (``transformers``) as a Policy.

    The model must offer OpenVLA's ``predict_action(**inputs, unnorm_key=..., do_sample=...,
    temperature=...)`` returning a 7-D un-normalised action, and the processor must turn
    ``processor(prompt, image)`` into those inputs. OpenVLA's ``predict_action`` takes one
    observation at a time, so ``sample`` loops over the batch.

    Args:
        model: the loaded model.
        processor: the matching processor.
        unnorm_key: which dataset's action statistics un-normalise (OpenVLA: ``"bridge_orig"``).
        prompt_template: prompt with ``{instruction}`` (OpenVLA's default below).
        name: how errors refer to this policy.
    """

    PROMPT = "In: What action should the robot take to {instruction}?\nOut:"

    def __init__(self, model, processor, unnorm_key: str | None = None, prompt_template: str = PROMPT,
                 name: str = "openvla"):
        if not callable(getattr(model, "predict_action", None)):
            raise TypeError(f"OpenVLAPolicy needs a model with predict_action, got {type(model).__name__}.")
        if "{instruction}" not in prompt_template:
            raise ValueError(f"prompt_template must contain '{{instruction}}', got {prompt_template!r}.")
        self.model, self.processor = model, processor
        self.unnorm_key, self.prompt_template, self.name = unnorm_key, prompt_template, name

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike, unnorm_key: str | None = None, device: str = "cpu",
                        torch_dtype=None, **kwargs) -> "OpenVLAPolicy":
        """Loads model and processor from a local folder (no downloads; remote code in the folder).

        Point it at a real OpenVLA download, e.g. ``openvla/openvla-7b`` fetched with
        ``huggingface-cli download openvla/openvla-7b --local-dir <dir>``.

        Raises:
            FileNotFoundError: no such folder.
            ImportError: ``transformers`` is not installed (``pip install sitcom-gym[openvla]``).
        """
        import json

        path = Path(path)
        if not (path / "config.json").is_file():
            raise FileNotFoundError(f"No transformers checkpoint (config.json) in {path}.")
        try:
            import transformers
            from transformers.dynamic_module_utils import get_class_from_dynamic_module
        except ImportError as err:
            raise ImportError("OpenVLAPolicy needs transformers: pip install 'sitcom-gym[openvla]'.") from err
        auto_map = json.loads((path / "config.json").read_text()).get("auto_map", {})
        # OpenVLA registers under AutoModelForVision2Seq, which newer transformers renamed.
        ref = next((auto_map[k] for k in ("AutoModelForVision2Seq", "AutoModelForImageTextToText", "AutoModel")
                    if k in auto_map), None)
        if ref is not None:
            model_cls = get_class_from_dynamic_module(ref, str(path), local_files_only=True)
        else:
            model_cls = getattr(transformers, "AutoModelForVision2Seq", None) or transformers.AutoModelForImageTextToText
        load_kwargs = {"local_files_only": True, **({"torch_dtype": torch_dtype} if torch_dtype else {})}
        model = model_cls.from_pretrained(str(path), trust_remote_code=True, **load_kwargs).to(device).eval()
        processor = transformers.AutoProcessor.from_pretrained(str(path), trust_remote_code=True,
                                                               local_files_only=True)
        return cls(model, processor, unnorm_key=unnorm_key, **kwargs)

    def _one(self, obs: dict, do_sample: bool, temperature: float) -> np.ndarray:
        from PIL import Image

        import torch

        prompt = self.prompt_template.format(instruction=str(obs["instruction"]).lower())
        inputs = self.processor(prompt, Image.fromarray(np.asarray(obs["image"], dtype=np.uint8)))
        with torch.inference_mode():
            kwargs = {"do_sample": do_sample, **({"temperature": temperature} if do_sample else {})}
            action = self.model.predict_action(**inputs, unnorm_key=self.unnorm_key, **kwargs)
        if isinstance(action, torch.Tensor):
            action = action.detach().cpu().numpy()
        return check_actions(np.asarray(action).reshape(-1), (ACTION_DIM,), self.name)

    def act(self, obs: dict) -> np.ndarray:
        return self._one(obs, do_sample=False, temperature=0.0)

    def sample(self, obs_batch: dict, temperature: float = 1.0) -> np.ndarray:
        temperature = check_temperature(temperature)
        n = batch_size(obs_batch)
        rows = [self._one(_unbatch(obs_batch, i), temperature > 0, temperature) for i in range(n)]
        return check_actions(np.stack(rows) if rows else np.zeros((0, ACTION_DIM)), (n, ACTION_DIM), self.name)

    def reset(self) -> None:
        """OpenVLA is stateless between steps."""


def load_policy(name_or_path: str | os.PathLike, seed: int | None = None):
    """The shipped compact VLA by name (``"base"``, ``"sft"``) or a compact-VLA checkpoint path.

    Raises:
        ValueError: an unknown name, or a checkpoint that does not match the code.
        FileNotFoundError: a path that does not exist, or a shipped checkpoint missing from the install.
    """
    from .vla import VLAPolicy

    key = str(name_or_path)
    if key in SHIPPED:
        path = CHECKPOINT_DIR / SHIPPED[key]
        if not path.is_file():
            raise FileNotFoundError(f"The shipped {key!r} checkpoint is missing at {path}; rebuild it with "
                                    f"python -m sitcom_gym.trainers.vla_sft --config configs/vla_{key}.yaml.")
        return VLAPolicy.load(path, seed=seed)
    path = Path(key)
    if not path.exists():
        if path.suffix == "" and os.sep not in key:
            raise ValueError(f"Unknown policy {key!r}; use one of {sorted(SHIPPED)} or a checkpoint path.")
        raise FileNotFoundError(f"No policy checkpoint at {path}.")
    return VLAPolicy.load(path, seed=seed)
