"""Rewards of docs/model.md D: map entropy (nats), predicted belief (option A / B), detection reward P_D.

Option A (default, D.2): per position p and footprint cell i, the expected per-scan LLR under each
hypothesis, summed over the beams the update uses (``Footprint.snr_update``, so the ``beams`` option is
respected)::

    exact:  mu1 = sum_b 0.5 (2x - ln(1+2x) + Np x^2)            >= 0
            mu0 = -sum_b 0.5 (ln(1+2x) + (1 + Np x^2)/(1+2x) - 1) <= 0
    paper:  mu1 = sum_b (2x + Np x^2),  mu0 = sum_b (2x - Np x^2)/(1+2x)   (``paper_form``)

After a virtual path with visit multiset S: M1 = sum mu1, M0 = sum mu0 and
``Hbar_i = b_i e(clip(l_i + M1_i)) + (1 - b_i) e(clip(l_i + M0_i))`` with ``e(l) = h(sig(l))``.
A cell is *strong* for p when one visit saturates it whatever else is visited (mu1 >= 2L and
mu0 <= -2L, exact form only, where every increment of M1 is >= 0 and of M0 is <= 0); its predicted
entropy after a visit to p is then exactly ``hsat_i = b_i e(L) + (1 - b_i) e(L)``.

Option B (D.2): synthesise e_bar = E_n (1 + X), X_bs = sum_{l in I(s)} q_l x_l(b) with q the
node's predicted belief (mean ``b`` or MAP ``1{b > 0.5}``), then apply the real update B.2 along the
path (so it depends on the order of the path). The occlusion option is ignored by option B.

Detection reward (D.1, C.5, D.5): ``detection: paper``: ``P_D(lambda(p))`` at P_FA* with LOS tested on
the MAP map; ``detection: belief``: 1 - P_e under the target belief with the expected LOS
``prod (1 - b_i)`` (``planned_detection``). With no target hypothesis every position gets
P_D(0) = P_FA (a constant, so it does not steer).

Q values are compared with an absolute tolerance ``Q_TOL``: the first action in the lexicographic
order +x, -x, +y, -y (, hover) whose Q is within ``Q_TOL`` of the maximum wins. Every search (the
optimised one, the brute-force reference and greedy) uses the same rule, so float round-off from
different summation orders (about 1e-13 here) cannot change the chosen action.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.math.cache import LruCache, SharedCache
from planner.math.detector import LinkBudget, detection_probability, threshold
from planner.math.entropy import entropy_of_logodds, sigmoid
from planner.math.grid import Grid
from planner.math.lattice import STEP_M
from planner.math.los import los_clear, los_crossings, visible_cells
from planner.math.los_table import OffsetRays
from planner.math.radar import Pose, RadarConfig, shared_footprint
from planner.math.target_belief import TargetBelief
from planner.policy.config import RewardConfig
from planner.policy.target_rays import BATCH_CELLS, FarSums, RayBatch, TargetRays, centre_cells

#: Absolute tolerance for Q-value ties (see the module docstring).
Q_TOL = 1e-9


def expected_llr(x: np.ndarray, n_pulses: int, paper_form: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(mu1, mu0) per cell from ``x[b, k]`` (beams the update does not use are 0), summed over beams."""
    x = np.asarray(x, dtype=float)
    if paper_form:
        mu1 = (2.0 * x + n_pulses * x**2).sum(axis=0)
        mu0 = ((2.0 * x - n_pulses * x**2) / (1.0 + 2.0 * x)).sum(axis=0)
        return mu1, mu0
    l1p = np.log1p(2.0 * x)
    mu1 = 0.5 * (2.0 * x - l1p + n_pulses * x**2).sum(axis=0)
    mu0 = -0.5 * (l1p + (1.0 + n_pulses * x**2) / (1.0 + 2.0 * x) - 1.0).sum(axis=0)
    # exact signs (round-off can give -1e-20 for tiny x); keeps clip(sum) == sequential clipping
    return np.maximum(mu1, 0.0), np.minimum(mu0, 0.0)


def hbar(l: np.ndarray, b: np.ndarray, m1: np.ndarray, m0: np.ndarray, clamp: float) -> np.ndarray:
    """Expected posterior entropy per cell under option A (D.2)."""
    return b * entropy_of_logodds(np.clip(l + m1, -clamp, clamp)) + (1.0 - b) * entropy_of_logodds(
        np.clip(l + m0, -clamp, clamp)
    )


def choose_first_within(q: Sequence[float] | np.ndarray, tol: float = Q_TOL) -> int:
    """Index of the first finite entry within ``tol`` of the maximum (lexicographic tie-break)."""
    arr = np.asarray(q, dtype=float)
    finite = np.isfinite(arr)
    if not finite.any():
        raise ValueError("no finite Q value to choose from")
    best = arr[finite].max()
    return int(np.flatnonzero(finite & (arr >= best - tol))[0])


@dataclass(frozen=True)
class PositionData:
    """Geometry-only quantities of one UAV position (cached for the episode, docs/model.md E.5 item 2)."""

    x_m: float
    y_m: float
    cells: np.ndarray  # flat grid indices of the footprint
    mu1: np.ndarray
    mu0: np.ndarray
    strong: np.ndarray  # bool: one visit saturates the cell (exact form only)
    bins: np.ndarray
    snr: np.ndarray  # (N_rot, N_fp) physical x (forward model, option B)
    snr_update: np.ndarray  # (N_rot, N_fp) x of the beams the update uses
    pd_clear: float  # P_D with a clear LOS to the target hypothesis

    parts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # split_parts of the mu above


def split_parts(
    cells: np.ndarray, mu1: np.ndarray, mu0: np.ndarray, strong: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(strong cells, weak cells, weak mu1, weak mu0)."""
    weak = ~strong
    return cells[strong], cells[weak], mu1[weak], mu0[weak]


POSITION_CACHE_ENTRIES = 256
#: ``PositionData`` of every model of the process by the model's parameters and the exact position
SHARED_POSITIONS: SharedCache[tuple[object, ...], PositionData] = SharedCache(POSITION_CACHE_ENTRIES)
GEOMETRY_CACHE_ENTRIES = 16  # decision positions whose belief-free tables are kept (a few MB each at T_H = 8)


#: ``TargetRays`` likewise, of positions of at most ``SHARED_RAY_CELLS`` crossed cells (<= ~20 MB)
SHARED_RAYS: SharedCache[tuple[object, ...], TargetRays] = SharedCache(64)
SHARED_RAY_CELLS = 20_000

RAY_CACHE_CELLS = 40_000_000  # crossed cells kept over all cached positions (8-byte cells: about 320 MB)


class RewardModel:
    """Per-mission reward model with its per-position caches; never sees the true world."""

    def __init__(
        self,
        grid: Grid,
        radar: RadarConfig,
        *,
        clamp: float,
        paper_form: bool,
        reward: RewardConfig,
        link: LinkBudget,
        pfa: float,
        target_m: tuple[float, float] | None,
        predicted: str = "A",
        plugin: str = "mean",
        detection: str = "paper",
        target_points_m: np.ndarray | None = None,
        los_prior: float | None = None,
    ) -> None:
        self.grid = grid
        self.radar = radar
        self.clamp = float(clamp)
        self.paper_form = paper_form
        self.reward_cfg = reward
        self.link = link
        self.pfa = pfa
        self.target_m = target_m
        self.predicted = predicted
        self.plugin = plugin
        self.h_ref = grid.n_cells * math.log(2.0)
        self.xi = float(threshold(pfa, link.n_samples))
        self.pd_blocked = float(detection_probability(0.0, self.xi, link.n_samples))
        self.e_clamp = float(entropy_of_logodds(self.clamp))
        self._onehot = np.eye(radar.n_bins)
        # bounded: one look-ahead of depth 8 touches 145 positions; older ones are recomputed if needed
        self._cache: LruCache[tuple[float, float], PositionData] = LruCache(POSITION_CACHE_ENTRIES)
        if detection not in ("belief", "paper"):
            raise ValueError(f"detection = {detection!r}: not 'belief' or 'paper'")
        self.detection = detection
        self.los_prior = los_prior
        #: the location hypotheses of the target belief (fixed per mission; only their weights change)
        self.target_points_m = None if target_points_m is None else np.asarray(target_points_m, dtype=float)
        n_k = 0 if self.target_points_m is None else len(self.target_points_m)
        # the LOS rays of one position to every hypothesis: about 16 bytes per crossed cell; bounded memory
        per_position = max(1, n_k * (grid.nx + grid.ny) // 4)  # about the mean ray length in cells
        entries = int(max(8, min(POSITION_CACHE_ENTRIES, RAY_CACHE_CELLS // per_position)))
        self._rays: LruCache[tuple[float, float], TargetRays] = LruCache(entries)
        self._share_rays = per_position <= SHARED_RAY_CELLS  # small rays only: bounded shared memory
        #: per decision position, T_H and hover: the belief-free tables of ``search_tables`` (E.5 item 2)
        self.geometry_cache: LruCache[tuple[float, float, int, bool], object]
        self.geometry_cache = LruCache(GEOMETRY_CACHE_ENTRIES)
        #: near / far split of the LOS rays: a scan changes cells within R_max of the UAV (target_rays)
        self.split_m = float(radar.r_max_m) + 5.0 * STEP_M
        self._far = FarSums(grid)
        self._batches: LruCache[tuple[tuple[float, float], ...], RayBatch] = LruCache(16)
        self._hyp_cells = None if self.target_points_m is None else centre_cells(grid, self.target_points_m)
        self._offset_rays: OffsetRays | None = None
        self._lam_by_offset = self._contrast_by_offset = np.zeros(0)
        # what ``_compute_position`` / ``_compute_rays`` depend on: the keys of the shared caches
        tgt = None if target_m is None else (float(target_m[0]), float(target_m[1]))
        self._position_key = (grid, radar, self.clamp, paper_form, tgt, link, pfa)
        pts = None if self.target_points_m is None else self.target_points_m.tobytes()
        self._rays_key = (grid, link, pfa, self.split_m, pts)

    # --- per-position cache ---------------------------------------------------------------
    def position(self, x_m: float, y_m: float) -> PositionData:
        key = (round(x_m, 6), round(y_m, 6))
        pd = self._cache.get(key)
        if pd is None:
            pd = SHARED_POSITIONS.get_or_compute(
                (*self._position_key, x_m, y_m), lambda: self._compute_position(x_m, y_m)
            )
            self._cache.put(key, pd)
        return pd

    def _compute_position(self, x_m: float, y_m: float) -> PositionData:
        fp = shared_footprint(self.radar, self.grid, Pose(x_m, y_m, 0.0))
        mu1, mu0 = expected_llr(fp.snr_update, self.radar.n_pulses, self.paper_form)
        if self.paper_form:
            strong = np.zeros(mu1.shape, dtype=bool)
        else:
            strong = (mu1 >= 2.0 * self.clamp) & (mu0 <= -2.0 * self.clamp)
        if self.target_m is None:
            pd_clear = self.pd_blocked
        else:
            d = math.hypot(self.target_m[0] - x_m, self.target_m[1] - y_m)
            lam = float(self.link.noncentrality(d, True))
            pd_clear = float(detection_probability(lam, self.xi, self.link.n_samples))
        parts = split_parts(fp.cells, mu1, mu0, strong)
        for a in (mu1, mu0, strong, *parts):
            a.setflags(write=False)  # shared by every reward model of the process
        return PositionData(
            x_m, y_m, fp.cells, mu1, mu0, strong, fp.bins, fp.snr, fp.snr_update, pd_clear, parts
        )

    def visible_mu(self, p: PositionData, occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mu1, mu0, strong) with the occlusion option applied on the MAP map (identity otherwise)."""
        if not self.radar.occlusion:
            return p.mu1, p.mu0, p.strong
        vis = visible_cells(self.grid, occupied, (p.x_m, p.y_m), p.cells)
        return np.where(vis, p.mu1, 0.0), np.where(vis, p.mu0, 0.0), p.strong & vis

    # --- detection reward ------------------------------------------------------------------
    def detection_reward(self, positions: Sequence[PositionData], occupied: np.ndarray) -> np.ndarray:
        """P_D at each position with LOS on ``occupied`` (the MAP map when planning)."""
        if self.target_m is None or not positions:
            return np.full(len(positions), self.pd_blocked)
        origins = np.array([[p.x_m, p.y_m] for p in positions])
        clear = los_clear(self.grid, occupied, origins, self.target_m)
        return np.where(clear, [p.pd_clear for p in positions], self.pd_blocked)

    def target_rays(self, x_m: float, y_m: float) -> TargetRays:
        """The cached LOS geometry of position (x, y) against the belief's hypotheses (D.5)."""
        if self.target_points_m is None:
            raise ValueError("the reward model has no target hypotheses")
        key = (round(x_m, 6), round(y_m, 6))
        tr = self._rays.get(key)
        if tr is None:
            if self._share_rays:
                tr = SHARED_RAYS.get_or_compute(
                    (*self._rays_key, x_m, y_m), lambda: self._compute_rays(x_m, y_m)
                )
            else:
                tr = self._compute_rays(x_m, y_m)
            self._rays.put(key, tr)
        return tr

    def _compute_rays(self, x_m: float, y_m: float) -> TargetRays:
        pts = self.target_points_m
        assert pts is not None
        here = centre_cells(self.grid, np.array([[x_m, y_m]]))
        if self._hyp_cells is not None and here is not None:  # all on cell centres: the offset table
            tab = self._table()
            cell = (int(here[0, 0]), int(here[0, 1]))
            ray, cells = tab.rays(cell, self._hyp_cells)
            off = tab.offsets(cell, self._hyp_cells)
            lam, contrast = self._lam_by_offset[off], self._contrast_by_offset[off]
        else:
            ray, cells = los_crossings(self.grid, np.broadcast_to(np.array([x_m, y_m]), pts.shape), pts)
            d = np.hypot(pts[:, 0] - x_m, pts[:, 1] - y_m)
            lam = np.asarray(self.link.noncentrality(d, True), dtype=float)
            contrast = detection_probability(lam, self.xi, self.link.n_samples) - self.pd_blocked
        return TargetRays.build(self.grid, (x_m, y_m), self.split_m, ray, cells, lam, contrast)

    def _table(self) -> OffsetRays:
        """The offset table of the grid with lambda and P_D,clear - P_D,bl per offset (built once)."""
        if self._offset_rays is None:
            tab = OffsetRays(self.grid)
            self._lam_by_offset = np.asarray(self.link.noncentrality(tab.distances_m(), True), dtype=float)
            pd = detection_probability(self._lam_by_offset, self.xi, self.link.n_samples)
            self._contrast_by_offset = pd - self.pd_blocked
            self._offset_rays = tab
        return self._offset_rays

    def los_occupancy(self, logodds: np.ndarray) -> np.ndarray:
        """The occupancy probabilities the expected LOS uses (D.5): b_i, and ``los_prior`` for a cell
        never updated (log-odds exactly 0) when it is set."""
        lo = np.asarray(logodds, dtype=float).ravel()
        b = sigmoid(lo)
        if self.los_prior is None:
            return b
        out: np.ndarray = np.where(lo == 0.0, self.los_prior, b)
        return out

    def los_probability(self, x_m: float, y_m: float, b_flat: np.ndarray) -> np.ndarray:
        """P_LOS from (x, y) to every hypothesis on the occupancy probabilities ``b_flat`` (C.5)."""
        with np.errstate(divide="ignore"):
            log_free = np.log1p(-np.clip(np.asarray(b_flat, dtype=float), 0.0, 1.0))
        out: np.ndarray = np.exp(self.target_rays(x_m, y_m).log_transmittance(log_free))
        return out

    def expected_pd(
        self, positions: Sequence[PositionData], b_flat: np.ndarray, target: TargetBelief
    ) -> np.ndarray:
        """E[P_D | present] = sum_k w_k [P_D,blocked + (P_D,clear,k - P_D,blocked) P_LOS,k] (D.5)."""
        n_p = len(positions)
        if n_p == 0:
            return np.zeros(0)
        with np.errstate(divide="ignore"):
            log_free = np.log1p(-np.clip(np.asarray(b_flat, dtype=float), 0.0, 1.0))
        log_free.setflags(write=False)  # kept by the far-sum cache
        rays = [self.target_rays(p.x_m, p.y_m) for p in positions]
        if n_p > 1 and sum(tr.n_cells for tr in rays) <= BATCH_CELLS:  # one gather for all positions
            key = tuple((tr.x_m, tr.y_m) for tr in rays)
            batch = self._batches.get(key)
            if batch is None:
                batch = RayBatch(rays)
                self._batches.put(key, batch)
            s, contrast = batch.log_transmittance(log_free), batch.contrast
        else:
            s = np.stack([self._far.log_transmittance(tr, log_free) for tr in rays])
            contrast = np.stack([tr.contrast for tr in rays])
        wc = contrast * target.weights[None, :]
        out: np.ndarray = self.pd_blocked + (wc * np.exp(s)).sum(axis=1)
        return out

    def planned_detection(
        self, positions: Sequence[PositionData], logodds: np.ndarray, target: TargetBelief | None
    ) -> np.ndarray:
        """The detection reward the look-ahead plans with, per position (D.1, D.5): ``paper``: P_D
        with LOS on the MAP map; ``belief``: 1 - P_e = p1 E[P_D | present] + (1 - p1)(1 - P_FA*)."""
        lo = np.asarray(logodds, dtype=float)
        if self.detection == "paper" or target is None or self.target_points_m is None:
            return self.detection_reward(positions, lo.reshape(self.grid.shape) > 0.0)
        if target.points_m.shape != self.target_points_m.shape:
            raise ValueError(
                f"target belief has {target.n_hypotheses} hypotheses, "
                f"the reward model {len(self.target_points_m)}"
            )
        epd = self.expected_pd(positions, self.los_occupancy(lo), target)
        p1 = target.p_present
        return p1 * epd + (1.0 - p1) * (1.0 - self.pfa)

    # --- reward combination (D.3) ----------------------------------------------------------
    def r_map(self, h: np.ndarray | float, h_prev: np.ndarray | float) -> np.ndarray:
        h = np.asarray(h, dtype=float)
        mode = self.reward_cfg.mode
        if mode == "scaled":
            return self.h_ref / h
        if mode == "paper_raw":
            return 1.0 / h
        if mode == "linear":
            return 1.0 - h / self.h_ref
        return (np.asarray(h_prev, dtype=float) - h) / self.h_ref

    def reward(self, h: np.ndarray | float, h_prev: np.ndarray | float, pd: np.ndarray | float) -> np.ndarray:
        """r = w_map r_map + w_d P_D."""
        return self.reward_cfg.w_map * self.r_map(h, h_prev) + self.reward_cfg.w_d * np.asarray(pd)

    @property
    def monotone_map_reward(self) -> bool:
        """r_map decreases with H (every mode except ``gain``): the branch-and-bound bound applies."""
        return self.reward_cfg.mode != "gain"

    # --- dense reference computations (brute force, greedy) --------------------------------
    def entropy(self, logodds: np.ndarray) -> float:
        """H(b) = sum of h(b_i) computed from log-odds, the same function the searches use."""
        return float(entropy_of_logodds(logodds).sum())

    def predicted_entropy(self, logodds: np.ndarray, path: Sequence[PositionData]) -> float:
        """H_{k+j|k} after visiting ``path`` (option A: order-free; option B: sequential)."""
        l = np.asarray(logodds, dtype=float).ravel()
        if self.predicted == "B":
            return float(entropy_of_logodds(self.plugin_path(l, path)).sum())
        occ = (l > 0.0).reshape(self.grid.shape)
        m1 = np.zeros_like(l)
        m0 = np.zeros_like(l)
        for p in path:
            mu1, mu0, _ = self.visible_mu(p, occ)
            m1[p.cells] += mu1
            m0[p.cells] += mu0
        return float(hbar(l, sigmoid(l), m1, m0, self.clamp).sum())

    def plugin_path(self, logodds_flat: np.ndarray, path: Sequence[PositionData]) -> np.ndarray:
        """Option B: the belief after plug-in updates along ``path`` (sequential, clipped)."""
        l = np.array(logodds_flat, dtype=float)
        for p in path:
            lp = l[p.cells][None, :]
            l[p.cells] = np.clip(lp + self.plugin_llr(p, lp), -self.clamp, self.clamp)[0]
        return l

    def plugin_llr(self, p: PositionData, l_cells: np.ndarray) -> np.ndarray:
        """LLR of the plug-in expected scan at ``p`` for a batch of beliefs ``l_cells`` (n, N_fp)."""
        q = sigmoid(l_cells) if self.plugin == "mean" else (l_cells > 0.0).astype(float)
        x_bs = (q[:, None, :] * p.snr[None, :, :]) @ self._onehot[p.bins]  # (n, N_rot, N_bins)
        z = 1.0 + x_bs[:, :, p.bins]  # (n, N_rot, N_fp): bin s_i of every beam
        x = p.snr_update[None]
        np_ = self.radar.n_pulses
        r0 = (z - 1.0) ** 2 * np_
        r1 = (z - 1.0 - x) ** 2 * np_ / (1.0 + 2.0 * x)
        per_beam = r0 - r1 if self.paper_form else 0.5 * (r0 - r1) - 0.5 * np.log1p(2.0 * x)
        out: np.ndarray = per_beam.sum(axis=1)
        return out
