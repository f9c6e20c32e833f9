"""Figures of the paper: maps (Fig. 4), ROC (Fig. 5), trajectories (Figs. 6-7), step curves, and the
Monte-Carlo comparison of policies (``radarnav evaluate``).

Every figure is a ``matplotlib.figure.Figure`` built by a ``*_figure`` function (no pyplot state, so
figures can be built side by side) and written by ``save_figure`` in one of ``FIGURE_FORMATS`` at a
given dpi (``planner.report.figure_output``: ``FigureOutput``, ``DEFAULT_DPI``). Layout is
matplotlib's constrained layout, so no title, label or colour bar is clipped; maps carry a colour bar
of the occupancy probability (docs/model.md B.2, 0..1); legends sit outside the data.
SVG keeps its text as text (``svg.fonttype: none``) and PDF embeds TrueType fonts, so titles stay
searchable and editable; SVG and PDF carry no creation date, so the same data gives the same file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.image import AxesImage  # noqa: E402

from planner import atomic_files  # noqa: E402
from planner.math.grid import Grid  # noqa: E402
from planner.report.figure_output import DEFAULT_DPI, FIGURE_FORMATS  # noqa: E402
from planner.roc import RocCurve  # noqa: E402

#: Colour-bar label of every map: the per-cell occupancy probability b_i (docs/model.md B.2).
PROBABILITY_LABEL = "occupancy probability b_i = P(m_i = 1)"

_RC: Any = {  # typed Any: matplotlib types the keys as a Literal of every rcParam
    "svg.fonttype": "none",  # text stays text in SVG (searchable, editable)
    "svg.hashsalt": "radarnav",  # stable element ids: the same figure gives the same SVG
    "pdf.fonttype": 42,  # TrueType in PDF (journals refuse Type 3 fonts)
    "font.size": 9,
    "axes.titlesize": 9,
    "figure.titlesize": 10,
    "legend.fontsize": 8,
}
#: Figure sizes in inches (width, height); at ``dpi`` a PNG is round(size * dpi) pixels.
MAP_SIZE_IN = (10.0, 5.0)
ROC_SIZE_IN = (6.5, 5.0)
TRAJECTORY_SIZE_IN = (6.0, 5.6)
CURVES_SIZE_IN = (6.4, 5.6)

_NO_DATE: dict[str, dict[str, Any]] = {"svg": {"Date": None}, "pdf": {"CreationDate": None}, "png": {}}


def new_figure(figsize_in: tuple[float, float]) -> Figure:
    """A figure with constrained layout and the project's style (see the module docstring)."""
    with matplotlib.rc_context(_RC):
        return Figure(figsize=figsize_in, layout="constrained")


def save_figure(fig: Figure, path: Path, dpi: int = DEFAULT_DPI) -> None:
    """Write ``fig`` to ``path``; the format is the suffix (one of ``FIGURE_FORMATS``)."""
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"{path}: figure format {fmt!r} not one of {list(FIGURE_FORMATS)}")
    with matplotlib.rc_context(_RC), atomic_files.replacing(path) as tmp:  # never a 0-byte figure
        fig.savefig(tmp, format=fmt, dpi=dpi, metadata=_NO_DATE[fmt])


def _extent(grid: Grid) -> tuple[float, float, float, float]:
    h = grid.cell_m / 2
    return (grid.x_min_m - h, grid.x_max_m + h, grid.y_min_m - h, grid.y_max_m + h)


def draw_belief(ax: Axes, grid: Grid, belief: np.ndarray, title: str) -> AxesImage:
    """Occupancy probability in grey scale (black = occupied, 1), x to the right, y up (the paper's axes)."""
    im = ax.imshow(belief.T, origin="lower", extent=_extent(grid), cmap="gray_r", vmin=0.0, vmax=1.0)
    ax.set_xlabel("x [m] (north)")
    ax.set_ylabel("y [m] (east)")
    ax.set_title(title)
    ax.set_aspect("equal")
    return im


def probability_colorbar(fig: Figure, im: AxesImage, axes: Axes | Sequence[Axes]) -> None:
    """The 0..1 occupancy-probability scale beside ``axes``."""
    cb = fig.colorbar(im, ax=axes, shrink=0.85, pad=0.02)
    cb.set_label(PROBABILITY_LABEL)
    cb.set_ticks([0.0, 0.25, 0.5, 0.75, 1.0])


def draw_path(
    ax: Axes,
    start_m: tuple[float, float],
    positions_m: Sequence[tuple[float, float]],
    target_m: tuple[float, float] | None = None,
    number_moves: bool = False,
) -> None:
    """Start, lattice positions in flight order (``number_moves``: each labelled with its move k), end
    and target."""
    pts = np.array([start_m, *positions_m], dtype=float)
    ax.plot(pts[:, 0], pts[:, 1], "-", color="tab:blue", lw=1.2, alpha=0.8)
    if len(pts) > 1:
        label = "UAV position after move k" + (" (k labelled)" if number_moves else "")
        ax.plot(pts[1:, 0], pts[1:, 1], "o", color="tab:blue", ms=4, label=label)
    ax.plot(*start_m, "s", color="tab:green", ms=8, mec="black", mew=0.6, label="start (k = 0)")
    ax.plot(*pts[-1], "D", color="tab:orange", ms=7, mec="black", mew=0.6, label="end")
    if target_m is not None:
        ax.plot(*target_m, "*", color="tab:red", ms=14, mec="black", mew=0.6, label="target")
    if number_moves:
        visits: dict[tuple[float, float], list[int]] = {}
        for k, (x, y) in enumerate(positions_m, start=1):
            visits.setdefault((round(float(x), 6), round(float(y), 6)), []).append(k)
        for (x, y), ks in visits.items():  # a point flown twice shows both move numbers
            box = {"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7}
            ax.annotate(",".join(map(str, ks)), (x, y), xytext=(3, 3), textcoords="offset points",
                        fontsize=6, color="tab:blue", bbox=box)  # fmt: skip


def _legend_below(fig: Figure, ax: Axes) -> None:
    """The axes' legend under the figure (never over the map)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), frameon=False)


def map_figure(
    grid: Grid,
    truth: np.ndarray,
    belief: np.ndarray,
    start_m: tuple[float, float],
    positions_m: Sequence[tuple[float, float]],
    title: str,
    target_m: tuple[float, float] | None = None,
) -> Figure:
    """The paper's Fig. 4: the reference map beside the belief estimated along a fixed path."""
    fig = new_figure(MAP_SIZE_IN)
    with matplotlib.rc_context(_RC):
        axes = fig.subplots(1, 2, sharex=True, sharey=True)
        draw_belief(axes[0], grid, truth.astype(float), "reference map (truth)")
        draw_path(axes[0], start_m, positions_m, target_m)
        im = draw_belief(axes[1], grid, belief, "estimated belief b_i after the last scan")
        draw_path(axes[1], start_m, positions_m, target_m)
        axes[1].set_ylabel("")
        probability_colorbar(fig, im, list(axes))
        _legend_below(fig, axes[1])
        fig.suptitle(title)
    return fig


def roc_figure(curves: Sequence[RocCurve], title: str) -> Figure:
    """The paper's Fig. 5: CDR vs FAR per distance, Monte Carlo (solid) and theory (dashed), C.4."""
    fig = new_figure(ROC_SIZE_IN)
    with matplotlib.rc_context(_RC):
        ax = fig.subplots()
        for i, c in enumerate(curves):
            color = f"C{i % 10}"
            ax.semilogx(c.far_sim, c.cdr_sim, "-", color=color, label=f"{c.distance_m:g} m")
            ax.semilogx(c.pfa_theory, c.pd_theory, "--", color=color, lw=1)
        ax.plot([], [], "-", color="black", label="simulated")
        ax.plot([], [], "--", color="black", lw=1, label="theory (eq. 33)")
        ax.set_xlabel("false alarm rate (FAR)")
        ax.set_ylabel("correct detection rate (CDR)")
        ax.set_title(title)
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, which="both", alpha=0.3)
        fig.legend(*ax.get_legend_handles_labels(), title="distance", loc="outside right upper")
    return fig


def trajectory_figure(
    grid: Grid,
    belief: np.ndarray,
    start_m: tuple[float, float],
    positions_m: Sequence[tuple[float, float]],
    target_m: tuple[float, float] | None,
    title: str,
    target_belief: Any = None,
) -> Figure:
    """The paper's Figs. 6-7: trajectory over the final belief map, target, start and end marked; with
    ``target_belief`` (``points_m``, ``weights``, ``p_present``, ``map_location_m()``) its location
    posterior beside the map (``draw_target_belief``)."""
    if target_belief is None:
        fig = new_figure(TRAJECTORY_SIZE_IN)
    else:
        fig = new_figure((TRAJECTORY_SIZE_IN[0] * 2, TRAJECTORY_SIZE_IN[1]))
    with matplotlib.rc_context(_RC):
        if target_belief is None:
            ax = fig.subplots()
        else:
            ax, tax = fig.subplots(1, 2, sharex=True, sharey=True)
        im = draw_belief(ax, grid, belief, title)
        draw_path(ax, start_m, positions_m, target_m, number_moves=True)
        probability_colorbar(fig, im, ax)
        if target_belief is not None:
            loc = target_belief.map_location_m()
            map_m = None if loc is None else (float(loc[0]), float(loc[1]))
            tim = draw_target_belief(
                tax, grid, target_belief.points_m, target_belief.weights, float(target_belief.p_present),
                map_m, target_m,
            )  # fmt: skip
            cb = fig.colorbar(tim, ax=tax, shrink=0.85, pad=0.02)
            cb.set_label("P(target in cell | present)")
            tax.legend(loc="upper left", fontsize=6, framealpha=0.7)
        _legend_below(fig, ax)
    return fig


def curves_figure(
    k: Sequence[int],
    entropy_nats: Sequence[float],
    planned_pd: Sequence[float],
    true_pd: Sequence[float] | None,
    title: str,
    initial_label: str = "k = 0: initial state",
    planned_label: str = "P_D, planned (MAP-map LOS)",
) -> Figure:
    """Map entropy H_k (D.2) and P_D (C.3) per decision step k, the initial state (k = 0, before the
    first move) first: as planned (``planned_label`` says how) and, offline, with the true LOS.
    ``true_pd`` may hold NaN where the truth is not known (it is left out there)."""
    fig = new_figure(CURVES_SIZE_IN)
    with matplotlib.rc_context(_RC):
        a1, a2 = fig.subplots(2, 1, sharex=True)
        a1.plot(k, entropy_nats, "o-", color="tab:blue", label="H_k")
        a1.plot(k[:1], entropy_nats[:1], "o", ms=9, mfc="none", mec="black", label=initial_label)
        a1.set_ylabel("map entropy H_k [nats]")
        a1.set_title(title)
        a1.grid(True, alpha=0.3)
        a1.legend(loc="best")  # the place with the least data under it
        if true_pd is not None:
            a2.plot(k, true_pd, "s-", color="tab:red", label="P_D, true LOS")
        a2.plot(k, planned_pd, "x--", color="tab:gray", label=planned_label)
        a2.plot(k[:1], planned_pd[:1], "o", ms=9, mfc="none", mec="black")
        a2.set_ylabel("detection probability P_D")
        a2.set_xlabel("decision step k (k = 0: before the first move; k: after move k)")
        a2.set_ylim(-0.02, 1.02)
        a2.set_xticks(list(k) if len(k) <= 25 else a2.get_xticks())
        a2.grid(True, alpha=0.3)
        _legend_below(fig, a2)
    return fig


def draw_target_belief(
    ax: Axes,
    grid: Grid,
    points_m: np.ndarray,
    weights: np.ndarray,
    p_present: float,
    map_m: tuple[float, float] | None,
    target_m: tuple[float, float] | None = None,
) -> AxesImage:
    """The target-location posterior P(target at cell | present) as a heat map on the mapping grid
    (each hypothesis point's weight in its cell), the MAP location marked, P(present) in the title."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    w = np.asarray(weights, dtype=float).ravel()
    heat = np.zeros(grid.shape)
    ix = np.clip(np.rint((pts[:, 0] - grid.x_min_m) / grid.cell_m).astype(int), 0, grid.nx - 1)
    iy = np.clip(np.rint((pts[:, 1] - grid.y_min_m) / grid.cell_m).astype(int), 0, grid.ny - 1)
    np.add.at(heat, (ix, iy), w)
    total = heat.sum()
    heat = heat / total if total > 0 else heat
    vmax = float(heat.max()) if heat.max() > 0 else 1.0
    im = ax.imshow(heat.T, origin="lower", extent=_extent(grid), cmap="magma", vmin=0.0, vmax=vmax)
    if map_m is not None:
        ax.plot(*map_m, "X", color="tab:cyan", ms=10, mec="black", mew=0.6, label="MAP target location")
    if target_m is not None:
        ax.plot(*target_m, "*", color="tab:red", ms=14, mec="black", mew=0.6, label="target")
    ax.set_xlabel("x [m] (north)")
    ax.set_title(f"target-location posterior, P(present) = {p_present:.3f}")
    ax.set_aspect("equal")
    return im


def evaluation_size_in(n_missions: int, n_metrics: int, n_policies: int) -> tuple[float, float]:
    """Size of the comparison figure in inches: a row of panels per mission, a column per metric."""
    return (max(9.0, 1.0 + n_metrics * (1.2 + 0.45 * n_policies)), 0.9 + 2.6 * n_missions)


def policy_label(spec: str, width: int = 18) -> str:
    """A policy spec as an axis label: a plug-in's file or module path shortened to its last part
    (``path/to/mine.py:act`` -> ``mine.py:act``), split after the colon when long, each line at most
    ``width`` characters (cut with an ellipsis)."""
    target, sep, attr = spec.rpartition(":")
    if sep and ("/" in target or "." in target):
        target = target.rsplit("/", 1)[-1] if target.endswith(".py") else target.rsplit(".", 1)[-1]
        spec = f"{target}:{attr}"
    lines = [spec] if len(spec) <= width or ":" not in spec else [f"{spec.partition(':')[0]}:", attr]
    return "\n".join(line if len(line) <= width else line[: width - 1] + "\u2026" for line in lines)


#: The paired panels of the comparison figure: (key of a ``sim.intervals.compare`` entry, title,
#: reference line).
PAIRED_PANELS: tuple[tuple[str, str, float], ...] = (
    ("reward_difference", "Δ reward vs best baseline (paired)", 0.0),
    ("entropy_ratio", "H / H of best baseline (≤ 1.05)", 1.05),
)


def _draw_paired(ax: Axes, entries: Sequence[Mapping[str, Any]], key: str, title: str, ref: float,
                 colour: Mapping[str, str]) -> None:  # fmt: skip
    """One paired panel: per look-ahead the mean with its 95 % interval, the claim's line dashed."""
    x = np.arange(len(entries))
    for i, e in enumerate(entries):
        s = e[key]
        err = [[s["mean"] - s["ci95_low"]], [s["ci95_high"] - s["mean"]]]
        ax.errorbar(x[i], s["mean"], yerr=err, fmt="s", color=colour.get(str(e["policy"]), "k"), capsize=4)
    ax.axhline(ref, color="black", lw=0.8, ls="--")
    base = "reward_baseline" if key == "reward_difference" else "entropy_baseline"
    labels = [f"{policy_label(str(e['policy']))}\nvs {e[base]}" for e in entries]
    ax.set_xticks(x, labels, rotation=30, ha="right")
    ax.set_xlim(-0.6, len(entries) - 0.4)
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)


def evaluation_figure(
    table: Sequence[Mapping[str, Any]],
    metrics: Sequence[tuple[str, str, tuple[float, float] | None]],
    title: str,
    note: str = "",
    paired: Sequence[Mapping[str, Any]] = (),
) -> Figure:
    """Per mission (a row of panels, titled with the mission and its seed count) and metric (a
    column): each policy's mean with its 95 % interval, a policy in the same colour in every panel;
    with ``paired`` (``sim.intervals.compare`` entries) two more columns, the look-ahead's paired
    reward difference and entropy ratio against the best baseline (``PAIRED_PANELS``).

    ``table`` holds ``sim.evaluation.aggregate`` entries (``mission``, ``policy``, and per metric key
    ``mean``, ``ci95_low``, ``ci95_high``); ``metrics`` names (key, axis label, y limits or None).
    """
    by_mission: dict[str, list[Mapping[str, Any]]] = {}
    for comp in paired:
        by_mission.setdefault(str(comp["mission"]), []).append(comp)
    missions: dict[str, list[Mapping[str, Any]]] = {}
    for e in table:
        missions.setdefault(str(e["mission"]), []).append(e)
    colour = {p: f"C{i % 10}" for i, p in enumerate(dict.fromkeys(str(e["policy"]) for e in table))}
    n_rows, n_cols = max(1, len(missions)), max(1, len(metrics))
    n_extra = len(PAIRED_PANELS) if by_mission else 0
    n_pol = max((len(v) for v in missions.values()), default=1)
    fig = new_figure(evaluation_size_in(n_rows, n_cols + n_extra, n_pol))
    with matplotlib.rc_context(_RC):
        rows = np.atleast_1d(fig.subfigures(n_rows, 1, squeeze=False).ravel())
        for row, (mission, entries) in zip(rows, missions.items(), strict=False):
            row.suptitle(f"{mission} ({entries[0].get('seeds', '?')} seeds)", fontweight="bold")
            names = [str(e["policy"]) for e in entries]
            x = np.arange(len(entries))
            panels = row.subplots(1, n_cols + n_extra, squeeze=False)[0]
            for ax, (key, label, ref) in zip(panels[n_cols:], PAIRED_PANELS, strict=False):
                if mission in by_mission:
                    _draw_paired(ax, by_mission[mission], key, label, ref, colour)
                else:
                    ax.set_axis_off()
            for c, (ax, (key, label, ylim)) in enumerate(zip(panels[:n_cols], metrics, strict=True)):
                mean = np.array([e[key]["mean"] for e in entries], dtype=float)
                low = np.array([e[key]["ci95_low"] for e in entries], dtype=float)
                high = np.array([e[key]["ci95_high"] for e in entries], dtype=float)
                err = np.vstack([mean - low, high - mean])
                for i, name in enumerate(names):
                    ax.errorbar(
                        x[i], mean[i], yerr=err[:, i : i + 1], fmt="o", color=colour[name], capsize=4, ms=5
                    )
                ax.set_xticks(x, [policy_label(n) for n in names], rotation=30, ha="right")
                ax.set_xlim(-0.6, len(entries) - 0.4)
                if ylim is not None:
                    ax.set_ylim(*ylim)
                ax.set_title(label)
                ax.grid(True, axis="y", alpha=0.3)
                if c == 0:
                    ax.set_ylabel("mean, 95 % interval")
        fig.suptitle(title)
        if note:
            fig.supxlabel(note, fontsize=7)
    return fig
