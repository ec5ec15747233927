"""benchmarks/flops.py: counted FLOPs and the machine's matmul throughput."""

import torch

from benchmarks import flops


def test_a_linear_layer_counts_two_flops_per_multiply_add_and_keeps_its_mode():
    layer = torch.nn.Linear(8, 4).eval()
    x = torch.zeros(3, 8)
    assert flops.count_flops(layer, lambda: layer(x)) == 2 * 3 * 8 * 4
    assert not layer.training  # counted in train mode, handed back in eval mode


def test_matmul_throughput_is_positive():
    assert flops.matmul_gflops(size=64, repeats=2) > 0
