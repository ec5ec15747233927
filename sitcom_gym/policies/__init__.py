"""sitcom_gym.policies: the policy protocol, adapters (callable, SB3, OpenVLA), the compact VLA and
:func:`make_policy`, the one factory the SITCOM wrapper and ``sitcom-eval`` build policies with.

Names load lazily so ``import sitcom_gym.policies`` stays cheap (no torch until a model is used).
"""

from importlib import import_module

_EXPORTS = {
    "Policy": "protocol", "stack_observations": "protocol", "check_actions": "protocol",
    "CallablePolicy": "adapters", "SB3Policy": "adapters", "OpenVLAPolicy": "adapters", "load_policy": "adapters",
    "VLAPolicy": "vla", "VLAConfig": "vla", "CompactVLA": "vla",
    "make_policy": "factory", "RandomPolicy": "factory", "POLICY_NAMES": "factory",
    "ActionTokenizer": "tokenizer", "WordTokenizer": "tokenizer",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
