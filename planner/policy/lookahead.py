"""Algorithm 1: exhaustive finite-horizon look-ahead (docs/model.md E.2) with the exact speed-ups of E.5.

For every admissible action sequence a_0..a_{T_H-1} (first move: the proximity verdict; deeper
moves: the MAP map; geofence always; a node with no admissible move hovers in place)

    Q(seq) = sum_{j=0}^{T_H-1} gamma^j r_{k+j+1}

and the UAV executes the first action of the best sequence. Ties: ``rewards.choose_first_within``.

``search`` (the default engine) evaluates the prefix tree level by level with numpy instead of a
Python DFS; it is exact, and uses

1. the prefix tree: each node's reward is computed once, from its parent's incremental state;
2. per-position caches: footprint, mu1/mu0 (the episode), P_D with LOS on the MAP map (the decision);
3. incremental entropy: H_child = H_parent + sum over the new footprint of (Hbar_child - Hbar_parent),
   with *strong* cells (saturated by one visit) costing a gather instead of two logarithms;
4. memoisation (option A): node entropies are computed once per distinct multiset of visited
   positions, and nodes with the same (multiset, current position) share their whole subtree, whose
   best discounted return is computed once by a backward max over the levels (the prefix returns
   of the merged nodes differ and stay separate);
5. branch-and-bound: a state is dropped when its best prefix return plus the bound of E.5,
   ``sum_t gamma^t [w_map r_map(max(H_floor, H_node - dH_max)) + w_d Pmax_D]``, is below a lower
   bound (the return of the greedy roll-out) by more than ``Q_TOL`` (strict), so every sequence
   whose Q is within ``Q_TOL`` of the optimum survives and the argmax and tie-break are unchanged.
   dH_max is the node's entropy above its floor over the cells within R_max + r of its position
   (a superset of the footprints reachable in r steps); Pmax_D the best P_D within r steps.
   Only for the modes whose r_map decreases with H (not ``gain``).

The tables of one decision (items 1-3 and the bounds of 5) are ``search_tables.DecisionTables``.

``brute_force`` is the reference: it enumerates every sequence with ``planner.math.lattice`` and
recomputes each node's predicted entropy from scratch on the whole grid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.math.entropy import entropy_of_logodds
from planner.math.lattice import HOVER_INDEX, action_set, move_admissible
from planner.math.target_belief import TargetBelief
from planner.policy.base import Choice, Policy, PolicyInput, hover_choice, q_moves_of
from planner.policy.rewards import Q_TOL, PositionData, RewardModel, choose_first_within
from planner.policy.rollout import PathModel, first_action, rollout_choice
from planner.policy.search_tables import DecisionTables

_PACK_BITS = 62  # pack a sorted multiset into one int64 while P**T stays below 2**62


@dataclass(frozen=True)
class SearchResult:
    action: int  # index into action_set(hover); HOVER_INDEX when no first move is admissible
    q: float | None  # Q of the chosen action
    q_actions: tuple[float, ...]  # best Q per first action (-inf: inadmissible or pruned)
    n_evaluated: int  # node rewards evaluated (distinct multisets for option A)
    n_pruned: int = 0
    #: the positions of a best sequence of the chosen action (its first point is the move's)
    plan_m: tuple[tuple[float, float], ...] = ()


def _hover_result(n_actions: int) -> SearchResult:
    return SearchResult(HOVER_INDEX, None, tuple([-math.inf] * n_actions), 0, 0)


Plan = tuple[tuple[float, float], ...]


def _finish(
    q_actions: np.ndarray, n_eval: int, n_pruned: int, plan: Callable[[int], Plan] | None = None
) -> SearchResult:
    a = choose_first_within(q_actions)
    plan_m: Plan = ()
    if plan is not None:
        plan_m = plan(a)
    return SearchResult(a, float(q_actions[a]), tuple(float(v) for v in q_actions), n_eval, n_pruned, plan_m)


def _plan_of(
    s: DecisionTables, levels: Sequence[tuple[np.ndarray, ...]], vals: list[np.ndarray], action: int
) -> tuple[tuple[float, float], ...]:
    """A best sequence of first action ``action``: from the root, at each level the first edge within
    ``Q_TOL`` of the best discounted return of the current state's subtree."""
    out: list[tuple[float, float]] = []
    state = 0
    for t, (e_s, e_a, st_inv, _r, e_q) in enumerate(levels):
        sel = np.flatnonzero(e_a == action) if t == 0 else np.flatnonzero(e_s == state)
        if len(sel) == 0 or not np.isfinite(vals[t][sel]).any():
            break
        k = int(sel[choose_first_within(vals[t][sel])])
        q = int(e_q[k])
        out.append((float(s.xs[q]), float(s.ys[q])))
        state = int(st_inv[k])
        if state < 0:
            break
    return tuple(out)


def _pack(sorted_rows: np.ndarray, base: int) -> np.ndarray:
    t = sorted_rows.shape[1]
    if t * math.log2(max(base, 2)) < _PACK_BITS:
        pows = base ** np.arange(t, dtype=np.int64)
        out: np.ndarray = (sorted_rows * pows[None, :]).sum(axis=1)
        return out
    _, inv = np.unique(sorted_rows, axis=0, return_inverse=True)
    return np.asarray(inv, dtype=np.int64).ravel()


def _segment_max(values: np.ndarray, seg: np.ndarray, n: int) -> np.ndarray:
    """max of ``values`` per segment id ``seg`` (sorted, every id 0..n-1 present)."""
    starts = np.flatnonzero(np.concatenate([[True], seg[1:] != seg[:-1]]))
    out: np.ndarray = np.maximum.reduceat(values, starts)
    if len(out) != n:  # pragma: no cover - every kept state has at least one edge (fallback)
        raise AssertionError("segment ids are not contiguous")
    return out


def _backward(
    levels: Sequence[tuple[np.ndarray, ...]], n_act: int, gamma: float
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Backward pass over the levels (e_s, e_a, st_inv, r_e, e_q): the best discounted return of each
    state's subtree (leaves have no future; a pruned child, st_inv < 0, is -inf); returns the best Q
    per first action and every level's edge values (for ``_plan_of``)."""
    T = len(levels)
    V = np.zeros(int(levels[-1][2].max()) + 1)
    q_actions = np.full(n_act, -math.inf)
    vals: list[np.ndarray] = [np.zeros(0)] * T
    for t in range(T, 0, -1):
        e_s, e_a, st_inv, r_e, _ = levels[t - 1]
        child_v = np.where(st_inv >= 0, V[np.maximum(st_inv, 0)], -math.inf)
        val = gamma ** (t - 1) * r_e + child_v
        vals[t - 1] = val
        if t > 1:
            V = _segment_max(val, e_s, int(e_s.max()) + 1)
        else:
            q_actions[e_a] = val
    return q_actions, vals


def _greedy_rollout(s: DecisionTables, gamma: float) -> float:
    """Return of the greedy path (best immediate reward first): a lower bound on max Q."""
    model = s.model
    M1, M0, Hb = s.M1_root[None].copy(), s.M0_root[None].copy(), s.Hb_root[None].copy()
    H = np.array([s.H_root])
    pos, total = 0, 0.0
    for t in range(s.T):
        row = s.root[0] if t == 0 else s.nxt[pos]
        cand = row[row >= 0]
        Hc, st = s.expand(np.zeros(len(cand), dtype=np.int64), cand, M1, M0, Hb, H, True)
        r = model.reward(Hc, H[0], s.pd[cand])
        k = choose_first_within(r)
        total += gamma**t * float(r[k])
        assert st is not None
        M1, M0, Hb = st[0][k : k + 1], st[1][k : k + 1], st[2][k : k + 1]
        H = Hc[k : k + 1]
        pos = int(cand[k])
    return total


def search(
    model: RewardModel,
    logodds: np.ndarray,
    position_m: tuple[float, float],
    mask: np.ndarray,
    horizon: int,
    gamma: float,
    hover: bool = False,
    prune: bool = True,
    target: TargetBelief | None = None,
) -> SearchResult:
    """The optimised exact search (see the module docstring); ``target``: the target belief (D.5)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return _hover_result(len(mask))
    s = DecisionTables(model, logodds, position_m, mask, horizon, hover, target)
    if model.predicted == "B":
        return _search_plugin(s, gamma)
    T, P = horizon, s.n_pos
    use_bb = prune and model.monotone_map_reward and T >= 3
    if use_bb:
        lower = _greedy_rollout(s, gamma)
        masks, pdmax, hmin, h_floor = s.bound_tables()
        wm, wd = model.reward_cfg.w_map, model.reward_cfg.w_d
    # level-0 state: the root
    ms_M1, ms_M0, ms_Hb = s.M1_root[None], s.M0_root[None], s.Hb_root[None]
    ms_H = np.array([s.H_root])
    st_pos = np.zeros(1, dtype=np.int64)
    st_ms = np.zeros(1, dtype=np.int64)
    st_S = np.zeros((1, 0), dtype=np.int64)
    st_best = np.zeros(1)
    levels: list[tuple[np.ndarray, ...]] = []
    n_eval = n_pruned = 0
    for t in range(1, T + 1):
        rows = s.root if t == 1 else s.nxt[st_pos]
        e_s, e_a = np.nonzero(rows >= 0)
        e_q = rows[e_s, e_a]
        S_child = np.sort(np.concatenate([st_S[e_s], e_q[:, None]], axis=1), axis=1)
        _, ms_first, ms_inv = np.unique(_pack(S_child, P), return_index=True, return_inverse=True)
        ms_inv = ms_inv.ravel()
        _, st_first, st_inv = np.unique(ms_inv * P + e_q, return_index=True, return_inverse=True)
        st_inv = st_inv.ravel()
        keep_state = t < T
        pm = st_ms[e_s[ms_first]]
        Hc, states = s.expand(pm, e_q[ms_first], ms_M1, ms_M0, ms_Hb, ms_H, keep_state)
        n_eval += len(ms_first)
        r_e = model.reward(Hc[ms_inv], ms_H[st_ms[e_s]], s.pd[e_q])
        c_pos, c_ms, c_S = e_q[st_first], ms_inv[st_first], S_child[st_first]
        if use_bb and keep_state:
            assert states is not None
            c_best = np.full(len(st_first), -math.inf)
            np.maximum.at(c_best, st_inv, st_best[e_s] + gamma ** (t - 1) * r_e)
            above = np.maximum(states[2][c_ms] - hmin[None, :], 0.0)
            ub = c_best.copy()
            H_node = Hc[c_ms]
            for j in range(1, T - t + 1):
                dh = np.einsum("nu,nu->n", above, masks[j][c_pos])
                h_lb = np.maximum(h_floor, H_node - dh)
                ub += gamma ** (t + j - 1) * (wm * model.r_map(h_lb, h_lb) + wd * pdmax[j][c_pos])
            keep = ub >= lower - Q_TOL
            n_pruned += int((~keep).sum())
            new_index = np.where(keep, np.cumsum(keep) - 1, -1)
            st_inv = new_index[st_inv]
            c_pos, c_ms, c_S, st_best = c_pos[keep], c_ms[keep], c_S[keep], c_best[keep]
        levels.append((e_s, e_a, st_inv, r_e, e_q))
        if keep_state:
            assert states is not None
            ms_M1, ms_M0, ms_Hb = states
            ms_H = Hc
            st_pos, st_ms, st_S = c_pos, c_ms, c_S
            if len(st_pos) == 0:  # pragma: no cover - the greedy path always survives
                raise AssertionError("branch-and-bound pruned every state")
    q_actions, vals = _backward(levels, s.n_act, gamma)
    return _finish(q_actions, n_eval, n_pruned, lambda a: _plan_of(s, levels, vals, a))


def _search_plugin(s: DecisionTables, gamma: float) -> SearchResult:
    """Option B: every node carries its own predicted log-odds on U (order matters, no memo)."""
    model = s.model
    L = model.clamp
    loc = {i: np.searchsorted(s.U, p.cells) for i, p in s.pdata.items()}
    n_u = len(s.U)
    Ls = s.flat[s.U][None, :].copy()
    Es = entropy_of_logodds(Ls)
    Hs = np.array([s.H_root])
    st_pos = np.zeros(1, dtype=np.int64)
    levels = []
    n_eval = 0
    for t in range(1, s.T + 1):
        rows = s.root if t == 1 else s.nxt[st_pos]
        e_s, e_a = np.nonzero(rows >= 0)
        e_q = rows[e_s, e_a]
        n_e = len(e_s)
        Lc = Ls[e_s] if t < s.T else np.empty((n_e, n_u))
        Ec = Es[e_s] if t < s.T else np.empty((n_e, n_u))
        Hc = np.empty(n_e)
        for q in np.unique(e_q):
            sel = np.flatnonzero(e_q == q)
            li = loc[int(q)]
            lp = Ls[e_s[sel]][:, li]
            lnew = np.clip(lp + model.plugin_llr(s.pdata[int(q)], lp), -L, L)
            enew = entropy_of_logodds(lnew)
            Hc[sel] = Hs[e_s[sel]] + (enew - Es[e_s[sel]][:, li]).sum(axis=1)
            if t < s.T:
                Lc[sel[:, None], li[None, :]] = lnew
                Ec[sel[:, None], li[None, :]] = enew
        n_eval += n_e
        r_e = model.reward(Hc, Hs[e_s], s.pd[e_q])
        levels.append((e_s, e_a, np.arange(n_e), r_e, e_q))
        Ls, Es, Hs, st_pos = Lc, Ec, Hc, e_q
    q_actions, vals = _backward(levels, s.n_act, gamma)
    return _finish(q_actions, n_eval, 0, lambda a: _plan_of(s, levels, vals, a))


def brute_force(
    model: RewardModel,
    logodds: np.ndarray,
    position_m: tuple[float, float],
    mask: np.ndarray,
    horizon: int,
    gamma: float,
    hover: bool = False,
    target: TargetBelief | None = None,
) -> SearchResult:
    """Reference: every admissible sequence, each node's entropy recomputed on the whole grid."""
    mask = np.asarray(mask, dtype=bool)
    actions = action_set(hover)
    if not mask.any():
        return _hover_result(len(actions))
    grid = model.grid
    occ = np.asarray(logodds) > 0.0
    h0 = model.entropy(logodds)
    best = np.full(len(actions), -math.inf)
    plans: dict[int, tuple[tuple[float, float], ...]] = {}
    count = [0]

    def pd_at(p: PositionData) -> float:
        return float(model.planned_detection([p], logodds, target)[0])

    def rec(
        pos: tuple[float, float], path: list[PositionData], depth: int, first: int, g: float, h_prev: float
    ) -> None:
        if depth == horizon:
            if g > best[first]:  # the first best sequence in lexicographic order
                best[first] = g
                plans[first] = tuple((q.x_m, q.y_m) for q in path)
            return
        if depth == 0:
            cands = [a for a in range(len(actions)) if mask[a]]
        else:
            cands = [a for a, (dx, dy) in enumerate(actions) if move_admissible(grid, occ, *pos, dx, dy)]
        if not cands:
            cands = [HOVER_INDEX]
        for a in cands:
            dx, dy = (0.0, 0.0) if a == HOVER_INDEX else actions[a]
            nxt = (pos[0] + dx, pos[1] + dy)
            p = model.position(*nxt)
            new_path = [*path, p]
            h = model.predicted_entropy(logodds, new_path)
            count[0] += 1
            r = float(model.reward(h, h_prev, pd_at(p)))
            rec(nxt, new_path, depth + 1, a if depth == 0 else first, g + gamma**depth * r, h)

    rec(position_m, [], 0, -1, 0.0, h0)
    return _finish(best, count[0], 0, lambda a: plans.get(a, ()))


class Lookahead(Policy):
    """Receding-horizon look-ahead (Algorithm 1 without the epsilon draw, which the agent makes)."""

    name = "lookahead"

    def __init__(
        self,
        model: RewardModel,
        hover: bool = False,
        horizon: int = 4,
        gamma: float = 0.89,
        truncate_horizon: bool = False,
        engine: str = "levels",
        prune: bool = True,
    ) -> None:
        super().__init__(model, hover)
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.horizon = horizon
        self.gamma = gamma
        self.truncate_horizon = truncate_horizon
        self.engine = engine
        self.prune = prune

    def horizon_at(self, step: int, steps: int) -> int:
        return max(1, min(self.horizon, steps - step)) if self.truncate_horizon else self.horizon

    def choose(self, inp: PolicyInput) -> Choice:
        if not inp.mask.any():
            return hover_choice()
        T = self.horizon_at(inp.step, inp.steps)
        lo = inp.belief.logodds
        if self.engine == "brute":
            res = brute_force(self.model, lo, inp.position_m, inp.mask, T, self.gamma, self.hover, inp.target)
        else:
            res = search(
                self.model, lo, inp.position_m, inp.mask, T, self.gamma, self.hover, self.prune, inp.target
            )
        action = res.action
        remaining = inp.steps - inp.step
        if self.rollout and remaining >= 2 and res.plan_m:
            pm = PathModel(self.model, lo, inp.target, self.gamma)
            _, traj, _ = rollout_choice(pm, inp.position_m, inp.history_m, inp.mask, res.plan_m, remaining)
            a = first_action(inp.position_m, traj[0], action_set(self.hover))
            if a < len(inp.mask) and inp.mask[a] and np.isfinite(res.q_actions[a]):
                action = a
        q = res.q if action == res.action else res.q_actions[action]
        return Choice(action, q, res.n_evaluated, q_moves_of(res.q_actions))

    @property
    def rollout(self) -> bool:
        """The rollout over base heuristics beyond T_H is on (``reward.continuation``, E.11; option A)."""
        return self.model.reward_cfg.continuation == "rollout" and self.model.predicted == "A"
