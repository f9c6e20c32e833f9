"""One step of the target belief (docs/model.md C.8): the planned P_D and P_e of the scan, then Bayes.

Used by the agent after each scan; pure (the reward model holds only geometry caches).
"""

from __future__ import annotations

import numpy as np

from planner.math.target_belief import TargetBelief, error_probability
from planner.math.target_belief import update as update_target
from planner.policy.rewards import RewardModel


def planned_pd(
    model: RewardModel, position_m: tuple[float, float], logodds: np.ndarray, target: TargetBelief | None
) -> float:
    """P_D planned at ``position_m`` before the scan: ``paper`` (or no target) with LOS on the MAP map,
    ``belief`` E[P_D | present] with the expected LOS (D.5)."""
    here = model.position(*position_m)
    lo = np.asarray(logodds, dtype=float)
    if target is None or model.detection == "paper":
        return float(model.detection_reward([here], lo > 0.0)[0])
    return float(model.expected_pd([here], model.los_occupancy(lo), target)[0])


def target_step(
    model: RewardModel,
    position_m: tuple[float, float],
    pd_planned: float,
    logodds_after: np.ndarray,
    target: TargetBelief,
    stat: float | None,
) -> tuple[TargetBelief, float]:
    """(the belief after the statistic ``stat`` at ``position_m``, P_e of the step's detection).

    P_e = (1 - P_D) P1 + P_FA* P0 with the planned P_D and the presence before the scan; the
    likelihoods use lambda of each hypothesis' distance and P_LOS on the map updated with this scan's
    radar returns (the radar scan and the detector noise are independent given the map)."""
    p_error = error_probability(pd_planned, model.pfa, target.p_present)
    if stat is None:
        return target, p_error
    rays = model.target_rays(*position_m)
    p_clear = model.los_probability(*position_m, model.los_occupancy(logodds_after))
    return update_target(target, float(stat), rays.lam, model.link.n_samples, p_clear), p_error
