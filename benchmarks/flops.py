"""Arithmetic counts, the machine's matmul throughput and per-layer profiles, shared by the speed benchmarks.

A compute-bound batch cannot run faster than (FLOPs) / (matmul FLOP/s): these two numbers
turn a timing into a statement about the hardware. :func:`layer_profile` says which layers
keep a model from that floor.
"""

from __future__ import annotations

import collections
import time

import torch


def synchronize(device) -> None:
    """Waits for the work queued on ``device`` (a ``torch.device``): a timing must not end before it does."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    elif device.type == "mps":
        torch.mps.synchronize()


def matmul_gflops(size: int = 1024, repeats: int = 10, device=None) -> float:
    """Best-of-``repeats`` GFLOP/s of one square float32 matmul on ``device`` (default: the CPU, at the
    current torch thread count)."""
    device = torch.device("cpu") if device is None else torch.device(device)
    a, b = torch.randn(size, size, device=device), torch.randn(size, size, device=device)
    for _ in range(3):
        a @ b
    synchronize(device)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        synchronize(device)
        best = min(best, time.perf_counter() - t0)
    return 2 * size ** 3 / best / 1e9


def _counted(module: torch.nn.Module, fn):
    """``fn()`` under a FLOP counter, with ``module`` in train mode for the count (see :func:`count_flops`)."""
    from torch.utils.flop_counter import FlopCounterMode

    was_training = module.training
    module.train()
    try:
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            fn()
    finally:
        module.train(was_training)
    return counter


def count_flops(module: torch.nn.Module, fn) -> float:
    """FLOPs of ``fn()`` (matmuls, convolutions and attention; elementwise ops, norms and softmax
    are not counted), with ``module`` in train mode for the count: in eval mode PyTorch's fused
    transformer fast path runs, which the counter does not see. Both modes do the same
    arithmetic when dropout is 0, as in every model of this project."""
    return float(_counted(module, fn).get_total_flops())


def layer_profile(module: torch.nn.Module, fn, repeats: int = 10, methods=(), device=None) -> tuple[float, list]:
    """Where one call of ``fn()`` spends its time, layer by layer.

    Every leaf module of ``module`` is timed by forward hooks (wall clock, after synchronising
    ``device``), and so is each ``(label, owner, method name)`` of ``methods`` (work outside any
    module, such as a renderer); FLOPs are counted per leaf as :func:`count_flops` counts them.
    The call runs twice untimed first.

    Args:
        module: the model whose leaf modules are profiled.
        fn: one call of the model, e.g. ``lambda: model.step(frames, state, action)``.
        repeats: timed calls; the times are their means.
        methods: extra callables to time, as ``(label, owner, attribute name)``.
        device: the ``torch.device`` the model runs on (default: the CPU).

    Returns:
        ``(seconds per call, rows)``: rows ``(layer name, seconds per call, FLOPs per call)`` for
        every hooked layer and method, slowest first, then ``("(rest)", seconds, 0)``: the time of
        the call outside all of them (elementwise ops, reshapes, concatenations, Python).
    """
    device = torch.device("cpu") if device is None else torch.device(device)
    counts = _counted(module, fn).get_flop_counts()
    prefix = type(module).__name__
    leaves = {name: leaf for name, leaf in module.named_modules() if name and not list(leaf.children())}
    seconds, started = collections.defaultdict(float), {}

    def clock():
        synchronize(device)
        return time.perf_counter()

    def start(name):
        return lambda *_: started.__setitem__(name, clock())

    def stop(name):
        return lambda *_: seconds.__setitem__(name, seconds[name] + clock() - started[name])

    hooks = []
    for name, leaf in leaves.items():
        hooks += [leaf.register_forward_pre_hook(start(name)), leaf.register_forward_hook(stop(name))]
    replaced = []  # (owner, attribute name, its own value before, or None: the class's method showed)
    for label, owner, attr in methods:
        original = getattr(owner, attr)
        replaced.append((owner, attr, vars(owner).get(attr)))

        def timed(*args, _label=label, _original=original, **kwargs):
            t0 = clock()
            try:
                return _original(*args, **kwargs)
            finally:
                seconds[_label] += clock() - t0

        setattr(owner, attr, timed)
    try:
        for _ in range(2):
            fn()
        seconds.clear()
        total = 0.0
        for _ in range(repeats):
            t0 = clock()
            fn()
            total += clock() - t0
    finally:
        for hook in hooks:
            hook.remove()
        for owner, attr, before in reversed(replaced):
            if before is None:
                delattr(owner, attr)
            else:
                setattr(owner, attr, before)
    rows = [(name, t / repeats, float(sum(counts.get(f"{prefix}.{name}", {}).values())))
            for name, t in seconds.items()]
    rows.sort(key=lambda row: -row[1])
    rest = total / repeats - sum(row[1] for row in rows)
    return total / repeats, rows + [("(rest)", rest, 0.0)]
