"""The run figure's target-belief panel and the summary's belief keys (planner/report/plots.py,
run_report.py) for a real offline run with a uniform target-location prior
(planner/policy/target_prior.py)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from planner.policy.target_prior import TargetPrior
from planner.report.figure_output import FigureOutput
from planner.report.plots import draw_target_belief, new_figure
from planner.report.run_report import write_report, write_steps
from sim.offline import EpisodeResult, load_sim_mission, run_episode
from tests.paths import REPO_ROOT

TINY = REPO_ROOT / "tests" / "missions" / "gym-tiny.yaml"


@pytest.fixture(scope="module")
def uniform_run() -> tuple[object, EpisodeResult]:
    mission, world = load_sim_mission(TINY)
    mission = mission.model_copy(update={"target_m": None, "target": TargetPrior(prior="uniform")})
    return mission, run_episode(mission, world, 3)


def _svg_text(path: Path) -> str:
    return " ".join(re.findall(r">([^<>]+)<", path.read_text(encoding="utf-8")))


def test_the_run_figure_shows_the_location_posterior_beside_the_map(
    uniform_run: tuple[object, EpisodeResult], tmp_path: Path
) -> None:
    mission, res = uniform_run
    tb = res.target_belief
    assert tb is not None and tb.n_hypotheses == mission.grid.n_cells  # uniform over every cell
    write_steps(tmp_path, res.records)
    summary = write_report(
        tmp_path, mission, 3, res.records, res.belief, {}, FigureOutput("svg", 80), target_belief=tb
    )
    text = _svg_text(tmp_path / "trajectory.svg")
    assert f"P(present) = {tb.p_present:.3f}" in text
    assert "target-location posterior" in text and "MAP target location" in text
    assert "P(target in cell | present)" in text
    last = res.steps[-1]
    assert summary["final_p_present"] == pytest.approx(last["p_present"]) == pytest.approx(tb.p_present)
    assert summary["final_target_map_m"] == pytest.approx(list(tb.map_location_m()))
    assert json.loads((tmp_path / "summary.json").read_text())["final_p_error"] == last["p_error"]
    step_keys = json.loads((tmp_path / "steps.jsonl").read_text().splitlines()[-1])
    assert {"p_present", "target_map_m", "target_std_m", "p_error"} <= set(step_keys)


def test_the_heat_map_is_the_posterior_per_cell(uniform_run: tuple[object, EpisodeResult]) -> None:
    """Each hypothesis' weight lands in its cell: the image sums to 1 and peaks at the MAP location."""
    mission, res = uniform_run
    tb = res.target_belief
    g = mission.grid
    fig = new_figure((4.0, 4.0))
    ax = fig.subplots()
    im = draw_target_belief(ax, g, tb.points_m, tb.weights, tb.p_present, tb.map_location_m())
    heat = np.asarray(im.get_array()).T  # (nx, ny)
    assert heat.shape == g.shape and heat.sum() == pytest.approx(1.0, abs=1e-12)
    mx, my = tb.map_location_m()
    at_map = heat[round((mx - g.x_min_m) / g.cell_m), round((my - g.y_min_m) / g.cell_m)]
    assert at_map == heat.max() == pytest.approx(tb.weights.max(), rel=1e-12)
    assert ax.get_title() == f"target-location posterior, P(present) = {tb.p_present:.3f}"


def test_a_known_point_target_gets_no_panel(tmp_path: Path) -> None:
    """The paper's known target (one hypothesis, P1 = 1) leaves the run figure the map alone."""
    mission, world = load_sim_mission(TINY)
    res = run_episode(mission, world, 3)
    tb = res.target_belief
    assert tb is not None and len(tb.weights) == 1 and tb.p_present == 1.0
    write_report(tmp_path, mission, 3, res.records, res.belief, {}, FigureOutput("svg", 80), target_belief=tb)
    assert "target-location posterior" not in _svg_text(tmp_path / "trajectory.svg")
