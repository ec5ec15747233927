"""Dynamics-model stand-ins for tests: one that records batch sizes, one with known (point-mass) dynamics."""

import torch


class _Delegating(torch.nn.Module):
    """Hands every attribute it lacks (image size, state statistics, frame checks) to ``inner``."""

    def __init__(self, inner):
        super().__init__()
        self.inner = inner

    def __getattr__(self, name):
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(self.inner, name)


class CountingModel(_Delegating):
    """Delegates to ``inner``; ``batches`` lists the batch size of each ``step`` call."""

    def __init__(self, inner):
        super().__init__(inner)
        self.batches = []

    def step(self, frames, state, action, history=None):
        self.batches.append(frames.shape[0])
        return self.inner.step(frames, state, action, history)


class PointMassModel(_Delegating):
    """Known dynamics for planner tests: the frame stays, the state's first 6 entries move by the action's."""

    def step(self, frames, state, action, history=None):
        next_state = state.clone()
        next_state[:, :6] += action[:, :6]
        return frames, next_state
