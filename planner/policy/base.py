"""The policy interface: every policy sees only the belief, its position, the proximity verdict,
the step counter and the target belief (its hypotheses inside the ``RewardModel``), never a world."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.math.lattice import HOVER_INDEX
from planner.math.occupancy import OccupancyGrid
from planner.math.target_belief import TargetBelief
from planner.policy.rewards import RewardModel


@dataclass(frozen=True)
class PolicyInput:
    belief: OccupancyGrid
    position_m: tuple[float, float]
    #: admissible first moves over ``action_set(hover)``: the proximity verdict AND the geofence
    mask: np.ndarray
    step: int
    steps: int
    #: start followed by every position reached so far (the current one last)
    history_m: tuple[tuple[float, float], ...]
    rng: np.random.Generator
    #: the target-location and presence belief (docs/model.md C.8); None: no target hypothesis
    target: TargetBelief | None = None


@dataclass(frozen=True)
class Choice:
    action: int  # index into action_set(hover); HOVER_INDEX = stay (hover / no admissible move)
    q: float | None = None
    n_evaluated: int = 0
    #: best Q per first move over ``action_set(hover)`` (None: inadmissible / pruned); () if none
    q_moves: tuple[float | None, ...] = ()


class Policy(ABC):
    """A pure function of its input (and its construction parameters)."""

    name: str = "policy"

    def __init__(self, model: RewardModel, hover: bool = False) -> None:
        self.model = model
        self.hover = hover

    @abstractmethod
    def choose(self, inp: PolicyInput) -> Choice: ...


def hover_choice() -> Choice:
    return Choice(HOVER_INDEX, None, 0)


def q_moves_of(q_actions: Sequence[float]) -> tuple[float | None, ...]:
    """Per-move Q values for a ``Decision``: a non-finite Q (inadmissible or pruned) becomes None."""
    return tuple(float(v) if math.isfinite(v) else None for v in q_actions)


__all__ = ["Choice", "Policy", "PolicyInput", "hover_choice", "q_moves_of"]
