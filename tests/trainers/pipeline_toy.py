"""A stand-in pipeline stage for tests/trainers/test_pipeline.py: cheap, resumable, observable.

``python -m pipeline_toy --config X`` concatenates its input files into ``out`` after ``steps``
steps; the step reached is saved in ``<out>.state`` after every step, so a killed run resumes
where it stopped. Every start appends ``{"out", "start", "pid"}`` to ``calls``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from sitcom_gym.atomic import atomic_write_text
from sitcom_gym.config import parse_config


@dataclasses.dataclass
class ToyConfig:
    """Concatenate input files into ``out`` in ``steps`` resumable steps."""

    inputs: tuple[str, ...] = ()
    out: str = "out.txt"
    steps: int = 3
    sleep: float = 0.0  # seconds per step
    calls: str = "calls.jsonl"
    touch_input: bool = False  # rewrite the first input during the run (an input changing under its stage)
    fail_at: int = -1  # raise at this step


def main(argv=None) -> None:
    cfg = parse_config(ToyConfig, argv)
    state = Path(cfg.out + ".state")
    start = int(state.read_text()) if state.exists() else 0
    with open(cfg.calls, "a") as fh:
        fh.write(json.dumps({"out": cfg.out, "start": start, "pid": os.getpid()}) + "\n")
    for step in range(start, cfg.steps):
        time.sleep(cfg.sleep)
        if step == cfg.fail_at:
            raise RuntimeError(f"toy failure at step {step}")
        if cfg.touch_input and step == 0:
            Path(cfg.inputs[0]).write_text("rewritten while the stage ran\n")
        atomic_write_text(state, str(step + 1))
    text = "".join(Path(p).read_text() for p in cfg.inputs)
    atomic_write_text(cfg.out, f"{cfg.steps} steps\n{text}")


if __name__ == "__main__":
    main()
