"""Shared by the reliability tests: the benchmark scripts' case generators, loaded by path.

The benchmarks in ``benchmarks/`` hold the one implementation of each reliability check
(fuzz families, no-disturbance trials, fault injection); the tests run small samples of
them, the benchmarks the full counts.
"""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def load_benchmark(name: str):
    """Imports ``benchmarks/<name>.py`` as a module (once)."""
    key = f"sitcom_benchmarks_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]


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
