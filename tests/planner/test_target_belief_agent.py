"""The agent's target belief (docs/model.md C.8): the mission's ``target`` section (errors name field and
value), the belief kept per step and checkpointed, and the rule that neither the planner nor the daemon
reads the world's true target: the agent is built from the mission alone, and replaying one run's
measurements to an agent whose mission names a world with another target (or none) gives the same
decisions and beliefs."""

from __future__ import annotations

import ast
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from planner.agent import Agent
from planner.math.radar import Pose
from planner.mission import load_mission, mission_from_data
from planner.random_streams import measurement_rngs
from planner.validation import ConfigError
from sim.sensors import WorldSensors
from sim.world import load_world
from tests.paths import REPO_ROOT

MISSIONS = REPO_ROOT / "missions"
PAPER = MISSIONS / "paper-4x4-t2.yaml"


def _data(**over: Any) -> dict[str, Any]:
    data = load_mission(PAPER).model_dump(mode="json")
    data["policy"] = {**data["policy"], "detection": "belief", "horizon": 2}
    data["steps"] = 6
    data.update(over)
    return data


def _mission(**over: Any):  # type: ignore[no-untyped-def]
    return mission_from_data(_data(**over), "t.yaml", MISSIONS)


def _error(tmp_path: Path, data: dict[str, Any]) -> str:
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_mission(p)
    return str(exc.value)


@pytest.mark.parametrize(
    ("target", "expect"),
    [
        ({"prior": "region", "x_m": [1, 2]}, "needs y_m"),
        ({"prior": "points", "points_m": [[1, 1], [12, 3]]}, "points_m[1] = [12.0, 3.0] is outside the area"),
        ({"prior": "points", "points_m": [[1, 1]], "weights": [-1]}, "every weight must be > 0 (got -1.0)"),
        ({"prior": "points", "points_m": [[1, 1]], "weights": [1, 2]}, "weights has 2 entries, points_m 1"),
        ({"prior": "uniform", "at_m": [1, 1]}, "at_m = [1.0, 1.0] does not belong to prior = 'uniform'"),
        ({"prior": "region", "x_m": [3, 2], "y_m": [0, 1]}, "x_m = [3.0, 2.0]: lo must be <= hi"),
        ({"prior": "uniform", "presence_prior": 1.5}, "presence_prior"),
        ({"prior": "disc"}, "prior"),
    ],
)
def test_target_section_errors_name_field_and_value(
    tmp_path: Path, target: dict[str, Any], expect: str
) -> None:
    data = _data(target=target, target_m=None, world=str(MISSIONS / "worlds" / "paper-room.yaml"))
    msg = _error(tmp_path, data)
    assert "target" in msg and expect in msg, msg


def test_target_m_and_target_together_and_paper_with_a_prior_are_refused(tmp_path: Path) -> None:
    world = str(MISSIONS / "worlds" / "paper-room.yaml")
    msg = _error(tmp_path, _data(target={"prior": "uniform"}, world=world))
    assert "target_m = [10.0, 10.0] and target (prior = 'uniform') both given" in msg
    d = _data(target={"prior": "uniform"}, target_m=None, world=world)
    d["policy"]["detection"] = "paper"
    assert "policy.detection = 'paper'" in _error(tmp_path, d)


def test_priors_and_their_default_presence() -> None:
    m = _mission(target_m=None, target={"prior": "uniform"})
    tb = Agent(m, 0).target_belief
    assert tb is not None and tb.n_hypotheses == m.grid.n_cells and tb.p_present == 0.5
    assert np.allclose(tb.weights, 1.0 / m.grid.n_cells)
    reg = Agent(_mission(target_m=None, target={"prior": "region", "x_m": [8, 10], "y_m": [8, 10]}), 0)
    assert reg.target_belief is not None and reg.target_belief.n_hypotheses == 25
    known = Agent(_mission(), 0).target_belief  # target_m: the paper's known, present target
    assert known is not None and known.p_present == 1.0 and known.map_location_m() == (10.0, 10.0)
    assert Agent(_mission(target_m=None), 0).target_belief is None  # no hypothesis, as before


def _fly(agent: Agent, sensors: WorldSensors, seed: int, steps: int) -> list[dict[str, Any]]:
    out = []
    proximity = sensors.proximity(*agent.position_m)
    for k in range(steps):
        d = agent.decide(proximity)
        agent.apply(d)
        m = sensors.measure(Pose(*agent.position_m), measurement_rngs(seed, k))
        proximity = m.proximity
        rec = agent.observe(m.scan, m.detection.statistic)
        out.append({"decision": d.as_dict(), "record": rec.as_dict(), "m": m})
    return out


def test_the_agent_never_reads_the_true_target() -> None:
    """Same measurements -> same decisions and beliefs, whatever world (and target) the mission names;
    and no module of the planner's agent, policy or daemon code touches a world or its target."""
    world_a = load_world(MISSIONS / "worlds" / "paper-room-t2.yaml")
    sensors = WorldSensors(world_a, load_mission(PAPER).radar)
    base = {"target_m": None, "target": {"prior": "uniform"}}
    run_a = _fly(Agent(_mission(**base), 3), sensors, 3, 5)
    for world in (str(MISSIONS / "worlds" / "paper-room.yaml"), None):  # T1 instead of T2; no world
        replay = Agent(_mission(**base, world=world), 3)
        for step in run_a:
            m = step["m"]
            d = replay.decide(_prox_before(run_a, step, sensors))
            assert d.as_dict() | {"decision_time_s": 0} == step["decision"] | {"decision_time_s": 0}
            replay.apply(d)
            rec = replay.observe(m.scan, m.detection.statistic)
            got = {k: v for k, v in rec.as_dict().items() if k != "decision_time_s"}
            assert got == {k: v for k, v in step["record"].items() if k != "decision_time_s"}
    assert run_a[-1]["record"]["p_present"] != 0.5  # the belief did move with the measurements
    for path in [
        REPO_ROOT / "planner" / "agent.py",
        *sorted((REPO_ROOT / "planner" / "policy").glob("*.py")),
        *sorted((REPO_ROOT / "planner" / "service").glob("*.py")),
    ]:
        tree = ast.parse(path.read_text())
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not any(m == "sim" or m.startswith("sim.") for m in mods), path
        assert "world.target" not in path.read_text(), path


def _prox_before(run: list[dict[str, Any]], step: dict[str, Any], sensors: WorldSensors) -> np.ndarray:
    i = run.index(step)
    if i == 0:
        return sensors.proximity(*load_mission(PAPER).start_m)
    mask: np.ndarray = run[i - 1]["m"].proximity
    return mask


def test_checkpoint_restores_the_target_belief_and_continues_identically() -> None:
    world = load_world(MISSIONS / "worlds" / "paper-room-t2.yaml")
    mission = _mission(target_m=None, target={"prior": "points", "points_m": [[10, 10], [0, 10], [9, 1]]})
    sensors = WorldSensors(world, mission.radar)
    a = Agent(mission, 5)
    _fly(a, sensors, 5, 3)
    saved = json.loads(json.dumps(a.checkpoint()))
    b = Agent.restore(mission, 5, saved)
    assert a.target_belief is not None and b.target_belief is not None
    assert b.target_belief.as_dict() == a.target_belief.as_dict()
    assert b.checkpoint() == saved
    ra, rb = _fly(a, sensors, 50, 2), _fly(b, sensors, 50, 2)
    assert [r["record"]["p_present"] for r in ra] == [r["record"]["p_present"] for r in rb]
    assert [r["decision"]["action"] for r in ra] == [r["decision"]["action"] for r in rb]
    old = {k: v for k, v in saved.items() if k != "target"}  # a checkpoint from before the field
    c = Agent.restore(mission, 5, old)
    assert c.target_belief is not None and c.target_belief.p_present == 0.5
    bad = {**saved, "target": {**saved["target"], "points_m": [[1, 1]], "weights": [1.0]}}
    with pytest.raises(ValueError, match="checkpoint target belief: 1 hypotheses, the mission 3"):
        Agent.restore(mission, 5, bad)
