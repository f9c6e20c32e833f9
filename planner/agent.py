"""The mission core shared by the offline simulator and the live daemon (docs/model.md E.4).

Pure and deterministic: the same mission, seed and measurements give the same decisions, so a live
flight reproduces the offline simulation step for step. Per step k (k = 0 .. T_M - 1)::

    d = agent.decide(proximity)     # proximity verdict at the current position (bool per action)
    agent.apply(d)                  # the vehicle flies to d.position_m
    rec = agent.observe(scan, stat) # scan + detector statistic at the new position; k += 1

Randomness comes only from the per-step generators of ``planner.random_streams`` (the
reproducibility contract): the epsilon draw uses ``step_rng(seed, STREAM_EPSILON, k)`` (one uniform
u; if u < eps(k) a uniform admissible move ``ok[rng.integers(len(ok))]``), the random baseline
``step_rng(seed, STREAM_POLICY, k)``.
Nothing else is hidden: ``checkpoint()`` / ``Agent.restore`` capture the whole state.

Initial scan (``policy.initial_scan``, docs/model.md E.4 option): the agent starts in phase ``initial``
and expects ``observe_initial(scan, stat)`` (or ``observe``) with the scan taken at the start point
before the first ``decide``. Its record has ``step = -1`` and the step counter stays 0. The offline
simulator and the radar plugin draw it from the step -1 streams (``measurement_rngs(seed, -1)``).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from planner.math.lattice import (
    ACTION_NAMES,
    HOVER_INDEX,
    SCAN_POSE_TOL_M,
    Lattice,
    action_offsets,
    action_set,
    destination,
    first_moves,
)
from planner.math.occupancy import OccupancyGrid, Scan, ScanError
from planner.math.target_belief import TargetBelief
from planner.mission import Mission
from planner.mission_policy import build_policy, reward_model
from planner.policy.base import PolicyInput
from planner.policy.target_step import planned_pd, target_step
from planner.random_streams import STREAM_EPSILON, STREAM_POLICY, step_rng

CHECKPOINT_VERSION = 1


def epsilon(step: int, steps: int) -> float:
    """eq. (eps): 0.8 for k < T_M/4, 0.4 for T_M/4 <= k < T_M/2, 0 otherwise (T_M = 13: 0..3, 4..6)."""
    if step < steps / 4.0:
        return 0.8
    if step < steps / 2.0:
        return 0.4
    return 0.0


@dataclass(frozen=True)
class Decision:
    """One policy decision at step ``step``: the action and where it leads."""

    step: int
    action: int  # index into action_set(hover); HOVER_INDEX = stay (hover / nothing admissible)
    action_name: str
    position_m: tuple[float, float]  # target lattice point
    q: float | None
    n_evaluated: int
    decision_time_s: float
    explored: bool  # random epsilon move
    #: best Q per first move over ``action_set(hover)`` (None: inadmissible, pruned or -inf); empty
    #: for an epsilon move and for the policies without Q values (the baselines)
    q_moves: tuple[float | None, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["position_m"] = list(self.position_m)
        d["q_moves"] = list(self.q_moves)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Decision:
        q_moves = tuple(None if v is None else float(v) for v in d.get("q_moves", ()))
        return Decision(**{**d, "position_m": tuple(d["position_m"]), "q_moves": q_moves})


@dataclass(frozen=True)
class StepRecord:
    """The per-step log record (one line of steps.jsonl)."""

    step: int  # -1 for the initial scan
    position_m: tuple[float, float]
    action: str | None
    action_index: int | None
    explored: bool
    q: float | None
    n_evaluated: int
    decision_time_s: float
    entropy_nats: float  # realised, after the update
    n_observed: int
    reward_map: float  # realised r_map of the mission's reward mode
    planned_pd: float  # P_D at the position with LOS on the MAP map before the update
    detector_statistic: float | None
    detected: bool | None  # Lambda > xi(P_FA*)
    #: the target belief after this step's update (docs/model.md C.8); None without a target prior
    p_present: float | None = None  # P(target present)
    target_map_m: list[float] | None = None  # the MAP location [x, y] (grid)
    target_std_m: float | None = None  # RMS distance of the location posterior from the MAP location
    p_error: float | None = None  # P_e of this step's detection decision, with the beliefs before it

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["position_m"] = list(self.position_m)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StepRecord:
        names = {f.name for f in fields(StepRecord)}
        known: dict[str, Any] = {k: v for k, v in d.items() if k in names}
        known["position_m"] = tuple(d["position_m"])
        return StepRecord(**known)


class Agent:
    """Belief, position, step counter and policy of one mission run (see the module docstring)."""

    def __init__(self, mission: Mission, seed: int) -> None:
        self.mission = mission
        self.seed = int(seed)
        self.model = reward_model(mission)
        self.policy = build_policy(mission, self.model)
        self.hover = mission.policy.hover
        self.actions = action_set(self.hover)
        self.lattice = Lattice(*mission.start_m)
        b = mission.belief
        self.belief = OccupancyGrid(
            mission.grid, mission.radar, clamp=b.clamp, paper_form=b.paper_form, explain_away=b.explain_away
        )
        self.step = 0
        self.records: list[StepRecord] = []
        #: the current lattice point as indices ``(i, j)`` of ``self.lattice`` (the start is (0, 0))
        self.cell: tuple[int, int] = (0, 0)
        self._history: list[tuple[int, int]] = [(0, 0)]
        self._phase = "initial" if mission.policy.initial_scan else "decide"
        self._mask: np.ndarray | None = None
        self._pending: Decision | None = None
        self._h_prev = self.belief.entropy()
        prior = mission.target_prior  # the mission's prior only: never a world's target
        self._target = None if prior is None else prior.belief(mission.grid)

    # --- state ---------------------------------------------------------------------------
    @property
    def position_m(self) -> tuple[float, float]:
        """The current lattice point in metres (grid frame)."""
        return self.lattice.point(*self.cell)

    @property
    def done(self) -> bool:
        return self.step >= self.mission.steps

    @property
    def phase(self) -> str:
        """``initial`` (awaiting the initial scan), ``decide``, ``move`` (decided), ``observe`` (moved)."""
        return self._phase

    @property
    def target_belief(self) -> TargetBelief | None:
        """The target location and presence belief (docs/model.md C.8); None: no target prior."""
        return self._target

    @property
    def awaiting_initial_scan(self) -> bool:
        return self._phase == "initial"

    @property
    def history_m(self) -> tuple[tuple[float, float], ...]:
        return tuple(self.lattice.point(i, j) for i, j in self._history)

    # --- the step ------------------------------------------------------------------------
    def first_move_mask(self, proximity: np.ndarray) -> np.ndarray:
        """Admissible first moves over ``action_set(hover)``: the proximity verdict (the true map,
        docs/model.md E.1) AND the MAP map AND the geofence. The MAP-map term is the daemon's safety rule
        (never command a move into or through a believed-occupied cell): without it a policy could
        pick a move the setpoint guard must refuse. Both simulator and daemon use this mask."""
        return first_moves(self.mission.grid, self.belief.map_hat(), *self.position_m, self.hover, proximity)

    def decide(self, proximity: np.ndarray) -> Decision:
        """Choose the next move (Algorithm 1 with the epsilon draw); may be called again before apply."""
        if self._phase == "initial":
            raise RuntimeError("the mission has initial_scan set: call observe_initial() first")
        if self._phase == "observe":
            raise RuntimeError("the last move has not been observed yet: call observe()")
        if self.done:
            raise RuntimeError(f"the mission is complete ({self.step} of {self.mission.steps} steps)")
        t0 = time.perf_counter()
        mask = self.first_move_mask(proximity)
        ok = np.flatnonzero(mask)
        explored = False
        q: float | None = None
        n_eval = 0
        q_moves: tuple[float | None, ...] = ()
        if len(ok) == 0:
            action = HOVER_INDEX
        else:
            if self.mission.policy.epsilon:
                rng = step_rng(self.seed, STREAM_EPSILON, self.step)
                explored = bool(rng.random() < epsilon(self.step, self.mission.steps))
            if explored:
                action = int(ok[rng.integers(len(ok))])
            else:
                inp = PolicyInput(
                    belief=self.belief,
                    position_m=self.position_m,
                    mask=mask,
                    step=self.step,
                    steps=self.mission.steps,
                    history_m=self.history_m,
                    rng=step_rng(self.seed, STREAM_POLICY, self.step),
                    target=self._target,
                )
                choice = self.policy.choose(inp)
                action, q, n_eval = choice.action, choice.q, choice.n_evaluated
                q_moves = choice.q_moves
        decision = Decision(
            step=self.step,
            action=action,
            action_name=ACTION_NAMES[action],
            position_m=destination(self.position_m, action),
            q=q,
            n_evaluated=n_eval,
            decision_time_s=time.perf_counter() - t0,
            explored=explored,
            q_moves=q_moves,
        )
        self._mask, self._pending, self._phase = mask, decision, "move"
        return decision

    def decide_external(self, proximity: np.ndarray, action: int) -> Decision:
        """The decision of an outside policy (the Gymnasium environment, docs/gym.md): ``action`` (an
        index into ``action_set(True)``) as given, no look-ahead and no epsilon draw (E.3 is the
        policy's business). The first-move mask (E.1) is kept, so ``apply`` still refuses a move it
        does not admit; the caller hovers instead (``HOVER_INDEX`` is always applicable)."""
        if self._phase in ("initial", "observe") or self.done:
            raise RuntimeError(f"decide_external() in phase {self._phase!r} at step {self.step}")
        if not 0 <= int(action) < len(ACTION_NAMES):
            raise ValueError(f"action = {action!r}: not an index of {list(ACTION_NAMES)}")
        a = int(action)
        decision = Decision(
            step=self.step,
            action=a,
            action_name=ACTION_NAMES[a],
            position_m=destination(self.position_m, a),
            q=None,
            n_evaluated=0,
            decision_time_s=0.0,
            explored=False,
        )
        self._mask, self._pending, self._phase = self.first_move_mask(proximity), decision, "move"
        return decision

    def apply(self, decision: Decision) -> tuple[float, float]:
        """Move to the decision's lattice point; a move the last verdict did not allow is refused."""
        if self._phase != "move" or self._mask is None:
            raise ValueError("apply() needs a decide() of this step first")
        if decision.step != self.step:
            raise ValueError(f"decision is for step {decision.step}, the agent is at step {self.step}")
        a = decision.action
        if a != HOVER_INDEX and not (0 <= a < len(self._mask) and self._mask[a]):
            raise ValueError(
                f"move {ACTION_NAMES[a] if 0 <= a < len(ACTION_NAMES) else a!r} from {self.position_m} "
                "is not admissible (proximity verdict / geofence)"
            )
        want = destination(self.position_m, a)
        if math.dist(want, decision.position_m) > 1e-9:
            raise ValueError(f"decision position {decision.position_m} does not match move {a} ({want})")
        di, dj = action_offsets(True)[a]
        self.cell = (self.cell[0] + di, self.cell[1] + dj)
        self._history.append(self.cell)
        self._phase = "observe"
        return self.position_m

    def _check_measurement(self, scan: Scan, detector_statistic: float | None) -> None:
        if detector_statistic is not None and not math.isfinite(detector_statistic):
            raise ScanError(f"detector statistic = {detector_statistic!r} is not finite")
        p = scan.pose
        x, y = self.position_m
        if not (math.isfinite(p.x_m) and math.isfinite(p.y_m)):
            raise ScanError(f"scan pose {p} is not finite")
        if math.hypot(p.x_m - x, p.y_m - y) > SCAN_POSE_TOL_M:
            raise ScanError(
                f"scan pose ({p.x_m:.3f}, {p.y_m:.3f}) m is more than {SCAN_POSE_TOL_M} m from the "
                f"agent's position ({x}, {y}) m"
            )

    def _record(self, scan: Scan, stat: float | None, decision: Decision | None, step: int) -> StepRecord:
        self._check_measurement(scan, stat)
        tb = self._target
        pd_plan = planned_pd(self.model, self.position_m, self.belief.logodds, tb)
        self.belief.update(scan)  # raises ScanError and leaves the belief unchanged on a bad scan
        h = self.belief.entropy()
        p_error = None
        if tb is not None:
            tb, p_error = target_step(self.model, self.position_m, pd_plan, self.belief.logodds, tb, stat)
            self._target = tb
        loc = None if tb is None else tb.map_location_m()
        rec = StepRecord(
            step=step,
            position_m=self.position_m,
            action=None if decision is None else decision.action_name,
            action_index=None if decision is None else decision.action,
            explored=False if decision is None else decision.explored,
            q=None if decision is None else decision.q,
            n_evaluated=0 if decision is None else decision.n_evaluated,
            decision_time_s=0.0 if decision is None else decision.decision_time_s,
            entropy_nats=h,
            n_observed=int(self.belief.observed.sum()),
            reward_map=float(self.model.r_map(h, self._h_prev)),
            planned_pd=pd_plan,
            detector_statistic=None if stat is None else float(stat),
            detected=None if stat is None else bool(stat > self.model.xi),
            p_present=None if tb is None else tb.p_present,
            target_map_m=None if loc is None else [loc[0], loc[1]],
            target_std_m=None if tb is None else tb.location_std_m(),
            p_error=p_error,
        )
        self._h_prev = h
        self.records.append(rec)
        return rec

    def observe_initial(self, scan: Scan, detector_statistic: float | None = None) -> StepRecord:
        """The scan at the start point before the first decision (``initial_scan``); record step -1."""
        if self._phase != "initial":
            raise RuntimeError("no initial scan expected (policy.initial_scan is off or it was taken)")
        rec = self._record(scan, detector_statistic, None, -1)
        self._phase = "decide"
        return rec

    def observe(self, scan: Scan, detector_statistic: float) -> StepRecord:
        """Update the belief with the scan at the reached point, log the step, advance k."""
        if self._phase == "initial":
            return self.observe_initial(scan, detector_statistic)
        if self._phase != "observe":
            raise RuntimeError("observe() needs decide() and apply() of this step first")
        rec = self._record(scan, detector_statistic, self._pending, self.step)
        self.step += 1
        self._phase, self._mask, self._pending = "decide", None, None
        return rec

    # --- persistence ---------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        """JSON-serialisable state; ``Agent.restore(mission, seed, data)`` continues bit-identically."""
        return {
            "version": CHECKPOINT_VERSION,
            "mission": self.mission.name,
            "seed": self.seed,
            "step": self.step,
            "phase": self._phase,
            "offset": list(self.cell),
            "history": [list(o) for o in self._history],
            "logodds": self.belief.logodds.tolist(),
            "observed": self.belief.observed.tolist(),
            "h_prev": self._h_prev,
            "mask": None if self._mask is None else self._mask.tolist(),
            "pending": None if self._pending is None else self._pending.as_dict(),
            "records": [r.as_dict() for r in self.records],
            "target": None if self._target is None else self._target.as_dict(),
        }

    @classmethod
    def restore(cls, mission: Mission, seed: int, data: dict[str, Any]) -> Agent:
        if data.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"checkpoint version {data.get('version')!r}, expected {CHECKPOINT_VERSION}")
        agent = cls(mission, seed)
        lo = np.asarray(data["logodds"], dtype=float)
        obs = np.asarray(data["observed"], dtype=bool)
        if lo.shape != mission.grid.shape or obs.shape != mission.grid.shape:
            raise ValueError(f"checkpoint belief has shape {lo.shape}, the mission grid {mission.grid.shape}")
        if data["phase"] not in ("initial", "decide", "move", "observe"):
            raise ValueError(f"checkpoint phase {data['phase']!r} is unknown")
        agent.belief.logodds = lo
        agent.belief.observed = obs
        agent.step = int(data["step"])
        agent._phase = data["phase"]
        agent.cell = (int(data["offset"][0]), int(data["offset"][1]))
        agent._history = [(int(i), int(j)) for i, j in data["history"]]
        agent._h_prev = float(data["h_prev"])
        agent._mask = None if data["mask"] is None else np.asarray(data["mask"], dtype=bool)
        agent._pending = None if data["pending"] is None else Decision.from_dict(data["pending"])
        agent.records = [StepRecord.from_dict(r) for r in data["records"]]
        saved = data.get("target")  # absent in a checkpoint of a version without the target belief
        if saved is not None:
            tb = TargetBelief.from_dict(saved)
            prior = agent._target
            if prior is None or tb.points_m.shape != prior.points_m.shape:
                n = 0 if prior is None else prior.n_hypotheses
                raise ValueError(f"checkpoint target belief: {tb.n_hypotheses} hypotheses, the mission {n}")
            agent._target = tb
        return agent
