"""Arithmetic counts and the machine's matmul throughput, shared by the speed benchmarks.

A compute-bound batch cannot run faster than (FLOPs) / (matmul FLOP/s): these two numbers
turn a timing into a statement about the hardware.
"""

from __future__ import annotations

import time

import torch


def matmul_gflops(size: int = 1024, repeats: int = 10) -> float:
    """Best-of-``repeats`` GFLOP/s of one square float32 matmul at the current torch thread count."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(3):
        a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * size ** 3 / best / 1e9


def count_flops(module: torch.nn.Module, fn) -> float:
    """FLOPs of ``fn()`` (matmuls, convolutions and attention; elementwise ops, norms and softmax
    are not counted), with ``module`` in train mode for the count: in eval mode PyTorch's fused
    transformer fast path runs, which the counter does not see. Both modes do the same
    arithmetic when dropout is 0, as in every model of this project."""
    from torch.utils.flop_counter import FlopCounterMode

    was_training = module.training
    module.train()
    try:
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            fn()
    finally:
        module.train(was_training)
    return float(counter.get_total_flops())
