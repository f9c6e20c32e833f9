"""Rollout with base heuristics beyond the look-ahead's horizon (docs/model.md E.11).

Bertsekas' rollout: a candidate first move is valued by a whole trajectory to the end of the mission
under the planner's own predictive model, and the UAV takes the first move of the best candidate.
The candidates (all from the current belief, never from the world):

- ``lookahead``: the look-ahead's best T_H-step plan (E.2), continued by the greedy base policy;
- ``greedy``: the greedy base policy (E.8) from here;
- ``sweep``: the sweep base policy (E.8) from here, on its own boustrophedon.

The model is the look-ahead's: option A's predicted entropy along the path (D.2, order-free, as
``RewardModel.predicted_entropy``), the detection reward of each position on the current beliefs
(D.5, one table per decision), the discount gamma, and the MAP map for every move after the first
(the first obeys the proximity verdict; a point with no admissible move stays in place). Since the
best of the candidates is taken, the chosen trajectory's model value is at least each base policy's
from the same state (the cost-improvement property of rollout).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.math.entropy import entropy_of_logodds, sigmoid
from planner.math.lattice import HOVER_INDEX, Lattice, LatticeMap, bfs_first_move, lattice_map
from planner.math.target_belief import TargetBelief
from planner.policy.baselines import sweep_path
from planner.policy.rewards import RewardModel, choose_first_within, hbar

#: candidate names in their tie-break order (the look-ahead's plan wins a tie)
CANDIDATES = ("lookahead", "greedy", "sweep")
SWEEP_LANE_STEPS = 3  # the sweep baseline's default lane spacing (``PolicyConfig.sweep_lane_steps``)
SWEEP_WINDOW = 6  # the sweep baseline's look-ahead window for its progress point


@dataclass
class _Path:
    """The incremental option-A state of one virtual path: summed mu per cell, H, the value so far."""

    m1: np.ndarray
    m0: np.ndarray
    hb: np.ndarray
    h: float
    value: float
    n: int  # rewards summed so far
    positions: list[tuple[float, float]]


class PathModel:
    """Option-A value of position sequences from one decision's beliefs (module docstring)."""

    def __init__(
        self, model: RewardModel, logodds: np.ndarray, target: TargetBelief | None, gamma: float
    ) -> None:
        self.model, self.gamma, self.target = model, gamma, target
        self.logodds = np.asarray(logodds, dtype=float)
        self.l = self.logodds.ravel()
        self.b = sigmoid(self.l)
        self.occ = self.l.reshape(model.grid.shape) > 0.0
        self._pd: dict[tuple[float, float], float] = {}
        self._mu: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def start(self) -> _Path:
        e = entropy_of_logodds(self.l)
        n = len(self.l)
        return _Path(np.zeros(n), np.zeros(n), e, float(e.sum()), 0.0, 0, [])

    def pd(self, pts: Sequence[tuple[float, float]]) -> list[float]:
        """The detection reward of each point (D.5), computed once per point and decision."""
        new = [p for p in dict.fromkeys(pts) if p not in self._pd]
        if new:
            vals = self.model.planned_detection(
                [self.model.position(*p) for p in new], self.logodds, self.target
            )
            self._pd.update(zip(new, (float(v) for v in vals), strict=True))
        return [self._pd[p] for p in pts]

    def _cells(self, p: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = self._mu.get(p)
        if out is None:
            pos = self.model.position(*p)
            mu1, mu0, _ = self.model.visible_mu(pos, self.occ)
            out = (pos.cells, mu1, mu0)
            self._mu[p] = out
        return out

    def trial(self, path: _Path, p: tuple[float, float]) -> tuple[float, np.ndarray]:
        """(H after a visit to ``p``, the new per-cell expected entropies of its footprint)."""
        cells, mu1, mu0 = self._cells(p)
        new = hbar(self.l[cells], self.b[cells], path.m1[cells] + mu1, path.m0[cells] + mu0, self.model.clamp)
        return path.h + float((new - path.hb[cells]).sum()), new

    def visit(self, path: _Path, p: tuple[float, float]) -> None:
        """Append ``p`` to ``path`` (in place) and add its discounted reward."""
        h, new = self.trial(path, p)
        cells, mu1, mu0 = self._cells(p)
        path.m1[cells] += mu1
        path.m0[cells] += mu0
        path.hb[cells] = new
        r = float(self.model.reward(h, path.h, self.pd([p])[0]))
        path.value += self.gamma**path.n * r
        path.h, path.n = h, path.n + 1
        path.positions.append(p)

    def value(self, pts: Sequence[tuple[float, float]]) -> float:
        """sum_j gamma^j r_j along ``pts`` (the look-ahead's Q of that sequence)."""
        path = self.start()
        for p in pts:
            self.visit(path, p)
        return path.value


class RolloutContext:
    """The lattice of the mission (anchored at its start) and the base policies' virtual moves."""

    def __init__(self, pm: PathModel, start_m: tuple[float, float], root_mask: np.ndarray) -> None:
        self.pm = pm
        self.start_m = start_m
        self.lattice = Lattice(*start_m)
        self.lat: LatticeMap = lattice_map(pm.model.grid, pm.occ, start_m)
        self.root_mask = np.asarray(root_mask, dtype=bool)[:4]

    def node(self, p: tuple[float, float]) -> int | None:
        return self.lat.index.get(self.lattice.index(*p))

    def moves(self, k: int, first: bool) -> np.ndarray:
        nb = self.lat.neighbours[k]
        return np.where(self.root_mask, nb, -1) if first else nb

    def greedy(self, path: _Path, here: tuple[float, float], n: int, first: bool) -> None:
        """``n`` greedy steps (best immediate model reward, lexicographic ties) appended to ``path``."""
        pm = self.pm
        for _ in range(n):
            k = self.node(here)
            cand = [] if k is None else [int(q) for q in self.moves(k, first) if q >= 0]
            first = False
            if not cand:
                pm.visit(path, here)  # nothing admissible: stay (as the search's fallback)
                continue
            pts = [(float(self.lat.xs[q]), float(self.lat.ys[q])) for q in cand]
            pds = pm.pd(pts)
            r = [
                float(pm.model.reward(pm.trial(path, p)[0], path.h, d)) for p, d in zip(pts, pds, strict=True)
            ]
            here = pts[choose_first_within(r)]
            pm.visit(path, here)

    def sweep(self, history_m: Sequence[tuple[float, float]], n: int) -> _Path:
        """``n`` steps of the sweep baseline (``baselines.Sweep``) on the MAP map, from the history."""
        pm = self.pm
        seq = sweep_path(pm.model.grid, self.start_m, SWEEP_LANE_STEPS)
        m = len(seq)

        def point(i: int) -> tuple[int, int]:
            if m == 1:
                return seq[0]
            r = i % (2 * m - 2)
            return seq[r] if r < m else seq[2 * m - 2 - r]

        def advance(ptr: int, p: tuple[float, float]) -> int:
            off = self.lattice.index(*p)
            for i in range(ptr + 1, ptr + 1 + SWEEP_WINDOW):
                if point(i) == off:
                    return i
            return ptr

        ptr = 0
        for p in history_m[1:]:
            ptr = advance(ptr, p)
        path = pm.start()
        here = history_m[-1]
        for step in range(n):
            k = self.node(here)
            nxt = None
            if k is not None:
                mask = self.root_mask if step == 0 else self.lat.neighbours[k] >= 0
                nxt = self._sweep_move(k, ptr, point, m, mask)
            here = here if nxt is None else (float(self.lat.xs[nxt]), float(self.lat.ys[nxt]))
            pm.visit(path, here)
            ptr = advance(ptr, here)
        return path

    def _sweep_move(
        self, here: int, ptr: int, point: Callable[[int], tuple[int, int]], m: int, mask: np.ndarray
    ) -> int | None:
        """The lattice node of the sweep baseline's next move (``Sweep.choose`` on the MAP map)."""
        lat, grid = self.lat, self.pm.model.grid
        for i in range(ptr + 1, ptr + 2 * m):
            goal = lat.index.get(point(i))
            if goal is None or goal == here:
                continue
            if self.pm.occ[grid.index(float(lat.xs[goal]), float(lat.ys[goal]))]:
                continue
            found = bfs_first_move(lat, here, mask, _is(goal))
            if found is not None:
                nb = int(lat.neighbours[here][found[0]])
                return nb
        ok = np.flatnonzero(mask)
        return None if len(ok) == 0 else int(lat.neighbours[here][ok[0]])


def _is(goal: int) -> Callable[[int], bool]:
    def test(node: int) -> bool:
        return int(node) == goal

    return test


def rollout_choice(
    pm: PathModel,
    position_m: tuple[float, float],
    history_m: Sequence[tuple[float, float]],
    root_mask: np.ndarray,
    plan_m: Sequence[tuple[float, float]],
    remaining: int,
) -> tuple[str, list[tuple[float, float]], dict[str, float]]:
    """(the best candidate's name, its trajectory, every candidate's model value) over ``remaining``
    steps; ``plan_m``: the look-ahead's best plan (its first point is the look-ahead's move)."""
    ctx = RolloutContext(pm, history_m[0] if history_m else position_m, root_mask)
    paths = {}
    look = pm.start()
    for p in list(plan_m)[:remaining]:
        pm.visit(look, p)
    if look.n < remaining:
        ctx.greedy(
            look, look.positions[-1] if look.positions else position_m, remaining - look.n, look.n == 0
        )
    paths["lookahead"] = look
    g = pm.start()
    ctx.greedy(g, position_m, remaining, True)
    paths["greedy"] = g
    paths["sweep"] = ctx.sweep(history_m if history_m else (position_m,), remaining)
    values = {k: paths[k].value for k in CANDIDATES}
    best = CANDIDATES[choose_first_within([values[k] for k in CANDIDATES])]
    return best, paths[best].positions, values


def first_action(
    position_m: tuple[float, float], nxt: tuple[float, float], actions: Sequence[tuple[float, float]]
) -> int:
    """The index of the move from ``position_m`` to ``nxt`` (HOVER_INDEX when it stays)."""
    d = (nxt[0] - position_m[0], nxt[1] - position_m[1])
    for i, a in enumerate(actions):
        if math.isclose(a[0], d[0], abs_tol=1e-9) and math.isclose(a[1], d[1], abs_tol=1e-9):
            return i
    return HOVER_INDEX
