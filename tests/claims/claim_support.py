"""What the claim tests share: their seeds, the stored fixtures, paired episodes and broken models.

Seeds: every seed here is a validation seed (90000-99999) outside the ranges that
docs/history/method-details.md lists as seen by a choice of a shipped checkpoint or setting
(94000-94023, 96000-96055 and the others). The planning claims' margins were set from a pilot on
other validation seeds (90000-90015) before these ran.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).resolve().parent / "fixtures"
WORLD_MODEL_FIXTURE = FIXTURES / "world_model_heldout.npz"
RANKER_FIXTURE = FIXTURES / "ranker_candidate_sets.npz"

# The planning claims' episodes (StackGreenOnYellow) and the fixtures' episodes: disjoint ranges.
PLANNING_SEEDS = tuple(range(94100, 94124))
WORLD_MODEL_FIRST_SEED = 94200
RANKER_FIRST_SEED = {"rendered": 94300, "imagined": 94400}

# A decision is "clear" when the oracle's best and worst candidates differ by more than this
# (RESULTS' learned-reward section and experiments.reward_agreement use the same gap).
CLEAR_GAP = 0.05

# Table 1's planner setting (n=5, l=10, T=1, the whole plan executed).
PLAN = {"num_candidates": 5, "horizon": 10, "temperature": 1.0, "execute": "plan"}


# ---------------------------------------------------------------------- paired episodes
def _episode(spec_dict: dict) -> dict:
    """One evaluation episode of the runner (module level, so a spawned worker can import it)."""
    from sitcom_gym.eval.methods import EpisodeSpec
    from sitcom_gym.eval.runner import run_episode

    result, _ = run_episode(EpisodeSpec.from_dict(spec_dict))
    return {"seed": result["spec"]["seed"], "success": result["success"],
            "partial_success": result["partial_success"], "return": result["return"]}


class EpisodePool:
    """Runs evaluation episodes (``sitcom_gym.eval.runner.run_episode``) on up to two processes and
    keeps each arm's results, so arms shared by several tests (SFT) run once.

    An episode's result is a function of its spec alone (the runner seeds everything from it), so
    the process that runs it does not change it.
    """

    def __init__(self, task: str, seeds, workers: int | None = None):
        self.task, self.seeds = task, tuple(seeds)
        self.workers = workers or max(1, min(2, os.cpu_count() or 1))
        self._pool = None
        self._arms: dict[str, list[dict]] = {}

    def results(self, name: str, **spec) -> list[dict]:
        """The episodes of arm ``name`` (``EpisodeSpec`` fields ``spec``) over :attr:`seeds`, in seed order."""
        if name not in self._arms:
            from sitcom_gym.eval.methods import EpisodeSpec

            specs = [EpisodeSpec(task=self.task, seed=seed, **spec).to_dict() for seed in self.seeds]
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
            self._arms[name] = list(self._pool.map(_episode, specs))
        return self._arms[name]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def paired_gap(arm: list[dict], baseline: list[dict], field: str) -> tuple[float, float]:
    """Mean over episodes of ``arm[field] - baseline[field]`` (same seeds) and its paired standard error."""
    if [r["seed"] for r in arm] != [r["seed"] for r in baseline]:
        raise ValueError("The two arms ran on different seeds.")
    diff = np.array([float(a[field]) - float(b[field]) for a, b in zip(arm, baseline)])
    return float(diff.mean()), float(diff.std(ddof=1) / np.sqrt(len(diff)))


# ---------------------------------------------------------------------- broken world models
BROKEN_KINDS = ("reinitialised", "permuted")


def broken_world_model(kind: str):
    """The shipped world model broken on purpose, for negative controls.

    Args:
        kind: ``"reinitialised"``: its architecture with fresh (seeded) weights and the shipped
            buffers (state statistics, background frame): an untrained model, which copies its
            input frame up to the arm it paints; ``"permuted"``: every weight tensor's entries
            shuffled (seeded), so the weights keep their values and scale but not their meaning.

    Raises:
        ValueError: an unknown kind.
    """
    import torch

    from sitcom_gym.world_model import build_dynamics_model, load_packaged

    if kind not in BROKEN_KINDS:
        raise ValueError(f"kind must be one of {BROKEN_KINDS}, got {kind!r}.")
    model = load_packaged("finetuned")
    parameters = dict(model.named_parameters())
    if kind == "reinitialised":
        torch.manual_seed(0)
        fresh = build_dynamics_model(model.config)
        state = fresh.state_dict()
        state.update({k: v for k, v in model.state_dict().items() if k not in parameters})
        fresh.load_state_dict(state)
        return fresh.eval()
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in parameters.values():
            flat = p.flatten()
            p.copy_(flat[torch.randperm(flat.numel(), generator=generator)].reshape(p.shape))
    return model.eval()


def save_world_model(model, path: Path) -> Path:
    """Writes ``model`` as a dynamics checkpoint (what ``EpisodeSpec.world_model`` names); returns ``path``."""
    from sitcom_gym.checkpoint_io import save_checkpoint

    save_checkpoint(path, model.checkpoint_state())
    return path


# ---------------------------------------------------------------------- fixtures
def load_heldout_episodes(path: Path = WORLD_MODEL_FIXTURE):
    """The world-model fixture's episodes as ``world_model.data.EpisodeArrays`` (recorded from reset)."""
    from sitcom_gym.world_model.data import EpisodeArrays

    with np.load(path) as data:
        ends = np.cumsum(data["steps"])
        starts = ends - data["steps"]
        images, states, actions = data["images"], data["states"], data["actions"]
        names = [str(n) for n in data["names"]]
    arrays = EpisodeArrays([], [], [], [], [])
    for i, (start, end) in enumerate(zip(starts, ends)):
        # frames and states hold one more entry per episode than actions (the state after the last action)
        arrays.images.append(images[start + i:end + i + 1])
        arrays.states.append(states[start + i:end + i + 1])
        arrays.actions.append(actions[start:end])
        arrays.names.append(names[i])
        arrays.success.append(False)
    return arrays


def load_candidate_sets(path: Path = RANKER_FIXTURE) -> dict:
    """The ranker fixture's decisions: ``{kind: [(oracle scores (n,), Rollouts), ...]}`` for ``kind`` in
    ``"rendered"`` and ``"imagined"``, each Rollouts holding only what a reward reads on a robot."""
    from sitcom_gym.planning.base import Rollouts

    out: dict = {}
    with np.load(path) as data:
        for kind in ("rendered", "imagined"):
            get = {k: data[f"{kind}/{k}"] for k in ("instruction", "initial_image", "initial_state", "actions",
                                                    "final_images", "final_states", "states", "oracle")}
            rows = []
            for i in range(len(get["oracle"])):
                instruction = str(get["instruction"][i])
                n = len(get["oracle"][i])
                rollouts = Rollouts(
                    initial_obs={"image": get["initial_image"][i], "state": get["initial_state"][i],
                                 "instruction": instruction},
                    actions=get["actions"][i], states=get["states"][i],
                    final_obs={"image": get["final_images"][i], "state": get["final_states"][i],
                               "instruction": [instruction] * n})
                rows.append((get["oracle"][i].astype(np.float64), rollouts))
            out[kind] = rows
    return out
