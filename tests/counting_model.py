"""A dynamics-model wrapper that records the batch size of every forward step (batching checks)."""

import torch


class CountingModel(torch.nn.Module):
    """Delegates to ``inner``; ``batches`` lists the batch size of each ``_step`` call."""

    def __init__(self, inner):
        super().__init__()
        self.inner, self.batches = inner, []

    def __getattr__(self, name):
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(self.inner, name)

    def _step(self, frames, state, action, clamp=True):
        self.batches.append(frames.shape[0])
        return self.inner._step(frames, state, action, clamp)
