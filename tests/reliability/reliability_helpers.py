"""Shared by the reliability tests: the benchmark scripts' case generators, loaded by path.

The benchmarks in ``benchmarks/`` hold the one implementation of each reliability check
(fuzz families, no-disturbance trials, fault injection); the tests run small samples of
them, the benchmarks the full counts.
"""

from benchmark_loader import BENCHMARKS, load_benchmark  # noqa: F401  (re-exported)


def single_torch_thread():
    """Context manager: torch on one thread (tiny models; a second thread only spins on a busy machine)."""
    import contextlib

    import torch

    @contextlib.contextmanager
    def _ctx():
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    return _ctx()
