"""The learned reward ``reward="learned"``: a ranker on perceived features of each candidate.

Per candidate it reads :func:`~sitcom_gym.planning.perceived.perception_features` (the
object head's source and target estimates on the start and final frames, the final
proprio state, the plan's gripper commands, the frame's sharpness and the perceived task
reward's terms) and outputs one score, in the units of the task reward, and the logit that the
candidate holds the source. A small MLP, trained (``python -m sitcom_gym.trainers.reward_ranker``)
on planning candidate sets of the shipped policy, rendered and imagined, to order each set like
the simulator's task reward. ``reward="learned"`` scores with the task reward's formula on the
perceived state and the grasp head's flag (:class:`RankerReward`, ``scoring="formula"``);
``scoring="mlp"`` is the MLP's own score (the trainer's validation metrics and the agreement
experiments read it).

The checkpoint is self-contained: it holds the object head's weights it was trained with,
the feature names, the frame size and the instructions it knows.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
from torch import nn

from sitcom_gym.catalog import SHIPPED_REWARD_RANKER, shipped_checkpoint
from sitcom_gym.checkpoint_io import load_checkpoint

from .base import Rollouts

CHECKPOINT_KIND = "sitcom_reward_ranker"
DEFAULT_RANKER = shipped_checkpoint(SHIPPED_REWARD_RANKER)


@dataclasses.dataclass
class RankerConfig:
    """Architecture and input contract of :class:`RewardRanker` (stored in every checkpoint)."""

    features: tuple[str, ...] = ()  # perceived.feature_names(), the columns of perceived.perception_features
    instructions: tuple[str, ...] = ()
    image_size: int = 64
    hidden: int = 64
    layers: int = 2
    set_context: bool = True  # also read each feature minus its mean over the candidate set
    dropout: float = 0.0
    grasp_head: bool = False  # a second output, trained to tell grasped candidates (an auxiliary task)

    def validate(self) -> None:
        if not self.features or not self.instructions:
            raise ValueError("RankerConfig needs its feature names and the instructions it was trained on.")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"RankerConfig.dropout must be in [0, 1), got {self.dropout}.")
        if self.hidden < 1 or self.layers < 1:
            raise ValueError(f"RankerConfig.hidden and layers must be >= 1, got {self.hidden}, {self.layers}.")


class RewardRanker(nn.Module):
    """(S, n, F) candidate features -> (S, n) scores (task-reward units)."""

    def __init__(self, config: RankerConfig):
        super().__init__()
        config.validate()
        self.config = config
        width = len(config.features) * (2 if config.set_context else 1)
        layers, size = [], width
        for _ in range(config.layers):
            layers += [nn.Linear(size, config.hidden), nn.GELU()]
            layers += [nn.Dropout(config.dropout)] if config.dropout else []
            size = config.hidden
        self.mlp = nn.Sequential(*layers, nn.Linear(size, 2 if config.grasp_head else 1))
        self.register_buffer("feature_mean", torch.zeros(len(config.features)))
        self.register_buffer("feature_std", torch.ones(len(config.features)))
        self.register_buffer("reward_mean", torch.zeros(()))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self._score(self.outputs(features))

    def scores_and_grasp_logits(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One pass: the (..., n) scores of :meth:`forward` and the (..., n) grasp logits.

        Raises:
            ValueError: the ranker has no grasp head.
        """
        if not self.config.grasp_head:
            raise ValueError("This ranker has no grasp head (RankerConfig.grasp_head).")
        out = self.outputs(features)
        return self._score(out), out[..., 1]

    def _score(self, out: torch.Tensor) -> torch.Tensor:
        return out[..., 0] + self.reward_mean

    def outputs(self, features: torch.Tensor) -> torch.Tensor:
        """(..., n, 1 or 2): the centred score, and the grasp logit with ``config.grasp_head``."""
        x = (features - self.feature_mean) / self.feature_std
        if self.config.set_context:
            x = torch.cat([x, x - x.mean(-2, keepdim=True)], -1)
        return self.mlp(x)

    def checkpoint_state(self, locator_state: dict, **extra) -> dict:
        config = dataclasses.asdict(self.config)
        config["features"], config["instructions"] = list(config["features"]), list(config["instructions"])
        return {"kind": CHECKPOINT_KIND, "config": config, "model": self.state_dict(), "locator": locator_state,
                **extra}


def load_reward_ranker(path: str | Path):
    """Loads a ranker checkpoint: ``(model, locator, state)``.

    Checkpoints written before the feature set and residual options were removed name
    ``feature_set: "base"`` (and no residual): they load as they are.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a checkpoint of another kind, or one whose features this code does not compute.
    """
    from sitcom_gym.config import make_config

    from .perceived import ObjectLocator, feature_names

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No reward-ranker checkpoint at {path} (train one with "
                                f"python -m sitcom_gym.trainers.reward_ranker).")
    state = load_checkpoint(path, expected_kind=CHECKPOINT_KIND)
    values = dict(state["config"])
    removed = {k: values.pop(k) for k in ("feature_set", "residual") if k in values}
    if removed.get("feature_set", "base") != "base" or removed.get("residual"):
        raise ValueError(f"Checkpoint {path} was trained with {removed}, options this code no longer has (only the "
                         f"base features, no residual); retrain the ranker.")
    config = make_config(RankerConfig, values)
    locator = ObjectLocator.from_state_dict(state["locator"])
    expected = feature_names()
    if tuple(config.features) != expected:
        raise ValueError(f"Checkpoint {path} was trained on other features than this code computes "
                         f"({len(config.features)} vs {len(expected)}); retrain the ranker.")
    model = RewardRanker(config)
    model.load_state_dict(state["model"])
    if locator.image_size != config.image_size:
        raise ValueError(f"Checkpoint {path}: ranker frame size {config.image_size} but its locator reads "
                         f"{locator.image_size}.")
    return model.eval(), locator, state


RANKER_SCORINGS = ("formula", "mlp")


def formula_scores(p, grasp_logits) -> np.ndarray:
    """``scoring="formula"``: the task reward's formula on a decision's perceived state (the resting
    source pooled over its frames), with the candidates whose grasp logit is above 0 holding the
    source.

    Args:
        p: the decision's :class:`~.perceived.Perception`.
        grasp_logits: (n,) the ranker's grasp-head outputs.

    Returns:
        (n,) float64 scores.
    """
    from .perceived import formula_score, perceived_state

    return formula_score(p.spec, perceived_state(p, pooled=True, grasped=np.asarray(grasp_logits) > 0))


class RankerReward:
    """``reward="learned"``: scores candidates with a trained :class:`RewardRanker`.

    Reads only the start observation, the final frames and proprio states, and the plan's
    actions (never the simulator). All candidates' frames go through the object head in
    one batch.

    Args:
        checkpoint: a ``reward_ranker`` checkpoint (default: the shipped one).
        scoring: ``"formula"``: the task reward's formula on the perceived state (the resting
            source pooled over the decision's frames, :func:`~.perceived.pooled_resting_source`),
            with the ranker's grasp head telling which candidates hold the source; ``"mlp"``:
            the ranker's own score.

    Raises:
        ValueError: an unknown ``scoring``, or ``"formula"`` with a ranker that has no grasp head.
    """

    def __init__(self, checkpoint: str | Path | None = None, scoring: str = "formula"):
        if scoring not in RANKER_SCORINGS:
            raise ValueError(f"RankerReward scoring must be one of {RANKER_SCORINGS}, got {scoring!r}.")
        self.checkpoint = Path(checkpoint) if checkpoint is not None else DEFAULT_RANKER
        self.model, self.locator, _ = load_reward_ranker(self.checkpoint)
        if scoring == "formula" and not self.model.config.grasp_head:
            raise ValueError(f"The ranker {self.checkpoint} has no grasp head (RankerConfig.grasp_head) for "
                             f"scoring='formula'; use scoring='mlp'.")
        self.scoring = scoring
        self.image_size = self.model.config.image_size

    def to(self, device) -> "RankerReward":
        """Moves the ranker and its object locator to ``device`` (a ``torch.device``)."""
        self.model.to(device)
        self.locator.to(device)
        return self

    def _rows(self, features: np.ndarray) -> torch.Tensor:
        """(1, n, F) feature rows on the ranker's device."""
        return torch.from_numpy(features)[None].to(next(self.model.parameters()).device)

    def perceive(self, rollouts: Rollouts):
        """The decision's :class:`~.perceived.Perception` and its (n, F) feature rows."""
        from .perceived import perceive, perception_features

        instruction = rollouts.initial_obs.get("instruction") if isinstance(rollouts.initial_obs, dict) else None
        if instruction not in self.model.config.instructions:
            raise ValueError(f"The learned reward ({self.checkpoint.name}) was trained on the instructions "
                             f"{list(self.model.config.instructions)}, not {instruction!r}.")
        p = perceive(rollouts, self.locator, who="The learned reward")
        return p, perception_features(p)

    def features(self, rollouts: Rollouts) -> np.ndarray:
        """(n, F) the ranker's input rows of a decision's candidates."""
        return self.perceive(rollouts)[1]

    def grasp_flags(self, features: np.ndarray) -> np.ndarray:
        """(n,) bool: the grasp head's call on each candidate of (n, F) feature rows (logit > 0).

        Raises:
            ValueError: the ranker has no grasp head.
        """
        return self.grasp_logits(features) > 0

    @torch.no_grad()
    def grasp_logits(self, features: np.ndarray) -> np.ndarray:
        """(n,) the grasp head's logits for (n, F) feature rows.

        Raises:
            ValueError: the ranker has no grasp head.
        """
        if not self.model.config.grasp_head:
            raise ValueError(f"The ranker {self.checkpoint} has no grasp head (RankerConfig.grasp_head).")
        return self.model.scores_and_grasp_logits(self._rows(features))[1][0].cpu().numpy()

    @torch.no_grad()
    def score(self, rollouts: Rollouts) -> np.ndarray:
        p, features = self.perceive(rollouts)
        if self.scoring == "mlp":
            return self.model(self._rows(features))[0].double().cpu().numpy()
        return formula_scores(p, self.grasp_logits(features))


# ---------------------------------------------------------------------- how a scorer ranks candidate sets
def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation (NaN when either side is constant)."""
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def agreement_metrics(oracle_sets, scored_sets, clear_gap: float = 0.05) -> dict:
    """How a scorer's picks compare with the oracle's, over decisions.

    Args:
        oracle_sets, scored_sets: per decision, the oracle's and the scorer's (n,) scores.
        clear_gap: oracle best-minus-worst above which a decision counts as clear.

    Returns:
        ``decisions``, ``agreement`` (the scorer's pick is one of the oracle's best),
        ``chance``, ``clear`` (number of clear decisions) and on those ``clear_agreement``,
        ``clear_chance``, ``gap_closed`` (fraction of the oracle's best-minus-worst gap the
        pick recovers; random: ~0.5), ``clear_near_best`` (the pick's oracle score is within
        ``clear_gap`` of the best: the pick is as good as the best up to a near-tie),
        ``decisive`` (the clear decisions whose oracle best leads the runner-up by more than
        ``clear_gap``) with ``decisive_agreement`` on those, and ``spearman`` (mean over decisions).
    """
    rows = [(np.asarray(o, np.float64), np.asarray(s, np.float64)) for o, s in zip(oracle_sets, scored_sets)]

    def agree(o, s):
        return o[int(np.argmax(s))] >= o.max() - 1e-9

    def chance(rs):
        return float(np.mean([np.mean(o >= o.max() - 1e-9) for o, _ in rs])) if rs else float("nan")

    clear = [(o, s) for o, s in rows if o.max() - o.min() > clear_gap]
    decisive = [(o, s) for o, s in clear if len(o) > 1 and o.max() - np.sort(o)[-2] > clear_gap]
    mean = (lambda xs: float(np.mean(xs)) if len(xs) else float("nan"))
    ranks = [spearman(o, s) for o, s in rows]
    return {"decisions": len(rows), "agreement": mean([agree(o, s) for o, s in rows]), "chance": chance(rows),
            "clear": len(clear), "clear_agreement": mean([agree(o, s) for o, s in clear]),
            "clear_chance": chance(clear),
            "gap_closed": mean([(o[int(np.argmax(s))] - o.min()) / (o.max() - o.min()) for o, s in clear]),
            "clear_near_best": mean([o[int(np.argmax(s))] >= o.max() - clear_gap for o, s in clear]),
            "decisive": len(decisive), "decisive_agreement": mean([agree(o, s) for o, s in decisive]),
            "spearman": float(np.nanmean(ranks)) if np.isfinite(ranks).any() else float("nan")}
