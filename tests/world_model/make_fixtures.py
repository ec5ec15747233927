"""Writes ``fixtures/shipped_outputs.npz``: what each shipped dynamics checkpoint predicts on a tiny
fixed input, one step and a short unroll (``test_checkpoints.py`` compares the checkpoints with it).

    .venv/bin/python tests/world_model/make_fixtures.py

Rerun it only when a shipped checkpoint is replaced on purpose: the file is the guard that a change
of the code leaves the shipped models' outputs as they were.
"""

from pathlib import Path

import numpy as np
import torch

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "shipped_outputs.npz"
# The conv kernels split their sums by thread, so the last float bits depend on the thread count:
# the fixture is made and checked at this count, whatever the caller had set.
FIXTURE_THREADS = 2
HORIZON = 3


def fixture_inputs(size: int = 64):
    """Two start frames (a bright square on grey), their states, ``HORIZON`` actions each and a history."""
    frames = np.full((2, size, size, 3), 110, np.uint8)
    frames[0, 20:30, 12:22] = (230, 120, 40)
    frames[1, 36:44, 40:52] = (40, 200, 90)
    states = np.array([[0.25, 0.0, 0.16, 0.0, 0.0, 0.0, 1.0], [0.32, 0.08, 0.07, 0.0, 0.0, 0.3, 0.2]], np.float32)
    rng = np.random.default_rng(0)
    actions = (rng.uniform(-1, 1, (2, HORIZON, 7)) * np.r_[[0.04] * 3, [0.2] * 3, [1.0]]).astype(np.float32)
    history = rng.normal(0, 0.01, (2, 17)).astype(np.float32)
    return frames, states, actions, history


def shipped_outputs(model) -> dict:
    """``model``'s one step and ``HORIZON``-step unroll from :func:`fixture_inputs`: the states and the
    frames' row and column sums (float32, exact up to the CPU's float kernels), the step's frames as uint8."""
    from sitcom_gym.world_model.dynamics import unroll

    frames, states, actions, history = fixture_inputs(model.image_size)
    x = model.frames_to_tensor(frames)
    state, history = torch.from_numpy(states), torch.from_numpy(history)
    threads = torch.get_num_threads()
    torch.set_num_threads(FIXTURE_THREADS)
    try:
        with torch.no_grad():
            step_frames, step_state = model.step(x, state, torch.from_numpy(actions[:, 0]), history)
            unroll_frames, unroll_states = unroll(model, x, state, torch.from_numpy(actions), history=history)
    finally:
        torch.set_num_threads(threads)
    return {"step_state": step_state.numpy(), "step_row_sums": step_frames.sum(-1).numpy(),
            "step_column_sums": step_frames.sum(-2).numpy(), "step_pixels": model.tensor_to_frames(step_frames),
            "unroll_states": unroll_states.numpy(), "unroll_row_sums": unroll_frames.sum(-1).numpy(),
            "unroll_column_sums": unroll_frames.sum(-2).numpy()}


def main() -> None:
    from sitcom_gym.catalog import SHIPPED_WORLD_MODELS
    from sitcom_gym.world_model.dynamics import load_packaged

    arrays = {f"{name}/{key}": value for name in SHIPPED_WORLD_MODELS
              for key, value in shipped_outputs(load_packaged(name)).items()}
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **arrays)
    print(f"{FIXTURE}: {len(arrays)} arrays, {FIXTURE.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
