"""Property tests (issue 6 part 2), offline and fast: more than 10 000 generated cases in all.

(a) Random grids, beliefs, missions and proximity verdicts: a decision of every policy (look-ahead with
    a small horizon, greedy, random, sweep, frontier; via ``planner.agent.Agent``, with and without
    hover and epsilon) followed by ``planner.safety.guard_setpoint`` never yields a setpoint outside
    the geofence, into or through a believed-occupied cell, or a move the proximity verdict blocks;
    when the guard refuses, holding the current point is always accepted. Random worlds (random
    boxes): ``sim.offline.run_episode`` never enters a truly occupied cell nor leaves the area.
(b) The estimator: for any valid scan (non-negative finite energies from 0 and subnormals to 1e120 J,
    any pose inside the area, any clamp) the belief stays finite and within its clamp; an invalid scan
    raises ``ScanError`` and leaves the belief unchanged.
(c) Mission validation never raises anything but ``ConfigError`` for arbitrary YAML-ish data
    (recursive dicts / lists / scalars, mutations of a valid mission, raw text through a file).

Examples actually run are counted per test, each test checks it ran its budget (``BUDGET``: together
more than 10 000), and the counts are printed (``pytest -s``) and written to
``<pytest basetemp>/property_counts.json`` (per test worker: the tests spread over the workers).
The defects these generators found in other modules are fixed and kept fixed by the regression tests
at the end.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from planner.agent import Agent
from planner.math.grid import Grid
from planner.math.lattice import ACTIONS, SCAN_POSE_TOL_M, admissible_mask, move_admissible
from planner.math.occupancy import MAX_ENERGY_J, OccupancyGrid, Scan, ScanError
from planner.math.radar import Pose, RadarConfig
from planner.mission import Mission, load_mission, mission_from_data
from planner.random_streams import STREAM_DETECTOR, STREAM_RADAR, step_rng
from planner.safety import SafeSetpoint, UnsafeSetpoint, guard_setpoint
from planner.validation import ConfigError, validate_model
from sim.offline import run_episode
from sim.sensors import WorldSensors
from sim.world import World
from tests.paths import REPO_ROOT

pytestmark = [pytest.mark.timeout(600)]

REPO = REPO_ROOT
POLICIES = ("lookahead", "greedy", "random", "sweep", "frontier")
MIN_TOTAL = 10_000

PROPS = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)

#: examples that reached the property check, per test
COUNTS: Counter[str] = Counter()
#: what the checks saw (not asserted: liveness figures for the report)
STATS: Counter[str] = Counter()


@pytest.fixture(scope="module", autouse=True)
def report_counts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    t0 = time.monotonic()
    yield
    total = sum(COUNTS.values())
    out = {
        "total_cases": total,
        "per_test": dict(COUNTS),
        "stats": dict(STATS),
        "wall_s": round(time.monotonic() - t0, 1),
    }
    path = tmp_path_factory.getbasetemp() / "property_counts.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nproperty tests: {total} cases run ({dict(COUNTS)}); stats {dict(STATS)}; -> {path}")


def count(name: str) -> None:
    COUNTS[name] += 1


#: test -> (its counter, the cases it must bring to its check): its ``max_examples`` less 10 % (room
#: for hypothesis stopping short on a small search space). Each test checks its own budget (``budget``
#: below), so the tests need not share a worker; the budgets add up to more than ``MIN_TOTAL``.
BUDGET: dict[str, tuple[str, int]] = {
    "test_policy_decision_through_the_guard_is_always_safe": ("policy_guard", 4500),
    "test_guard_alone_never_returns_an_unsafe_setpoint": ("guard", 2700),
    "test_offline_episode_never_enters_an_occupied_cell_or_leaves_the_area": ("episode", 1350),
    "test_guarded_live_loop_never_flies_into_belief_or_truth": ("live_loop", 810),
    "test_belief_stays_finite_and_clamped_for_any_valid_scan": ("estimator", 2700),
    "test_invalid_scan_raises_scan_error_and_leaves_the_belief_unchanged": ("estimator_invalid", 540),
    "test_mission_validation_raises_only_config_error_for_arbitrary_data": ("mission_arbitrary", 2250),
    "test_mutated_valid_mission_raises_only_config_error": ("mission_mutated", 2250),
    "test_load_mission_from_a_file_raises_only_config_error": ("mission_file", 720),
}


@pytest.fixture(autouse=True)
def budget(request: pytest.FixtureRequest) -> Iterator[None]:
    """After a property test that passed: at least its budget of cases reached the property check."""
    entry = BUDGET.get(request.node.originalname)
    before, failed = COUNTS[entry[0]] if entry else 0, request.session.testsfailed
    yield
    if entry is not None and request.session.testsfailed == failed:  # a failure is reported already
        name, need = entry
        ran = COUNTS[name] - before
        assert ran >= need, f"{request.node.originalname}: {ran} cases reached the check, fewer than {need}"


# --- strategies: grids, beliefs, missions ---------------------------------------------------------


#: Cell sizes of the generated areas (a 1 m move crosses 3 intermediate cells of 0.25 m).
ALL_CELLS = (0.5, 0.5, 1.0, 0.25)
GUARDED_CELLS = ALL_CELLS


@st.composite
def areas(draw: st.DrawFn, max_cells: int = 14, cells: tuple[float, ...] = GUARDED_CELLS) -> dict[str, float]:
    """A mission area: cells of 0.25 / 0.5 / 1 m, origins on 0.5 m or 0.1 m (not binary-exact) steps."""
    cell = draw(st.sampled_from(cells))
    nmax = max_cells if cell >= 0.5 else max_cells // 2 + 2
    kx, ky = draw(st.integers(2, nmax)), draw(st.integers(2, nmax))
    step = draw(st.sampled_from([0.5, 0.5, 0.5, 0.1]))
    x0, y0 = draw(st.integers(-10, 10)) * step, draw(st.integers(-10, 10)) * step
    return {
        "x_min_m": x0,
        "x_max_m": x0 + kx * cell,
        "y_min_m": y0,
        "y_max_m": y0 + ky * cell,
        "cell_m": cell,
    }


def _grid(area: dict[str, float]) -> Grid:
    return Grid(area["x_min_m"], area["x_max_m"], area["y_min_m"], area["y_max_m"], area["cell_m"])


def _cell_centre(grid: Grid, draw: st.DrawFn) -> list[float]:
    i, j = draw(st.integers(0, grid.nx - 1)), draw(st.integers(0, grid.ny - 1))
    return list(grid.centre_m(i, j))


@st.composite
def policies(draw: st.DrawFn) -> dict[str, Any]:
    name = draw(st.sampled_from(POLICIES))
    p: dict[str, Any] = {
        "name": name,
        "hover": draw(st.booleans()),
        "epsilon": draw(st.booleans()),
        "reward": {"mode": draw(st.sampled_from(["scaled", "paper_raw", "linear", "gain"]))},
    }
    if name == "lookahead":
        p["horizon"] = draw(st.integers(1, 3))
        p["predicted"] = draw(st.sampled_from(["A", "A", "B"]))
        p["prune"] = draw(st.booleans())
    if name == "sweep":
        p["sweep_lane_steps"] = draw(st.integers(1, 3))
    if name == "frontier":
        p["frontier_unknown"] = draw(st.sampled_from([0.05, 0.2, 0.45]))
    return p


@st.composite
def radars(draw: st.DrawFn) -> dict[str, Any]:
    r: dict[str, Any] = {"array": "4x4"}
    if draw(st.integers(0, 4)) == 0:
        r["occlusion"] = True
    r["beams"] = draw(st.sampled_from(["all", "all", "nearest", "mainlobe"]))
    return r


@st.composite
def missions(draw: st.DrawFn, max_cells: int = 14, max_steps: int = 20) -> dict[str, Any]:
    area = draw(areas(max_cells))
    grid = _grid(area)
    data: dict[str, Any] = {
        "name": "prop",
        "area": area,
        "start_m": _cell_centre(grid, draw),
        "altitude_m": draw(st.sampled_from([1.5, 0.5, 3.0])),
        "steps": draw(st.integers(1, max_steps)),
        "radar": draw(radars()),
        "belief": {"clamp": draw(st.sampled_from([math.log(999.0), 0.5, 3.0, 15.0]))},
        "policy": draw(policies()),
    }
    if draw(st.booleans()):
        data["target_m"] = [
            draw(st.floats(area["x_min_m"], area["x_max_m"])),
            draw(st.floats(area["y_min_m"], area["y_max_m"])),
        ]
    return data


def belief_logodds(grid: Grid, clamp: float, style: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = grid.shape
    if style == "uniform":
        return rng.uniform(-clamp, clamp, shape)
    if style == "saturated":
        return np.where(rng.random(shape) < 0.3, clamp, -clamp)
    if style == "prior":
        return np.zeros(shape)
    if style == "sparse":  # mostly unknown, a few believed-occupied cells
        lo = np.zeros(shape)
        lo[rng.random(shape) < 0.15] = clamp * rng.uniform(1e-6, 1.0)
        return lo
    # "walls": believed-occupied lines next to believed-free space
    lo = np.full(shape, -clamp / 2)
    lo[rng.integers(shape[0]), :] = clamp
    lo[:, rng.integers(shape[1])] = clamp / 3
    return lo


@st.composite
def decision_cases(draw: st.DrawFn) -> tuple[Mission, int, dict[str, Any], np.ndarray]:
    """(mission, seed, checkpoint of an agent somewhere on its lattice, 4-move proximity verdict)."""
    data = draw(missions())
    mission = validate_model(Mission, data, "prop")
    grid = mission.grid
    seed = draw(st.integers(0, 2**31 - 1))
    agent = Agent(mission, seed)
    ck = agent.checkpoint()
    sx, sy = mission.start_m
    i_lo, i_hi = math.ceil(grid.x_min_m - sx - 1e-9), math.floor(grid.x_max_m - sx + 1e-9)
    j_lo, j_hi = math.ceil(grid.y_min_m - sy - 1e-9), math.floor(grid.y_max_m - sy + 1e-9)
    off = [draw(st.integers(i_lo, i_hi)), draw(st.integers(j_lo, j_hi))]
    n_hist = draw(st.integers(0, 4))
    hist = [[0, 0]] + [[draw(st.integers(i_lo, i_hi)), draw(st.integers(j_lo, j_hi))] for _ in range(n_hist)]
    style = draw(st.sampled_from(["uniform", "saturated", "prior", "sparse", "walls"]))
    lo = belief_logodds(grid, mission.belief.clamp, style, draw(st.integers(0, 2**32 - 1)))
    ck.update(
        step=draw(st.integers(0, mission.steps - 1)),
        phase="decide",
        offset=off,
        history=[*hist, off],
        logodds=lo.tolist(),
        observed=(np.abs(lo) > 0).tolist(),
    )
    prox = np.array(draw(st.lists(st.booleans(), min_size=4, max_size=4)), dtype=bool)
    return mission, seed, ck, prox


# --- (a) policy decision + guard ------------------------------------------------------------------


def cells_on_move(grid: Grid, frm: tuple[float, float], to: tuple[float, float]) -> list[tuple[int, int]]:
    """Independent oracle: every cell whose centre lies on the segment ``frm -> to`` after ``frm``
    (for 0.5 m cells: the half-way cell and the destination). With 1 m cells the half-way point is on
    the border of the origin's own cell, which a move does not need to be free."""
    n = max(1, round(math.dist(frm, to) / grid.cell_m))
    out = set()
    for k in range(1, n + 1):
        t = k / n
        x, y = frm[0] + t * (to[0] - frm[0]), frm[1] + t * (to[1] - frm[1])
        out.add(grid.index(x, y))
    return sorted(out)


def check_setpoint(
    grid: Grid,
    occupied: np.ndarray,
    frm: tuple[float, float],
    sp: SafeSetpoint,
    proximity: np.ndarray | None,
    max_alt: float = 3.0,
) -> None:
    assert math.isfinite(sp.x_m) and math.isfinite(sp.y_m)
    assert grid.contains(sp.x_m, sp.y_m), f"setpoint {sp} outside the geofence"
    assert 0.0 < sp.altitude_m <= max_alt
    if (sp.x_m, sp.y_m) == frm:
        return
    dx, dy = round(sp.x_m - frm[0], 6), round(sp.y_m - frm[1], 6)
    assert math.isclose(abs(dx) + abs(dy), 1.0) and (dx == 0 or dy == 0), f"not a lattice move: {dx}, {dy}"
    for ij in cells_on_move(grid, frm, (sp.x_m, sp.y_m)):
        assert not occupied[ij], f"move {frm} -> {sp} enters or crosses believed-occupied cell {ij}"
    if proximity is not None:
        a = ACTIONS.index((dx, dy))
        assert proximity[a], f"move {frm} -> {sp} is blocked by the proximity verdict {proximity}"


@settings(PROPS, max_examples=5000)
@given(decision_cases())
def test_policy_decision_through_the_guard_is_always_safe(
    case: tuple[Mission, int, dict[str, Any], np.ndarray],
) -> None:
    mission, seed, ck, prox = case
    agent = Agent.restore(mission, seed, ck)
    grid = mission.grid
    frm = agent.position_m
    verdict = np.append(prox, True) if mission.policy.hover else prox
    d = agent.decide(verdict)
    occupied = agent.belief.map_hat()
    alt = mission.altitude_m
    # the policy never chooses a move the guard must refuse (a refusal would abort a live mission)
    try:
        sp = guard_setpoint(grid, occupied, frm, d.position_m, alt, prox)
    except UnsafeSetpoint as exc:
        raise AssertionError(f"the guard refused the policy's own decision {d}: {exc}") from exc
    STATS["guard_accepted_" + ("hold" if (sp.x_m, sp.y_m) == frm else "move")] += 1
    assert (sp.x_m, sp.y_m) == d.position_m
    check_setpoint(grid, occupied, frm, sp, prox)
    # the decision itself always respects the proximity verdict and the geofence (Agent's mask)
    assert grid.contains(*d.position_m)
    if d.action < 4:
        assert prox[d.action]
    STATS[f"policy_{mission.policy.name}"] += 1
    count("policy_guard")


@st.composite
def guard_inputs(
    draw: st.DrawFn,
) -> tuple[Grid, np.ndarray, tuple[float, float], tuple[float, float], float, Any]:
    """Arbitrary guard inputs on random grids: lattice and off-lattice points, NaN/inf, far away."""
    grid = _grid(draw(areas()))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    occ = rng.random(grid.shape) < draw(st.sampled_from([0.0, 0.2, 0.5, 0.9]))
    frm = tuple(_cell_centre(grid, draw))
    weird = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, 0.5, 1.0 + 1e-12])
    kind = draw(st.integers(0, 3))
    if kind == 0:
        dx, dy = draw(st.sampled_from([(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.0, 0.0)]))
        to = (frm[0] + dx, frm[1] + dy)
    elif kind == 1:
        to = (draw(weird), draw(weird))
    elif kind == 2:
        to = (frm[0] + draw(st.floats(-3, 3)), frm[1] + draw(st.floats(-3, 3)))
    else:
        frm = (draw(st.floats(-50, 50)), draw(st.floats(-50, 50)))
        to = (frm[0] + draw(st.sampled_from([1.0, 0.0, -1.0])), frm[1])
    prox = draw(st.one_of(st.none(), st.lists(st.booleans(), min_size=4, max_size=4).map(np.array)))
    alt = draw(st.sampled_from([1.5, 0.0, -1.0, 3.0, 3.0001, math.nan, math.inf]))
    return grid, occ, (float(frm[0]), float(frm[1])), (float(to[0]), float(to[1])), alt, prox


@settings(PROPS, max_examples=3000)
@given(guard_inputs())
def test_guard_alone_never_returns_an_unsafe_setpoint(case: Any) -> None:
    grid, occ, frm, to, alt, prox = case
    try:
        sp = guard_setpoint(grid, occ, frm, to, alt, prox)
    except UnsafeSetpoint as exc:
        assert str(exc)
    else:
        check_setpoint(grid, occ, frm, sp, prox)
    count("guard")


# --- (a) offline episodes in random worlds -----------------------------------------------------------


@st.composite
def worlds_and_missions(draw: st.DrawFn) -> tuple[Mission, World, int]:
    data = draw(missions(max_cells=10, max_steps=8))
    data["policy"]["horizon"] = min(data["policy"].get("horizon", 1), 2)
    data["policy"]["initial_scan"] = draw(st.booleans())
    area = data["area"]
    grid = _grid(area)
    boxes = []
    for _ in range(draw(st.integers(0, 4))):
        (x0, y0), (x1, y1) = _cell_centre(grid, draw), _cell_centre(grid, draw)
        boxes.append({"x_m": sorted([x0, x1]), "y_m": sorted([y0, y1])})
    world = World.model_validate({"name": "random", "area": area, "objects": boxes})
    occ = world.occupancy()
    # a start with no admissible first move is an input error (sim.world.check_world), not an episode
    free = [ij for ij in np.argwhere(~occ) if admissible_mask(grid, occ, *grid.centre_m(*map(int, ij))).any()]
    assume(len(free) > 0)
    i, j = free[draw(st.integers(0, len(free) - 1))]
    data["start_m"] = list(grid.centre_m(int(i), int(j)))
    mission = validate_model(Mission, data, "prop")
    return mission, world, draw(st.integers(0, 2**31 - 1))


@settings(PROPS, max_examples=1500)
@given(worlds_and_missions())
def test_offline_episode_never_enters_an_occupied_cell_or_leaves_the_area(
    case: tuple[Mission, World, int],
) -> None:
    mission, world, seed = case
    grid, truth = mission.grid, world.occupancy()
    result = run_episode(mission, world, seed)
    pts: list[tuple[float, float]] = [mission.start_m, *result.positions_m]
    assert len(pts) == mission.steps + 1
    for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        assert grid.contains(*b), f"step {k}: {b} outside the area"
        assert not world.is_blocked(*b), f"step {k}: {b} is inside an object"
        if a != b:
            dx, dy = b[0] - a[0], b[1] - a[1]
            assert math.isclose(abs(dx) + abs(dy), 1.0), f"step {k}: {a} -> {b} is not a 1 m move"
            assert move_admissible(grid, truth, a[0], a[1], dx, dy), f"step {k}: {a} -> {b} crosses an object"
            for ij in cells_on_move(grid, a, b):
                assert not truth[ij], f"step {k}: {a} -> {b} crosses occupied cell {ij}"
    assert result.metrics["collisions"] == 0
    assert np.isfinite(result.belief.logodds).all()
    STATS["episode_steps"] += mission.steps
    count("episode")


@settings(PROPS, max_examples=900)
@given(worlds_and_missions())
def test_guarded_live_loop_never_flies_into_belief_or_truth(case: tuple[Mission, World, int]) -> None:
    """The daemon's loop offline: proximity from the true world, decide, guard, fly, scan. Accepted
    setpoints are checked against the belief (guard property) and the truth (no collision); a refusal
    of the policy's own decision would abort the live mission, so it fails the test."""
    mission, world, seed = case
    grid, truth = mission.grid, world.occupancy()
    sensors = WorldSensors(world, mission.radar)
    agent = Agent(mission, seed)
    if agent.awaiting_initial_scan:
        x, y = agent.position_m
        agent.observe_initial(sensors.scan(Pose(x, y), step_rng(seed, STREAM_RADAR + 1000, 0)), 0.0)
    for k in range(mission.steps):
        frm = agent.position_m
        prox = sensors.proximity(*frm)
        d = agent.decide(np.append(prox, True) if mission.policy.hover else prox)
        occupied = agent.belief.map_hat()
        try:
            sp = guard_setpoint(grid, occupied, frm, d.position_m, mission.altitude_m, prox)
        except UnsafeSetpoint as exc:
            raise AssertionError(f"step {k}: the guard refused the policy's decision {d}: {exc}") from exc
        check_setpoint(grid, occupied, frm, sp, prox)
        check_setpoint(grid, truth, frm, sp, prox)  # the truth: no collision
        agent.apply(d)
        x, y = agent.position_m
        det = sensors.detection(x, y, step_rng(seed, STREAM_DETECTOR, k))
        agent.observe(sensors.scan(Pose(x, y), step_rng(seed, STREAM_RADAR, k)), det.statistic)
        STATS["live_loop_steps"] += 1
    STATS["live_loop_completed"] += 1
    count("live_loop")


# --- (b) the estimator ----------------------------------------------------------------------------

#: The largest bin energy ``validate_scan`` accepts (larger ones are rejected as corrupt).
KNOWN_ENERGY_OVERFLOW_J = MAX_ENERGY_J

energies = st.one_of(
    st.floats(0.0, 1e-12),  # around the noise energy E_n ~ 3e-18 J
    st.floats(0.0, KNOWN_ENERGY_OVERFLOW_J),
    st.sampled_from([0.0, 5e-324, 2.2e-308, 1e-300, 3.4e-18, 1e-9, 1e-3, KNOWN_ENERGY_OVERFLOW_J]),
)


@st.composite
def scan_cases(draw: st.DrawFn) -> tuple[Grid, RadarConfig, float, np.ndarray, list[Scan]]:
    grid = _grid(draw(areas(max_cells=12, cells=ALL_CELLS)))
    radar = RadarConfig(
        array=draw(st.sampled_from(["4x4", "4x4", "10x10"])),
        occlusion=draw(st.booleans()),
        beams=draw(st.sampled_from(["all", "nearest", "mainlobe"])),
        steering=draw(st.sampled_from(["full", "front"])),
    )
    clamp = draw(st.sampled_from([math.log(999.0), 0.1, 1.0, 10.0, 50.0]))
    lo0 = belief_logodds(
        grid, clamp, draw(st.sampled_from(["uniform", "saturated", "prior"])), draw(st.integers(0, 9))
    )
    shape = (radar.n_directions, radar.n_bins)
    scans = []
    for _ in range(draw(st.integers(1, 3))):
        style = draw(st.integers(0, 2))
        if style == 0:  # one value everywhere
            e = np.full(shape, draw(energies))
        elif style == 1:  # a few values scattered
            vals = draw(st.lists(energies, min_size=1, max_size=8))
            rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
            e = rng.choice(np.array(vals, dtype=float), size=shape)
        else:  # noise around E_n times a random scale
            rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
            scale = draw(st.sampled_from([1.0, 10.0, 1e6, 1e-6]))
            e = np.abs(rng.normal(1.0, 0.5, shape)) * radar.noise_energy_j * scale
        pose = Pose(
            draw(st.floats(grid.x_min_m, grid.x_max_m)),
            draw(st.floats(grid.y_min_m, grid.y_max_m)),
            draw(st.floats(-10.0, 10.0)),
        )
        scans.append(Scan(e, pose))
    return grid, radar, clamp, lo0, scans


@settings(PROPS, max_examples=3000)
@given(scan_cases())
def test_belief_stays_finite_and_clamped_for_any_valid_scan(
    case: tuple[Grid, RadarConfig, float, np.ndarray, list[Scan]],
) -> None:
    grid, radar, clamp, lo0, scans = case
    og = OccupancyGrid(grid, radar, clamp=clamp, paper_form=bool(len(scans) % 2))
    og.logodds = lo0.copy()
    for scan in scans:
        og.update(scan)
        lo = og.logodds
        assert np.isfinite(lo).all(), f"non-finite log-odds after a scan at {scan.pose}"
        assert (np.abs(lo) <= clamp).all(), f"log-odds beyond the clamp {clamp}: {np.abs(lo).max()}"
        b = og.belief
        assert np.isfinite(b).all() and (b >= 0).all() and (b <= 1).all()
        assert math.isfinite(og.entropy())
    count("estimator")


@st.composite
def invalid_scans(draw: st.DrawFn) -> tuple[Grid, RadarConfig, Scan]:
    grid = _grid(draw(areas(max_cells=8, cells=ALL_CELLS)))
    radar = RadarConfig(array="4x4")
    shape = (radar.n_directions, radar.n_bins)
    kind = draw(st.integers(0, 4))
    e: Any = np.full(shape, radar.noise_energy_j)
    pose = Pose(grid.x_min_m, grid.y_min_m)
    if kind == 0:
        e = np.full((shape[0], shape[1] + draw(st.integers(1, 3))), 1e-18)
    elif kind == 1:
        e = e.copy()
        e[draw(st.integers(0, shape[0] - 1)), draw(st.integers(0, shape[1] - 1))] = draw(
            st.sampled_from([math.nan, math.inf, -math.inf, -1e-30, -1.0])
        )
    elif kind == 2:
        outside = [grid.x_max_m + SCAN_POSE_TOL_M + 0.1, grid.x_min_m - SCAN_POSE_TOL_M - 1e-6]
        pose = Pose(draw(st.sampled_from([math.nan, *outside, 1e308])), 0.0)
    elif kind == 3:
        e = e.astype(complex)
    else:
        e = np.array([["a"] * shape[1]] * shape[0])
    return grid, radar, Scan(e, pose)


@settings(PROPS, max_examples=600)
@given(invalid_scans())
def test_invalid_scan_raises_scan_error_and_leaves_the_belief_unchanged(
    case: tuple[Grid, RadarConfig, Scan],
) -> None:
    grid, radar, scan = case
    og = OccupancyGrid(grid, radar)
    og.logodds = np.random.default_rng(0).uniform(-1, 1, grid.shape)
    before, obs = og.logodds.copy(), og.observed.copy()
    with pytest.raises(ScanError):
        og.update(scan)
    assert np.array_equal(og.logodds, before) and np.array_equal(og.observed, obs)
    count("estimator_invalid")


# --- (c) mission validation ---------------------------------------------------------------------

VALID_MISSION: dict[str, Any] = yaml.safe_load((REPO / "missions/default.yaml").read_text())
VALID_MISSION.pop("world")  # resolved against the mission directory: kept out of the base dict

KEYS = sorted(
    {"name", "description", "area", "start_m", "altitude_m", "steps", "radar", "belief", "detector"}
    | {"target_m", "policy", "world", "flight", "x_min_m", "x_max_m", "cell_m", "array", "clamp"}
    | {"horizon", "gamma", "trajectory", "origin_ned_m", "vehicle_id", "link", "reward", "mode"}
)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(st.characters(blacklist_categories=["Cs"]), max_size=20),
    st.sampled_from(["T1", "lookahead", "fixed", "10x10", "4x4", "uav1", "", "nan", "-inf", "1e400"]),
)
yamlish = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=8)), inner, max_size=6),
    ),
    max_leaves=25,
)


def check_mission(data: object, base_dir: Path) -> Mission | None:
    try:
        m = mission_from_data(data, "prop", base_dir)
    except ConfigError as exc:
        assert str(exc)
        return None
    assert isinstance(m, Mission)
    return m


@settings(PROPS, max_examples=2500)
@given(yamlish)
def test_mission_validation_raises_only_config_error_for_arbitrary_data(data: object) -> None:
    check_mission(data, REPO / "missions")
    count("mission_arbitrary")


def _paths(d: object, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(d, dict):
        for k, v in d.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out += _paths(v, (*prefix, i))
    return out


MUTATION_PATHS = [p for p in _paths(VALID_MISSION) if p]


@st.composite
def mutated_missions(draw: st.DrawFn) -> dict[str, Any]:
    data = json.loads(json.dumps(VALID_MISSION))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(MUTATION_PATHS))
        parent: Any = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            last = path[-1]
            op = draw(st.integers(0, 3))
            if op == 0 and isinstance(parent, dict):
                parent.pop(last, None)
            elif op == 1 and isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=6))] = draw(scalars)
            else:
                parent[last] = draw(yamlish)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced the parent
    if draw(st.booleans()):
        data["world"] = draw(
            st.sampled_from(["worlds/paper-room.yaml", "worlds/none.yaml", "/", "", ".", "worlds"])
        )
    return data


@settings(PROPS, max_examples=2500)
@given(mutated_missions())
@example(VALID_MISSION)
def test_mutated_valid_mission_raises_only_config_error(data: dict[str, Any]) -> None:
    check_mission(data, REPO / "missions")
    count("mission_mutated")


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("missions")
    (d / "worlds").mkdir()
    (d / "worlds/paper-room.yaml").write_text((REPO / "missions/worlds/paper-room.yaml").read_text())
    return d


no_surrogates = st.characters(blacklist_categories=["Cs"])


@settings(PROPS, max_examples=800)
@given(
    text=st.one_of(
        yamlish.map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
        mutated_missions().map(yaml.safe_dump),
        st.text(no_surrogates, max_size=200),
        st.sampled_from(
            ["{", "a: [1,", "!!python/object:os.system ls", "a: *b", "\t- x", "--- |\n  x", "\x00"]
        ),
    )
)
def test_load_mission_from_a_file_raises_only_config_error(mission_dir: Path, text: str) -> None:
    path = mission_dir / "m.yaml"
    path.write_text(text, encoding="utf-8")
    try:
        m = load_mission(path)
    except ConfigError as exc:
        assert str(exc)
    else:
        assert isinstance(m, Mission)
    count("mission_file")


# --- the budget ---------------------------------------------------------------------------------


def test_zz_property_budget_was_met() -> None:
    """The property tests' budgets (each checked by its own test, ``budget``) add up to at least
    10 000 cases, and every property test of this module has one."""
    assert sum(need for _, need in BUDGET.values()) >= MIN_TOTAL, BUDGET
    given_tests = {n for n, f in globals().items() if n.startswith("test_") and hasattr(f, "hypothesis")}
    assert given_tests == BUDGET.keys(), given_tests ^ BUDGET.keys()
    counters = [c for c, _ in BUDGET.values()]
    assert len(set(counters)) == len(counters), counters  # one counter per test


# --- regression tests for the defects these generators found (all fixed) ---------------------------------


def test_regression_astronomic_energies_give_a_nan_belief() -> None:
    grid, radar = Grid(0, 5, 0, 5, 0.5), RadarConfig(array="4x4")
    og = OccupancyGrid(grid, radar)
    e = np.full((radar.n_directions, radar.n_bins), 1e150)  # finite, non-negative: passes validate_scan
    try:
        with np.errstate(all="ignore"):
            og.update(Scan(e, Pose(2.0, 2.0)))
    except ScanError:
        return  # rejecting it is a fix too
    assert np.isfinite(og.logodds).all() and (np.abs(og.logodds) <= og.clamp).all()


@pytest.mark.parametrize("value", ["~nosuchuser_radarnav/w.yaml", "w\x00.yaml", "w" * 300])
@pytest.mark.parametrize("key", ["world", "trajectory"])
def test_unusable_path_values_are_config_errors(key: str, value: str) -> None:
    """Found by the generators above (fixed in planner/mission.py, 9d9d5e3): kept as a regression."""
    data = json.loads(json.dumps(VALID_MISSION))
    if key == "world":
        data["world"] = value
    else:
        data["policy"] = {"name": "fixed", "trajectory": value}
    with pytest.raises(ConfigError):
        mission_from_data(data, "prop", REPO / "missions")


def test_regression_guard_refuses_lattice_moves_of_non_binary_origins() -> None:
    """A valid mission whose area starts at 0.3 m: the agent's 1 m moves are (x + 1.0) - x != 1.0."""
    area = {"x_min_m": 0.3, "x_max_m": 10.3, "y_min_m": 0.1, "y_max_m": 10.1, "cell_m": 0.5}
    m = validate_model(Mission, {"name": "p", "area": area, "start_m": [1.3, 4.6]}, "p")
    occ = np.zeros(m.grid.shape, dtype=bool)
    for x, y in [(1.3, 4.6), (2.3, 4.6), (5.3, 7.6)]:
        for dx, dy in ACTIONS:
            to = (x + dx, y + dy)
            guard_setpoint(m.grid, occ, (x, y), to, 1.5, np.ones(4, dtype=bool))


def test_regression_mission_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_bytes(b'name: x\ndescription: "\xff\xfe"\n')
    with pytest.raises(ConfigError):
        load_mission(path)


def test_regression_guard_lets_a_move_cross_an_occupied_cell_of_a_fine_grid() -> None:
    """cell_m = 0.25 (a valid mission area): the 1 m move 0.25 -> 1.25 crosses the cells at 0.5, 0.75
    and 1.0; only 0.75 is checked, so a believed-occupied cell at 0.5 is flown through."""
    grid = Grid(0.0, 0.5, 0.0, 1.25, 0.25)
    occ = np.zeros(grid.shape, dtype=bool)
    occ[grid.index(0.0, 0.5)] = True
    with pytest.raises(UnsafeSetpoint):
        guard_setpoint(grid, occ, (0.0, 0.25), (0.0, 1.25), 1.5, np.ones(4, dtype=bool))
