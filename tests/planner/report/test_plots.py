"""Figures a paper can print: every format, non-blank, the size the dpi gives, titles naming mission,
seed and policy, nothing clipped, legends off the data, probability colour bars, the k = 0 state."""

from __future__ import annotations

import io
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure, SubFigure
from matplotlib.text import Text
from PIL import Image

from planner.math.detector import LinkBudget
from planner.mission import Mission
from planner.report import plots
from planner.report.figure_output import DEFAULT_DPI, FIGURE_FORMATS, FigureOutput
from planner.report.run_report import curve_series, initial_state, write_report
from planner.roc import roc_curves
from sim.evaluation import aggregate
from sim.offline import EpisodeResult, load_sim_mission, run_episode
from sim.world import World
from tests.paths import REPO_ROOT

MISSION = REPO_ROOT / "missions" / "paper-4x4-t1.yaml"


@pytest.fixture(scope="module")
def paper() -> tuple[Mission, World]:
    return load_sim_mission(MISSION)


@pytest.fixture(scope="module")
def episode(paper: tuple[Mission, World]) -> EpisodeResult:
    mission, world = paper
    return run_episode(mission, world, 2)


def _with_initial_scan(mission: Mission) -> Mission:
    return mission.model_copy(update={"policy": mission.policy.model_copy(update={"initial_scan": True})})


def _figures(paper: tuple[Mission, World], ep: EpisodeResult) -> Iterator[tuple[str, Figure, str]]:
    """(name, figure, a title string it must show) for every kind of figure the project writes."""
    mission, world = paper
    title = f"{mission.name}: {ep.policy}, seed {ep.seed}"
    yield (
        "map",
        plots.map_figure(world.grid, world.occupancy(), ep.belief.belief, ep.start_m, ep.positions_m,
                         "paper-room mapped along T1, seed 2", ep.target_m),
        "paper-room mapped along T1, seed 2",
    )  # fmt: skip
    curves = roc_curves(LinkBudget(), (10.0, 20.0), (1e-3, 1e-2, 1e-1), 400, 1)
    yield "roc", plots.roc_figure(curves, "energy detector ROC, seed 1"), "energy detector ROC, seed 1"
    yield (
        "trajectory",
        plots.trajectory_figure(
            mission.grid, ep.belief.belief, ep.start_m, ep.positions_m, ep.target_m, title
        ),
        title,
    )
    yield (
        "curves",
        plots.curves_figure(**curve_series(mission, ep.records, ep.initial_true_pd), title=title),
        title,
    )
    rows = [
        {**run_episode(mission, world, s, p).summary()} for p in ("lookahead", "random") for s in (0, 1, 2)
    ]
    metrics = [("discounted_reward", "reward", None), ("mean_pd", "mean P_D", (0.0, 1.0))]
    yield (
        "evaluation",
        plots.evaluation_figure(aggregate(rows), metrics, "evaluation, seeds 0..2"),
        "seeds 0..2",
    )
    # two missions, a plug-in policy with a long path (its tick label must not break the layout)
    plugin = "/a/rather/long/directory/of/policies/my_policies.py:first_admissible_move"
    more = [{**r, "policy": p} for r in rows for p in (r["policy"], plugin)]
    more += [{**r, "mission": "another-mission"} for r in more]
    yield (
        "evaluation_plugin",
        plots.evaluation_figure(aggregate(more), metrics, "evaluation with a plug-in, seeds 0..2"),
        "with a plug-in",
    )


@pytest.fixture(scope="module")
def figures(paper: tuple[Mission, World], episode: EpisodeResult) -> dict[str, tuple[Figure, str]]:
    return {name: (fig, title) for name, fig, title in _figures(paper, episode)}


def _renderer(fig: Figure) -> Any:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _svg_text(data: bytes) -> str:
    root = ET.fromstring(data)
    return " ".join(
        "".join(el.itertext()) for el in root.iter() if el.tag.endswith("text")
    )  # svg.fonttype none: text elements, not glyph paths


def _ink_fraction(png: bytes) -> float:
    grey = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    return float(np.mean(grey < 250))  # not white


def _fig_texts(fig: Figure | SubFigure) -> list[Text]:
    """The figure's own title and bottom note (matplotlib keeps them as private attributes)."""
    figs = [fig, *getattr(fig, "subfigs", [])]  # the evaluation figure: a subfigure per mission
    texts = [getattr(f, name, None) for f in figs for name in ("_suptitle", "_supxlabel")]
    return [t for t in texts if t is not None]


def _titles(fig: Figure) -> str:
    parts = [ax.get_title() for ax in fig.axes]
    parts += [t.get_text() for t in _fig_texts(fig)]
    return " | ".join(parts)


NAMES = ("map", "roc", "trajectory", "curves", "evaluation", "evaluation_plugin")


@pytest.mark.parametrize("fmt", FIGURE_FORMATS)
@pytest.mark.parametrize("name", NAMES)
def test_every_figure_in_every_format_is_non_blank_and_sized_by_the_dpi(
    figures: dict[str, tuple[Figure, str]], tmp_path: Path, name: str, fmt: str
) -> None:
    fig, title = figures[name]
    w_in, h_in = fig.get_size_inches()
    dpi = 120 if fmt == "png" else DEFAULT_DPI
    path = FigureOutput(fmt, dpi).save(fig, tmp_path, name)
    assert path == tmp_path / f"{name}.{fmt}" and [p.name for p in tmp_path.iterdir()] == [path.name]
    data = path.read_bytes()
    plots.save_figure(Figure(figsize=(w_in, h_in)), tmp_path / f"blank.{fmt}", dpi)
    blank_size = (tmp_path / f"blank.{fmt}").stat().st_size
    assert len(data) > 3 * blank_size, (len(data), blank_size)  # far more than an empty canvas
    if fmt == "png":
        img = Image.open(io.BytesIO(data))
        assert img.size == (round(w_in * dpi), round(h_in * dpi))
        assert 0.015 < _ink_fraction(data) < 0.9
    elif fmt == "svg":
        root = ET.fromstring(data)
        assert root.attrib["width"] == f"{w_in * 72:g}pt" and root.attrib["height"] == f"{h_in * 72:g}pt"
        assert title in _svg_text(data)
        drawn = [e for e in root.iter() if e.tag.rpartition("}")[2] in ("path", "use", "image")]
        assert len(drawn) > 15  # lines, markers (use) and the map raster
    else:
        assert data.startswith(b"%PDF")
        box = re.search(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", data)
        assert box is not None
        assert float(box.group(1)) == pytest.approx(w_in * 72) and float(box.group(2)) == pytest.approx(
            h_in * 72
        )
        assert b"/FontFile2" in data and b"/Type3" not in data  # TrueType embedded, no Type 3 fonts


@pytest.mark.parametrize("name", NAMES)
def test_titles_name_what_was_flown(figures: dict[str, tuple[Figure, str]], name: str) -> None:
    fig, title = figures[name]
    assert title in _titles(fig)


def test_run_report_titles_name_mission_policy_and_seed_in_svg(
    paper: tuple[Mission, World], episode: EpisodeResult, tmp_path: Path
) -> None:
    mission, _ = paper
    write_report(tmp_path, mission, 2, episode.records, episode.belief, {}, FigureOutput("svg", 100))
    assert {p.name for p in tmp_path.iterdir()} == {"summary.json", "trajectory.svg", "curves.svg"}
    for name in ("trajectory.svg", "curves.svg"):
        text = _svg_text((tmp_path / name).read_bytes())
        assert "paper-4x4-t1: lookahead, seed 2" in text, name


@pytest.mark.parametrize("name", NAMES)
def test_nothing_is_clipped(figures: dict[str, tuple[Figure, str]], name: str) -> None:
    """Every axes with its ticks, labels and title, every figure legend and the figure titles lie
    inside the canvas (constrained layout)."""
    fig, _ = figures[name]
    r = _renderer(fig)
    canvas = fig.bbox
    boxes = [ax.get_tightbbox(r) for ax in fig.axes if ax.get_visible()]
    boxes += [leg.get_window_extent(r) for leg in fig.legends]
    boxes += [t.get_window_extent(r) for t in _fig_texts(fig)]
    assert boxes
    for b in boxes:
        assert b is not None
        assert b.x0 >= canvas.x0 - 1 and b.y0 >= canvas.y0 - 1, (name, b, canvas)
        assert b.x1 <= canvas.x1 + 1 and b.y1 <= canvas.y1 + 1, (name, b, canvas)


@pytest.mark.parametrize("name", NAMES)
def test_no_overlaps(figures: dict[str, tuple[Figure, str]], name: str) -> None:
    """Panels (with their ticks, labels and titles), colour bars, figure legends and figure titles
    do not overlap one another."""
    fig, _ = figures[name]
    r = _renderer(fig)
    boxes = [(f"axes {i} {ax.get_title()!r}", ax.get_tightbbox(r)) for i, ax in enumerate(fig.axes)]
    boxes += [(f"legend {i}", leg.get_window_extent(r)) for i, leg in enumerate(fig.legends)]
    boxes += [(f"figure text {t.get_text()!r}", t.get_window_extent(r)) for t in _fig_texts(fig)]
    for i, (na, a) in enumerate(boxes):
        for nb, b in boxes[i + 1 :]:
            assert a is not None and b is not None
            w = min(a.x1, b.x1) - max(a.x0, b.x0)
            h = min(a.y1, b.y1) - max(a.y0, b.y0)
            assert w <= 1 or h <= 1, f"{name}: {na} overlaps {nb}"


@pytest.mark.parametrize("name", NAMES)
def test_no_legend_covers_a_data_point(figures: dict[str, tuple[Figure, str]], name: str) -> None:
    fig, _ = figures[name]
    r = _renderer(fig)
    legends = list(fig.legends) + [leg for ax in fig.axes if (leg := ax.get_legend()) is not None]
    for leg in legends:
        box = leg.get_window_extent(r)
        for ax in fig.axes:
            for line in ax.lines:
                xy = np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float)
                xy = xy[np.all(np.isfinite(xy), axis=1)]
                if len(xy) == 0:
                    continue
                pts = ax.transData.transform(xy)
                inside = (
                    (pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0) & (pts[:, 1] < box.y1)
                )
                assert not inside.any(), (name, line.get_label(), xy[inside])


@pytest.mark.parametrize("name", ["map", "trajectory"])
def test_maps_have_the_occupancy_probability_colour_bar(
    figures: dict[str, tuple[Figure, str]], name: str
) -> None:
    fig, _ = figures[name]
    bars = [ax for ax in fig.axes if ax.get_ylabel() == plots.PROBABILITY_LABEL]
    assert len(bars) == 1
    assert bars[0].get_ylim() == pytest.approx((0.0, 1.0))
    images = [im for ax in fig.axes for im in ax.images]
    assert images and all(im.get_clim() == (0.0, 1.0) for im in images)  # every map on the same 0..1 scale


def test_curves_start_at_the_prior_before_the_first_move(
    paper: tuple[Mission, World], episode: EpisodeResult, figures: dict[str, tuple[Figure, str]]
) -> None:
    mission, _ = paper
    s = curve_series(mission, episode.records, episode.initial_true_pd)
    assert [r["step"] for r in episode.records] == list(range(13))  # no initial scan in this mission
    assert s["k"] == list(range(14))
    assert s["entropy_nats"][0] == pytest.approx(mission.grid.n_cells * math.log(2))
    assert s["entropy_nats"][1:] == [r["entropy_nats"] for r in episode.records]
    assert s["true_pd"][0] == episode.initial_true_pd and 0.0 <= s["true_pd"][0] <= 1.0
    assert s["true_pd"][1:] == [r["true_pd"] for r in episode.records]
    assert "prior" in s["initial_label"]
    fig, _ = figures["curves"]
    entropy_line = fig.axes[0].lines[0]
    x, y = np.asarray(entropy_line.get_xdata()), np.asarray(entropy_line.get_ydata())
    assert list(x[:2]) == [0, 1]
    assert y[0] == pytest.approx(mission.grid.n_cells * math.log(2))


def test_curves_start_at_the_initial_scan_when_there_is_one(paper: tuple[Mission, World]) -> None:
    mission, world = paper
    m2 = _with_initial_scan(mission)
    res = run_episode(m2, world, 4)
    assert res.records[0]["step"] == -1
    s = curve_series(m2, res.records, res.initial_true_pd)
    assert s["k"] == list(range(14)) and "initial scan" in s["initial_label"]
    assert s["entropy_nats"][0] == res.records[0]["entropy_nats"] < mission.grid.n_cells * math.log(2)
    # the two ways of knowing the true P_D at the start agree: the scan's record and the geometry
    assert s["true_pd"][0] == res.records[0]["true_pd"]
    assert res.initial_true_pd == pytest.approx(res.records[0]["true_pd"])
    assert initial_state(m2, res.records)["planned_pd"] == res.records[0]["planned_pd"]


def test_live_records_have_no_true_pd_curve(paper: tuple[Mission, World], episode: EpisodeResult) -> None:
    mission, _ = paper
    live = [
        {k: v for k, v in r.items() if k not in ("true_pd", "true_los", "noncentrality")}
        for r in episode.records
    ]
    s = curve_series(mission, live)
    assert s["true_pd"] is None and s["k"][0] == 0 and len(s["planned_pd"]) == 14


def test_svg_and_pdf_are_reproducible(
    paper: tuple[Mission, World], episode: EpisodeResult, tmp_path: Path
) -> None:
    """No creation date, stable ids: the same data drawn twice gives the same bytes."""
    mission, _ = paper
    ep = episode
    for fmt in ("svg", "pdf", "png"):
        files = []
        for stem in ("a", "b"):
            fig = plots.trajectory_figure(
                mission.grid, ep.belief.belief, ep.start_m, ep.positions_m, ep.target_m, "t"
            )
            files.append(FigureOutput(fmt).save(fig, tmp_path, stem).read_bytes())
        assert files[0] == files[1], fmt


def test_bad_format_or_dpi_is_refused_naming_the_value(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"format = 'bmp'"):
        FigureOutput("bmp")
    with pytest.raises(ValueError, match=r"dpi = 10\b"):
        FigureOutput("png", 10)
    with pytest.raises(ValueError, match=r"'tiff'"):
        plots.save_figure(Figure(), tmp_path / "x.tiff")
    assert list(tmp_path.iterdir()) == []


def test_trajectory_numbers_every_move_once(
    figures: dict[str, tuple[Figure, str]], episode: EpisodeResult
) -> None:
    """Each lattice point flown is labelled with its move numbers (a point flown twice: "2,4")."""
    fig, _ = figures["trajectory"]
    labels = [t.get_text() for t in fig.axes[0].texts]
    moves = sorted(int(k) for label in labels for k in label.split(","))
    assert moves == list(range(1, len(episode.positions_m) + 1))
    assert len(labels) == len(set(episode.positions_m))


@pytest.mark.parametrize("kept", [0, 1, 3])
def test_a_run_stopped_early_still_gets_its_figures(
    paper: tuple[Mission, World], tmp_path: Path, kept: int
) -> None:
    """A mission interrupted after 0, 1 (the initial scan only) or 3 records: the trajectory shows
    what was flown, the curves start at k = 0 and end where the run ended (none without records)."""
    mission, world = paper
    m2 = _with_initial_scan(mission)
    res = run_episode(m2, world, 6)
    records = res.records[:kept]
    write_report(tmp_path, m2, 6, records, res.belief, {}, FigureOutput("svg", 100))
    names = {p.name for p in tmp_path.iterdir()}
    assert "trajectory.svg" in names and ("curves.svg" in names) == (kept > 0)
    if kept:
        s = curve_series(m2, records)
        assert s["k"] == list(range(kept)) and s["entropy_nats"][0] == records[0]["entropy_nats"]
        assert "k = 0: initial scan at the start" in _svg_text((tmp_path / "curves.svg").read_bytes())


def test_policy_labels_are_short_and_keep_the_callable() -> None:
    assert plots.policy_label("lookahead") == "lookahead" and plots.policy_label("fixed:T1") == "fixed:T1"
    assert plots.policy_label("/x/y/mine.py:act") == "mine.py:act"
    assert plots.policy_label("pkg.sub.mod:act") == "mod:act"
    assert plots.policy_label("/x/gym_policies.py:first_admissible") == "gym_policies.py:\nfirst_admissible"
    assert all(len(line) <= 18 for line in plots.policy_label("m:" + "a" * 40).split("\n"))


def test_evaluation_panels_one_row_per_mission_a_colour_per_policy(
    figures: dict[str, tuple[Figure, str]],
) -> None:
    fig, _ = figures["evaluation_plugin"]
    rows = list(fig.subfigs)
    assert [_fig_texts(r)[0].get_text() for r in rows] == [
        "paper-4x4-t1 (3 seeds)",
        "another-mission (3 seeds)",
    ]
    colours: dict[str, set[str]] = {}
    for ax in fig.axes:
        labels = [t.get_text() for t in ax.get_xticklabels()]
        assert labels == ["lookahead", "my_policies.py:\nfirst_admissible_\u2026", "random"]
        for label, container in zip(labels, ax.containers, strict=True):
            assert isinstance(container, ErrorbarContainer)
            colours.setdefault(label, set()).add(str(container.lines[0].get_color()))
    assert all(len(c) == 1 for c in colours.values()) and len({next(iter(c)) for c in colours.values()}) == 3


def test_the_planned_pd_curve_says_which_detection_model_planned_it(
    paper: tuple[Mission, World], episode: EpisodeResult
) -> None:
    """The paper's P_D is planned on the MAP map; the belief model's is E[P_D | present] (model D.5)."""
    mission, _ = paper
    assert mission.policy.detection == "paper"
    assert curve_series(mission, episode.records)["planned_label"] == "P_D, planned (MAP-map LOS)"
    belief = mission.model_copy(update={"policy": mission.policy.model_copy(update={"detection": "belief"})})
    assert "expected LOS" in curve_series(belief, episode.records)["planned_label"]
