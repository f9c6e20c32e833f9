"""The run directory's report of a live mission: summary.json, figures, ROS map export."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from planner.agent import Agent
from planner.mission import Mission
from planner.report.map_export import export_map
from planner.report.plots import plot_curves, plot_trajectory


def write_report(run_dir: Path, mission: Mission, seed: int, agent: Agent, result: Any) -> dict[str, Any]:
    """Write ``summary.json``, ``trajectory.png``, ``curves.png`` and ``map.pgm``/``map.yaml``."""
    records = [r for r in agent.records if r.step >= 0]
    positions = [r.position_m for r in records]
    summary: dict[str, Any] = {
        "mission": mission.name,
        "seed": seed,
        "status": result.status,
        "reason": result.reason,
        "steps_done": agent.step,
        "steps": mission.steps,
        "trajectory_m": [list(p) for p in positions],
        "final_entropy_nats": agent.belief.entropy(),
        "n_observed": int(agent.belief.observed.sum()),
        "detections": sum(1 for r in records if r.detected),
        "final_planned_pd": records[-1].planned_pd if records else None,
        "counters": result.counters,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    grid = mission.grid
    plot_trajectory(
        run_dir / "trajectory.png",
        grid,
        agent.belief.belief,
        mission.start_m,
        positions,
        mission.target_m,
        f"{mission.name}: final belief and trajectory",
    )
    if records:
        plot_curves(
            run_dir / "curves.png",
            [r.step for r in records],
            [r.entropy_nats for r in records],
            [r.planned_pd for r in records],
        )
    export_map(run_dir, "map", grid, agent.belief.belief, mission.flight.origin_ned_m)
    return summary
