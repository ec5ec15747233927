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


def test_layer_profile_times_each_layer_and_method_and_counts_their_flops():
    import time

    class Slow:
        def wait(self):
            time.sleep(0.02)

    model = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(), torch.nn.Linear(16, 4))
    slow = Slow()
    x = torch.zeros(3, 8)

    def call():
        slow.wait()
        return model(x)

    total, rows = flops.layer_profile(model, call, repeats=3, methods=[("sleep", slow, "wait")])
    by_name = {name: (seconds, counted) for name, seconds, counted in rows}
    assert set(by_name) == {"0", "1", "2", "sleep", "(rest)"}
    assert by_name["0"][1] == 2 * 3 * 8 * 16 and by_name["2"][1] == 2 * 3 * 16 * 4 and by_name["1"][1] == 0
    assert 0.02 <= by_name["sleep"][0] <= total  # the method's own time, inside the call's
    assert abs(sum(seconds for seconds, _ in by_name.values()) - total) < 1e-9  # "(rest)" closes the sum
    assert "wait" not in vars(slow) and not model[0]._forward_hooks  # the method and the hooks are gone again
