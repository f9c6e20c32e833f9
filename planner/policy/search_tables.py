"""Per-decision tables of the look-ahead search (docs/model.md E.5, items 1-3 and 5).

Everything about one decision that does not depend on the path through the prefix tree: the
positions of the L1 ball of radius T_H around the UAV, their admissible moves on the MAP map
(``planner.math.lattice``), P_D with LOS, the local cell set U with padded per-position footprint
arrays, the incremental-entropy update of a node (``expand``) and the branch-and-bound tables.
"""

from __future__ import annotations

import math

import numpy as np

from planner.math.entropy import entropy_of_logodds, sigmoid
from planner.math.lattice import STEP_M, admissible, ball, inside
from planner.math.target_belief import TargetBelief
from planner.policy.rewards import PositionData, RewardModel, hbar, split_parts

_CHUNK = 4096  # multisets per vectorised block (bounds the temporaries)


class DecisionTables:
    """Everything about one decision that does not depend on the path: positions of the L1 ball,
    admissible moves on the MAP map, P_D, the local cell set U and padded per-position arrays."""

    def __init__(
        self,
        model: RewardModel,
        logodds: np.ndarray,
        position_m: tuple[float, float],
        mask: np.ndarray,
        horizon: int,
        hover: bool,
        target: TargetBelief | None = None,
    ) -> None:
        self.model = model
        self.T = horizon
        self.hover = hover
        geo = _geometry(model, position_m, horizon, hover)
        self.geo = geo
        b = geo.ball
        self.n_pos = len(b.offsets)
        xs, ys, ins = geo.xs, geo.ys, geo.ins
        self.xs, self.ys = xs, ys
        self.occ = np.asarray(logodds) > 0.0
        adm = admissible(model.grid, self.occ, xs, ys, hover) & geo.moves
        nxt = np.where(adm, b.neighbours, -1)
        dead = ~(nxt >= 0).any(axis=1)
        fallback = np.where(dead & ins, np.arange(self.n_pos), -1)
        self.nxt = np.concatenate([nxt, fallback[:, None]], axis=1)
        root = np.where(np.asarray(mask, dtype=bool), b.neighbours[0], -1)
        self.root = np.concatenate([root, [-1]])[None, :]
        self.n_act = len(mask)

        idx_in, pdata = geo.idx_in, geo.pdata
        self.pdata: dict[int, PositionData] = dict(zip(idx_in.tolist(), pdata, strict=True))
        self.pd = np.zeros(self.n_pos)
        self.pd[idx_in] = model.planned_detection(pdata, logodds, target)

        self.U = geo.U
        nu = len(self.U)
        self.dummy = nu
        if model.radar.occlusion:
            parts = [split_parts(p.cells, *model.visible_mu(p, self.occ)) for p in pdata]
            self.S_idx, self.W_idx, self.W_m1, self.W_m0 = geo.padded(parts)
        else:
            self.S_idx, self.W_idx, self.W_m1, self.W_m0 = geo.plain

        L = model.clamp
        flat = np.asarray(logodds, dtype=float).ravel()
        self.lU = np.append(flat[self.U], 0.0)
        self.bU = sigmoid(self.lU)
        self.M1_root = np.zeros(nu + 1)
        self.M0_root = np.zeros(nu + 1)
        self.M1_root[nu], self.M0_root[nu] = math.inf, -math.inf
        self.Hb_root = hbar(self.lU, self.bU, self.M1_root, self.M0_root, L)
        self.hsat = hbar(self.lU, self.bU, np.full(nu + 1, math.inf), np.full(nu + 1, -math.inf), L)
        self.H_root = model.entropy(flat)
        self.flat = flat

    # --- option A: child multisets from parent multisets ------------------------------------
    def expand(
        self,
        pm: np.ndarray,
        q: np.ndarray,
        M1: np.ndarray,
        M0: np.ndarray,
        Hb: np.ndarray,
        H: np.ndarray,
        keep: bool,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
        """Entropy of the multisets parent ``pm`` + position ``q`` (and their state if ``keep``)."""
        m = len(pm)
        Hc = np.empty(m)
        width = M1.shape[1] if keep else 0
        states = (np.empty((m, width)), np.empty((m, width)), np.empty((m, width)))
        L = self.model.clamp
        # flat gathers with one linear index per (row, cell): the same values as Hb[rows, si] etc.
        n_cols = M1.shape[1]
        M1f, M0f, Hbf = M1.reshape(-1), M0.reshape(-1), Hb.reshape(-1)
        for lo in range(0, m, _CHUNK):
            sl = slice(lo, min(m, lo + _CHUNK))
            pmc, qc = pm[sl], q[sl]
            base = (pmc * n_cols)[:, None]
            si, wi = self.S_idx[qc], self.W_idx[qc]
            lin_s, lin_w = base + si, base + wi
            d = (self.hsat[si] - Hbf[lin_s]).sum(axis=1)
            m1 = M1f[lin_w] + self.W_m1[qc]
            m0 = M0f[lin_w] + self.W_m0[qc]
            hw = hbar(self.lU[wi], self.bU[wi], m1, m0, L)
            d += (hw - Hbf[lin_w]).sum(axis=1)
            Hc[sl] = H[pmc] + d
            if keep:
                # the parents' rows straight into the output block, then the visited cells
                a1, a0, ah = states[0][sl], states[1][sl], states[2][sl]
                np.take(M1, pmc, axis=0, out=a1)
                np.take(M0, pmc, axis=0, out=a0)
                np.take(Hb, pmc, axis=0, out=ah)
                out_base = (np.arange(len(pmc)) * width)[:, None]
                out_s, out_w = (out_base + si).ravel(), (out_base + wi).ravel()
                a1f, a0f, ahf = a1.reshape(-1), a0.reshape(-1), ah.reshape(-1)
                a1f[out_s], a0f[out_s], ahf[out_s] = math.inf, -math.inf, self.hsat[si].ravel()
                a1f[out_w], a0f[out_w], ahf[out_w] = m1.ravel(), m0.ravel(), hw.ravel()
        return Hc, (states if keep else None)

    # --- bounds (E.5 item 5) -------------------------------------------------------------------
    def bound_tables(self) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, float]:
        """Per remaining-step count r: cell masks (P, U+1) and best P_D (P,); floors hmin, H_floor."""
        masks, near = self.geo.bounds(self.model)
        pdmax = np.full((self.T + 1, self.n_pos), -math.inf)
        for r in range(1, self.T + 1):
            pdmax[r] = np.where(near[r], self.pd[None, :], -math.inf).max(axis=1)
        hmin = self.hsat - 1e-12
        hmin[-1] = self.hsat[-1]
        h_floor = self.H_root - float(entropy_of_logodds(self.lU[:-1]).sum()) + float(hmin[:-1].sum())
        return masks, pdmax, hmin, max(h_floor, 1e-12)


class _Geometry:
    """The part of a decision's tables that depends only on the UAV position, T_H and hover (not on
    the belief): the ball, its positions' footprints, the cell set U, padded footprint arrays and the
    bound masks. Cached per position on the reward model (docs/model.md E.5 item 2)."""

    def __init__(
        self, model: RewardModel, position_m: tuple[float, float], horizon: int, hover: bool
    ) -> None:
        grid = model.grid
        self.T, self.hover = horizon, hover
        b = ball(horizon, hover)
        self.ball = b
        self.n_pos = len(b.offsets)
        x0, y0 = position_m
        self.xs = x0 + b.offsets[:, 0] * STEP_M
        self.ys = y0 + b.offsets[:, 1] * STEP_M
        self.ins = inside(grid, self.xs, self.ys)
        self.moves = (b.neighbours >= 0) & self.ins[:, None]
        self.idx_in = np.flatnonzero(self.ins)
        self.pdata = [model.position(float(self.xs[i]), float(self.ys[i])) for i in self.idx_in]
        used = np.zeros(grid.n_cells, dtype=bool)
        for p in self.pdata:
            used[p.cells] = True
        self.U = np.flatnonzero(used)
        nu = len(self.U)
        self.g2l = np.full(grid.n_cells, nu, dtype=np.int64)
        self.g2l[self.U] = np.arange(nu)
        self.plain = self.padded([p.parts for p in self.pdata])
        for a in (self.xs, self.ys, self.ins, self.moves, self.U, *self.plain):
            a.setflags(write=False)  # shared by every decision at this position
        self._bounds: tuple[list[np.ndarray], list[np.ndarray]] | None = None

    def padded(
        self, parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(S_idx, W_idx, W_m1, W_m0): per-position strong / weak local cells and weak mu, padded."""
        nu, idx_in = len(self.U), self.idx_in

        def pad(arrays: list[np.ndarray], fill: float, dtype: type) -> np.ndarray:
            width = max((len(a) for a in arrays), default=0)
            out: np.ndarray = np.full((self.n_pos, max(width, 1)), fill, dtype=dtype)
            if arrays:
                lens = np.array([len(a) for a in arrays])
                rows = np.repeat(idx_in, lens)
                cols = np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens)
                out[rows, cols] = np.concatenate(arrays) if lens.sum() else []
            return out

        g2l = self.g2l
        return (
            pad([g2l[pt[0]] for pt in parts], nu, np.int64),
            pad([g2l[pt[1]] for pt in parts], nu, np.int64),
            pad([pt[2] for pt in parts], 0.0, float),
            pad([pt[3] for pt in parts], 0.0, float),
        )

    def bounds(self, model: RewardModel) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Per remaining-step count r: cell masks (P, U+1) within R_max + r, positions within r steps."""
        if self._bounds is None:
            grid = model.grid
            ix, iy = np.unravel_index(self.U, grid.shape)
            cx, cy = grid.x_min_m + ix * grid.cell_m, grid.y_min_m + iy * grid.cell_m
            dist = np.hypot(self.xs[:, None] - cx[None, :], self.ys[:, None] - cy[None, :])
            offs = self.ball.offsets
            l1 = np.abs(offs[:, None, :] - offs[None, :, :]).sum(axis=2)
            valid = np.zeros(self.n_pos, dtype=bool)
            valid[self.idx_in] = True
            r_max = model.radar.r_max_m
            masks: list[np.ndarray] = [np.zeros((0, 0))]
            near: list[np.ndarray] = [np.zeros((0, 0), dtype=bool)]
            for r in range(1, self.T + 1):
                mk = np.zeros((self.n_pos, len(self.U) + 1))
                mk[:, :-1] = dist <= r_max + r * STEP_M + 1e-9
                masks.append(mk)
                near.append((l1 <= r) & valid[None, :])
            for a in (*masks, *near):
                a.setflags(write=False)
            self._bounds = (masks, near)
        return self._bounds


def _geometry(model: RewardModel, position_m: tuple[float, float], horizon: int, hover: bool) -> _Geometry:
    key = (round(position_m[0], 6), round(position_m[1], 6), horizon, hover)
    geo = model.geometry_cache.get(key)
    if geo is None:
        geo = _Geometry(model, position_m, horizon, hover)
        model.geometry_cache.put(key, geo)
    assert isinstance(geo, _Geometry)
    return geo
