"""Loads a script of ``benchmarks/`` as a module, so tests run small samples of it."""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name: str):
    """Imports ``benchmarks/<name>.py`` as a module (once), with ``benchmarks/`` importable as when it runs."""
    if str(BENCHMARKS) not in sys.path:  # scripts import their siblings (timing, flops, imagination_gap)
        sys.path.append(str(BENCHMARKS))
    key = f"sitcom_benchmarks_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]
