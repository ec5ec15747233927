"""Shared by the reliability tests.

The scripts ``benchmarks/no_disturbance.py``, ``benchmarks/fault_injection.py`` and
``tests/reliability/fuzz_inputs.py`` hold the one implementation of each reliability check
(no-disturbance trials, fault injection, fuzz families); the tests run small samples of
them, the scripts the full counts.
"""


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
