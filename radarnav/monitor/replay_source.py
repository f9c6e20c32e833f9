"""``radarnav monitor --replay RUN_DIR``: a finished run played back to the page at ``--speed``.

A live run directory has ``planner_state.jsonl`` (every published state message, docs/planner-state-
format.md): each line goes through the same decoding and counters as a Zenoh sample, spaced by the
messages' own ``time_unix_s`` divided by the speed. An offline run (``radarnav simulate``) has only
``steps.jsonl`` (the step log of docs/model.md E.4): its lines become states without a per-step map
(``belief`` null; the grid and the detector threshold of C.1 from the run's mission when it can be
read), one step per second of replay
at speed 1.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planner.math.detector import threshold
from planner.run_files import PLANNER_STATE_FILE, STEPS_FILE, SUMMARY_FILE
from planner.validation import ConfigError
from radarnav.monitor.messages import FORMAT, VERSION, BadMessage
from radarnav.monitor.store import StateStore

if TYPE_CHECKING:
    from planner.mission import Mission

#: The live daemon's record of every state message it published.
STATE_FILE = PLANNER_STATE_FILE
#: Replay time of one step of a ``steps.jsonl`` replay at speed 1.
STEP_PERIOD_S = 1.0
#: Longest pause between two recorded messages at speed 1 (a long hold is not replayed in full).
MAX_GAP_S = 5.0


def replay_files(run_dir: Path) -> tuple[Path, str]:
    """``(the file to play, "states" | "steps")``; ``ConfigError`` naming ``--replay`` otherwise."""
    if not run_dir.is_dir():
        raise ConfigError(f"--replay = {str(run_dir)!r}: not a directory")
    for name, kind in ((STATE_FILE, "states"), (STEPS_FILE, "steps")):
        if (run_dir / name).is_file():
            return run_dir / name, kind
    raise ConfigError(f"--replay = {str(run_dir)!r}: neither {STATE_FILE} nor {STEPS_FILE} in it")


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _mission_of(run_dir: Path, summary: dict[str, Any]) -> Mission | None:
    """The run's mission (its ``mission.yaml``, else the summary's ``mission_file``), or None."""
    from planner.mission import load_mission

    for cand in (run_dir / "mission.yaml", summary.get("mission_file")):  # a path or a bundled name
        if isinstance(cand, str | Path) and str(cand).strip():
            try:
                return load_mission(cand)
            except (ConfigError, OSError):
                continue
    return None


def steps_messages(run_dir: Path, lines: list[str]) -> list[dict[str, Any] | BadMessage]:
    """State messages (version 1 keys, ``belief`` null) built from the lines of ``steps.jsonl``: a start
    state (step 0, at ``start_m``), then line ``"step": k`` as state ``step = k + 1`` (the format's
    numbering; the initial scan's line, k = -1, is state 0); the last one has phase ``done``."""
    summary = _read_json(run_dir / SUMMARY_FILE)
    mission = _mission_of(run_dir, summary)
    grid, vid, xi = None, "offline", None
    if mission is not None:
        xi = float(threshold(mission.detector.pfa_target, mission.detector.link.n_samples))
        g = mission.grid
        grid = {"x_min_m": g.x_min_m, "y_min_m": g.y_min_m, "cell_m": g.cell_m, "nx": g.nx, "ny": g.ny}
        vid = mission.flight.vehicle_id
    start = summary.get("start_m") or (list(mission.start_m) if mission is not None else None)
    traj: list[list[float]] = [[float(c) for c in start]] if isinstance(start, list | tuple) else []
    steps = summary.get("steps") or (mission.steps if mission is not None else None)
    out: list[dict[str, Any] | BadMessage] = []
    records: list[tuple[int, list[float], dict[str, Any]]] = []
    for n, line in enumerate(lines, 1):
        try:
            rec = json.loads(line, parse_constant=lambda _name: None)  # NaN/Infinity: not known
            records.append((int(rec["step"]) + 1, [float(c) for c in rec["position_m"]], rec))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            out.append(BadMessage(f"{STEPS_FILE} line {n}: {type(exc).__name__} {str(exc)[:80]}"))
    if traj and not (records and records[0][0] == 0):
        records.insert(0, (0, traj.pop(), {}))
    for i, (step, pose, rec) in enumerate(records):
        traj.append(pose)
        q_moves = rec.get("q_moves") or []
        out.append({
            "format": FORMAT, "version": VERSION, "vehicle_id": vid,
            "mission": summary.get("mission"), "seed": summary.get("seed"),
            "step": step, "steps": steps,
            "phase": "done" if i == len(records) - 1 else "starting" if step == 0 else "flying",
            "time_unix_s": None, "pose_m": pose, "vehicle_m": None,
            "move": rec.get("action"), "explored": bool(rec.get("explored", False)),
            "q_moves": dict(zip(("+x", "-x", "+y", "-y", "hover"), q_moves, strict=False)),
            "grid": grid, "belief": None,
            "entropy_nats": rec.get("entropy_nats"), "planned_pd": rec.get("planned_pd"),
            "detector": {"statistic": rec.get("detector_statistic"), "threshold": xi,
                         "detected": rec.get("detected")},
            "target": {k: rec.get(f) for k, f in
                       (("p_present", "p_present"), ("map_m", "target_map_m"), ("std_m", "target_std_m"),
                        ("p_error", "p_error"))},
            "trajectory_m": traj[-500:], "link": None,
        })  # fmt: skip
    return out


def _gap_s(prev: float | None, cur: object, speed: float) -> float:
    if prev is None or not isinstance(cur, int | float) or not math.isfinite(cur):
        return STEP_PERIOD_S / speed
    return min(max(0.0, float(cur) - prev), MAX_GAP_S) / speed


async def play(run_dir: Path, store: StateStore, speed: float) -> int:
    """Feed the run in ``run_dir`` to ``store``, paced by ``speed``; returns the messages played."""
    path, kind = replay_files(run_dir)
    lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    played = 0
    if kind == "steps":
        for i, item in enumerate(steps_messages(run_dir, lines)):
            if i:
                await asyncio.sleep(STEP_PERIOD_S / speed)
            if isinstance(item, BadMessage):
                store.count_bad("?", item, time.time())
            else:
                store.accept(item)
                played += 1
        return played
    prev: float | None = None
    for i, line in enumerate(lines):
        try:
            t = json.loads(line).get("time_unix_s")
        except (ValueError, AttributeError):
            t = None
        if i:
            await asyncio.sleep(_gap_s(prev, t, speed))
        prev = float(t) if isinstance(t, int | float) and math.isfinite(t) else prev
        played += store.ingest("", line.encode("utf-8"))
    return played
