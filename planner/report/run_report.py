"""The report of one run, offline (``radarnav simulate``) or live (``radarnav run`` / ``replay``).

One writer, one set of keys: ``steps.jsonl`` (one line per record, ``StepRecord.as_dict`` plus what the
run adds: the truth offline, hop and wall time live), ``summary.json`` (``summarise``), and the figures
``trajectory.<format>`` (trajectory over the final belief, the paper's Figs. 6-7) and
``curves.<format>`` (entropy and P_D per decision step k, the initial state at k = 0 first: the step -1
record of an initial scan, else the prior belief b = 0.5 at the start point; ``initial_state``), in
the format and dpi of ``FigureOutput`` (``--format``, ``--dpi``; PNG at 200 dpi by default). With the
planner's target belief (``write_report``'s ``target_belief``; ``uncertain_target``: not the paper's
known point with P1 = 1) the trajectory figure shows its location posterior beside the map and the
summary its last P(present), P_e and MAP location. The live
daemon appends ``steps.jsonl`` line by line as it flies.

Every file is written atomically (``planner.atomic_files``): a reader finds the previous version or
the new one, never a 0-byte or truncated file; a write that fails (a full disk, a vanished run
directory) raises ``planner.atomic_files.FileWriteError`` naming the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from planner import atomic_files
from planner.math.occupancy import OccupancyGrid
from planner.mission import Mission
from planner.report.figure_output import FigureOutput
from planner.report.plots import curves_figure, trajectory_figure
from planner.run_files import STEPS_FILE, SUMMARY_FILE, step_line

Record = Mapping[str, Any]


def write_steps(run_dir: Path, records: Sequence[Record]) -> None:
    """``steps.jsonl`` of a whole run at once (the offline simulator)."""
    atomic_files.write_text(run_dir / STEPS_FILE, "".join(step_line(rec) + "\n" for rec in records))


def summarise(
    mission: Mission, seed: int, records: Sequence[Record], belief: OccupancyGrid
) -> dict[str, Any]:
    """The summary keys every run has; ``records`` may start with the initial scan (step -1)."""
    steps = [r for r in records if r["step"] >= 0]
    return {
        "mission": mission.name,
        "policy": mission.policy.label,
        "seed": seed,
        "steps": mission.steps,
        "steps_done": len(steps),
        "start_m": list(mission.start_m),
        "target_m": None if mission.target_m is None else list(mission.target_m),
        "trajectory_m": [list(r["position_m"]) for r in steps],
        "final_entropy_nats": belief.entropy(),
        "n_observed": int(belief.observed.sum()),
        "detections": sum(1 for r in steps if r["detected"]),
        "final_planned_pd": steps[-1]["planned_pd"] if steps else None,
        **belief_summary(steps),
    }


#: The planner's target-belief fields of a step record (when it keeps a target belief) and their
#: summary keys: posterior P(present), the error probability P_e, the MAP location and its spread.
BELIEF_FIELDS = (
    ("p_present", "final_p_present"),
    ("p_error", "final_p_error"),
    ("target_map_m", "final_target_map_m"),
    ("target_std_m", "final_target_std_m"),
)


def belief_summary(steps: Sequence[Record]) -> dict[str, Any]:
    """The last step's target-belief fields (``BELIEF_FIELDS``); empty if the records have none."""
    last = steps[-1] if steps else {}
    return {key: last[name] for name, key in BELIEF_FIELDS if name in last}


def write_report(
    run_dir: Path,
    mission: Mission,
    seed: int,
    records: Sequence[Record],
    belief: OccupancyGrid,
    extra: Mapping[str, Any],
    figures: FigureOutput | None = None,
    initial_true_pd: float | None = None,
    target_belief: Any = None,
) -> dict[str, Any]:
    """Write ``summary.json`` (``summarise`` updated by the run's ``extra`` keys) and the two figures
    (``figures``: format and dpi; ``initial_true_pd``: P_D with the true LOS at the start point, known
    offline, for the k = 0 point of the curves when there is no initial scan; ``target_belief``: the
    agent's ``TargetBelief`` at the end, drawn beside the map)."""
    figures = figures or FigureOutput()
    summary = {**summarise(mission, seed, records, belief), **extra}
    atomic_files.write_text(run_dir / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    title = f"{mission.name}: {summary['policy']}, seed {seed}"
    target = summary["target_m"]
    target_m = None if target is None else (float(target[0]), float(target[1]))
    trajectory = [(float(x), float(y)) for x, y in summary["trajectory_m"]]
    panel = target_belief if uncertain_target(target_belief) else None
    traj_fig = trajectory_figure(
        mission.grid, belief.belief, mission.start_m, trajectory, target_m, title, panel
    )
    figures.save(traj_fig, run_dir, "trajectory")
    if records:
        curves_fig = curves_figure(**curve_series(mission, records, initial_true_pd), title=title)
        figures.save(curves_fig, run_dir, "curves")
    return summary


def initial_state(mission: Mission, records: Sequence[Record]) -> dict[str, Any]:
    """The state at k = 0, before the first move (docs/model.md E.4): the initial scan's record (step
    -1) if the run has one, else the prior belief (b = 0.5 everywhere, H = N ln 2, D.2) at the start
    point, with the P_D planned there on the prior's MAP map (all free, C.5) as the agent plans it."""
    if records and records[0]["step"] == -1:
        r = records[0]
        return {"entropy_nats": r["entropy_nats"], "planned_pd": r["planned_pd"], "true_pd": r.get("true_pd"),
                "label": "k = 0: initial scan at the start"}  # fmt: skip
    from planner.mission_policy import reward_model

    prior = OccupancyGrid(mission.grid, mission.radar)  # before any scan the update's options do not matter
    model = reward_model(mission)
    planned = float(model.detection_reward([model.position(*mission.start_m)], prior.map_hat())[0])
    return {"entropy_nats": prior.entropy(), "planned_pd": planned, "true_pd": None,
            "label": "k = 0: prior (b = 0.5) at the start"}  # fmt: skip


#: What the planned P_D of a step is, by the policy's detection model (docs/model.md D.1, D.5).
PLANNED_LABEL = {
    "paper": "P_D, planned (MAP-map LOS)",
    "belief": "P_D, planned (E[P_D | present], expected LOS)",
}


def uncertain_target(target_belief: Any) -> bool:
    """A target belief worth its panel: more than one location hypothesis or a presence below 1 (the
    paper's known point with P1 = 1 has nothing to show)."""
    return target_belief is not None and (len(target_belief.weights) > 1 or target_belief.p_present < 1.0)


def curve_series(
    mission: Mission, records: Sequence[Record], initial_true_pd: float | None = None
) -> dict[str, Any]:
    """The arguments of ``curves_figure``: k = 0 the initial state, then k = step + 1 after move k.

    The true-LOS P_D curve is drawn when every record has it (offline); at k = 0 it is the initial
    scan's, else ``initial_true_pd`` (NaN when not given: that point is left out)."""
    init = initial_state(mission, records)
    moves = [r for r in records if r["step"] >= 0]
    offline = bool(records) and all("true_pd" in r for r in records)
    true0 = init["true_pd"] if init["true_pd"] is not None else initial_true_pd
    true_pd = [math.nan if true0 is None else true0] + [r["true_pd"] for r in moves] if offline else None
    return {
        "k": [0] + [int(r["step"]) + 1 for r in moves],
        "entropy_nats": [init["entropy_nats"]] + [r["entropy_nats"] for r in moves],
        "planned_pd": [init["planned_pd"]] + [r["planned_pd"] for r in moves],
        "true_pd": true_pd,
        "initial_label": init["label"],
        "planned_label": PLANNED_LABEL[mission.policy.detection],
    }
