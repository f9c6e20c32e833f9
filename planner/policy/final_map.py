"""The final map: the look-ahead's score first, then the map at the mission's end (docs/model.md E.12).

The discounted joint reward weights step k by gamma^k, so the detection reward still to be earned
from step k on is at most

    D_left(k) = w_d * sum_{j=k}^{T_M - 1} gamma^j        (P_D <= 1, 1 - P_e <= 1)

while the final map is measured at the end. From the first step at which D_left(k) is at most a
tolerance (``policy.final_map_tolerance``), no choice can move the detection part of the score by
more than that tolerance, and the planner spends the rest of the mission on the map with the
frontier rule (E.8), the best mapper of the baselines; before it, the look-ahead decides alone.
"""

from __future__ import annotations

from functools import lru_cache

from planner.policy.base import Choice, Policy, PolicyInput


def detection_left(k: int, steps: int, gamma: float, w_d: float) -> float:
    """D_left(k) (docs/model.md E.12): the most detection reward steps k..T_M-1 can add to the score."""
    return w_d * sum(gamma**j for j in range(k, steps))


@lru_cache(maxsize=64)
def settled_step(steps: int, gamma: float, w_d: float, tolerance: float) -> int:
    """The first step k with D_left(k) <= ``tolerance`` (``steps`` when it is never reached earlier)."""
    return next(k for k in range(steps + 1) if detection_left(k, steps, gamma, w_d) <= tolerance)


class FinalMap(Policy):
    """``score`` (the look-ahead) until the settled step (E.12), ``mapper`` from it on."""

    def __init__(self, score: Policy, mapper: Policy, gamma: float, tolerance: float) -> None:
        super().__init__(score.model, score.hover)
        self.score, self.mapper = score, mapper
        self.gamma, self.tolerance = gamma, tolerance
        self.name = score.name

    def settled(self, step: int, steps: int) -> bool:
        return step >= settled_step(steps, self.gamma, self.model.reward_cfg.w_d, self.tolerance)

    def choose(self, inp: PolicyInput) -> Choice:
        return (self.mapper if self.settled(inp.step, inp.steps) else self.score).choose(inp)


__all__ = ["FinalMap", "detection_left", "settled_step"]
