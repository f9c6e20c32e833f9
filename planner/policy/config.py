"""Policy and reward parameters (the ``policy`` section of a mission file, docs/model.md D and E)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

PolicyName = Literal["lookahead", "greedy", "sweep", "random", "frontier", "fixed"]
POLICY_NAMES: tuple[str, ...] = ("lookahead", "greedy", "sweep", "random", "frontier", "fixed")


class RewardConfig(BaseModel):
    """r = w_map * r_map(H) + w_d * P_D (docs/model.md D.3).

    ``scaled`` (default): r_map = H_ref / H; ``paper_raw``: 1 / H; ``linear``: 1 - H / H_ref;
    ``gain``: (H_prev - H) / H_ref per step. H_ref = N_cells ln 2.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    mode: Literal["scaled", "paper_raw", "linear", "gain"] = Field("scaled", description="r_map (D.3)")
    w_map: float = Field(1.0, ge=0, description="weight of the mapping reward")
    w_d: float = Field(1.0, ge=0, description="weight of the detection reward P_D")
    continuation: Literal["none", "rollout"] = Field(
        "none",
        description="look-ahead beyond T_H: none (the paper) or rollout: the first move of the best of "
        "the plan + greedy, greedy and sweep trajectories to the mission end under the model (E.11)",
    )


class PolicyConfig(BaseModel):
    """Which policy flies the mission and its parameters (docs/model.md E)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: PolicyName = Field("lookahead", description="the policy: look-ahead (E.2) or a baseline (E.8)")
    horizon: int = Field(4, ge=1, le=12, description="T_H")
    gamma: float = Field(0.89, ge=0.0, le=1.0, description="discount of the look-ahead (E.2)")
    hover: bool = Field(False, description="hover is a fifth action (E.1)")
    epsilon: bool = Field(False, description="exploration schedule of eq. (eps)")
    reward: RewardConfig = RewardConfig()
    predicted: Literal["A", "B"] = Field("A", description="predicted belief: A expected-LLR, B plug-in")
    plugin: Literal["mean", "map"] = Field("mean", description="option B: q_l = b_l or 1{b_l > 0.5}")
    trajectory: str | None = Field(
        None, validate_default=True, description="fixed policy: T1 | T2 | T3 | a trajectory file"
    )
    truncate_horizon: bool = Field(False, description="the horizon ends at T_M (E.2)")
    initial_scan: bool = Field(False, description="scan at p_0 before k = 0 (E.4)")
    search: Literal["levels", "brute"] = Field(
        "levels", description="look-ahead search: exact speed-ups (E.5) or the brute-force reference"
    )
    prune: bool = Field(True, description="branch-and-bound (exact)")
    los_prior: float | None = Field(
        None,
        gt=0.0,
        lt=1.0,
        description="belief detection: occupancy probability of a never-observed cell in the expected "
        "LOS (D.5); null: its belief b = 0.5",
    )
    detection: Literal["belief", "paper"] = Field(
        "belief",
        description="detection reward: belief = 1 - P_e with expected LOS over the target belief (D.5); "
        "paper = P_D with LOS on the MAP map, known target, P1 = 1",
    )
    final_map_tolerance: float | None = Field(
        None,
        gt=0.0,
        description="look-ahead: from the first step at which the detection reward left to earn, "
        "w_d sum_{j>=k} gamma^j, is at most this, fly the frontier rule for the final map (E.12); "
        "null: the look-ahead to the end (the paper)",
    )
    sweep_lane_steps: int = Field(3, ge=1, description="sweep: lane spacing in 1 m moves")
    frontier_unknown: float = Field(
        0.2, gt=0.0, lt=0.5, description="frontier: a cell is unknown while b in (u, 1 - u)"
    )

    @field_validator("trajectory")
    @classmethod
    def _trajectory_for_fixed(cls, v: str | None, info: ValidationInfo) -> str | None:
        if info.data.get("name") == "fixed" and not v:
            raise ValueError("policy 'fixed' needs a trajectory (T1 | T2 | T3 | a trajectory file)")
        return v

    @property
    def label(self) -> str:
        """The policy's name in reports and tables: ``fixed:T1`` for a fixed trajectory, else the name."""
        return self.name if self.name != "fixed" else f"fixed:{Path(self.trajectory or '').stem}"


#: The look-ahead defaults of docs/model.md E.10 (``lookahead_preset("default")``): belief-aware
#: detection (D.5) with the target belief, horizon and discount chosen by the evaluation there.
DEFAULT_HORIZON = 6
DEFAULT_GAMMA = 0.89
DEFAULT_LOS_PRIOR = 0.2
DEFAULT_FINAL_MAP_TOLERANCE = 0.01


def lookahead_preset(
    preset: Literal["default", "paper"], *, epsilon: bool, hover: bool = False
) -> PolicyConfig:
    """The look-ahead of a preset: ``paper`` = Algorithm 1 as the paper states it (T_H = 4,
    gamma = 0.89, H_ref/H + P_D with LOS on the MAP map, known target, P1 = 1: docs/model.md E.2,
    D.1); ``default`` = the belief-aware look-ahead (docs/model.md E.10)."""
    if preset == "paper":
        return PolicyConfig(
            name="lookahead", horizon=4, gamma=0.89, epsilon=epsilon, hover=hover, detection="paper"
        )
    if preset == "default":
        return PolicyConfig(
            name="lookahead",
            horizon=DEFAULT_HORIZON,
            gamma=DEFAULT_GAMMA,
            epsilon=epsilon,
            hover=hover,
            detection="belief",
            los_prior=DEFAULT_LOS_PRIOR,
            final_map_tolerance=DEFAULT_FINAL_MAP_TOLERANCE,
        )
    raise ValueError(f"preset = {preset!r}: not 'default' or 'paper'")
