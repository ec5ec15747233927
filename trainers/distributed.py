"""Launch a trainer as N data-parallel processes with torchrun, from Python.

The trainers join torchrun's process group themselves (:func:`sitcom_gym.trainers.common.start_run`:
gloo on the CPU, nccl on CUDA); this module only starts them, the way a shell would::

    python -m torch.distributed.run --standalone --nproc_per_node 2 -m sitcom_gym.trainers.dynamics ...

``--standalone`` runs the rendezvous on this machine on a free port, so several launches may run
side by side. Used by ``benchmarks.training_throughput`` and the data-parallel tests.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Mapping, Sequence


def torchrun_command(target: Sequence[str], args: Sequence[str] = (), processes: int = 2) -> list[str]:
    """The command line that starts ``processes`` copies of ``target`` under torchrun.

    Args:
        target: what each process runs: ``["-m", "package.module"]`` or ``["script.py", *its arguments]``.
        args: the arguments after ``target`` (the trainer's ``--field value`` pairs).
        processes: the number of processes (``--nproc_per_node``), >= 1.

    Raises:
        ValueError: ``processes`` < 1 or an empty ``target``.
    """
    if not isinstance(processes, int) or processes < 1:
        raise ValueError(f"processes must be an integer >= 1, got {processes!r}.")
    if not target:
        raise ValueError("target must name a module (['-m', name]) or a script to run.")
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(processes),
            *map(str, target), *map(str, args)]


def launch(target: Sequence[str], args: Sequence[str] = (), processes: int = 2, threads_per_process: int = 1,
           env: Mapping[str, str] | None = None, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Runs ``target`` as ``processes`` torchrun processes and waits for them; output is captured.

    Each process sees ``OMP_NUM_THREADS=threads_per_process`` (torchrun would otherwise set 1
    with a warning) and ``SITCOM_NO_PROGRESS=1`` (no progress bars in the captured output); a
    trainer sets its torch threads from its own ``num_threads`` field, which callers give the
    same value.

    Args:
        target, args, processes: see :func:`torchrun_command`.
        threads_per_process: OpenMP threads of each process, >= 1.
        env: the environment (default: this process's), before the two variables above.
        timeout: seconds before the launch is killed (``subprocess.TimeoutExpired``); None: no limit.

    Returns:
        The finished process (``returncode``, ``stdout``, ``stderr`` as text); a failed launch
        is not an error here, the caller reads its return code.
    """
    if not isinstance(threads_per_process, int) or threads_per_process < 1:
        raise ValueError(f"threads_per_process must be an integer >= 1, got {threads_per_process!r}.")
    full_env = {**(os.environ if env is None else env), "OMP_NUM_THREADS": str(threads_per_process),
                "SITCOM_NO_PROGRESS": "1"}
    return subprocess.run(torchrun_command(target, args, processes), capture_output=True, text=True, env=full_env,
                          timeout=timeout)
