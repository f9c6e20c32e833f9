"""Load benchmark (issue 6 part 5): a 500-step mission on a 100 x 100-cell world (1 m cells over 0..99 m,
40 random boxes, no target: the look-ahead maps, so it keeps flying to new ground), offline (memory
growth, tracemalloc) and live (``radarnav replay --speedup 20``: setpoint stream rate from the daemon's
``mission.tlog``, daemon RSS at step 100 and 500).

``run()`` is the ``make bench`` section; ``tests/planner/service/test_load.py`` runs the same functions
and asserts.
Memory accounting (offline): ``tracemalloc`` current size at step 100 and at step 500, split into the
per-position geometry caches (``RewardModel._cache``, ``OccupancyGrid._fp_cache``, ``WorldSensors._fp``:
numpy bytes), the step log (``Agent.records``, deep size) and the rest.
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import subprocess
import sys
import time
import tracemalloc
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
STEPS = 500
MARK = 100
SPEEDUP = 20.0
AREA = {"x_min_m": 0.0, "x_max_m": 99.0, "y_min_m": 0.0, "y_max_m": 99.0, "cell_m": 1.0}
START = (50.0, 50.0)


def write_scenario(directory: Path, seed: int = 6, n_boxes: int = 40) -> Path:
    """World (100 x 100 cells, random boxes, none within 3 m of the start) and mission; the mission path."""
    rng = np.random.default_rng(seed)
    boxes: list[dict[str, Any]] = []
    while len(boxes) < n_boxes:
        x0, y0 = (int(v) for v in rng.integers(0, 96, 2))
        w, h = (int(v) for v in rng.integers(0, 5, 2))
        xs, ys = [float(x0), float(min(99, x0 + w))], [float(y0), float(min(99, y0 + h))]
        if xs[0] - 3 <= START[0] <= xs[1] + 3 and ys[0] - 3 <= START[1] <= ys[1] + 3:
            continue
        boxes.append({"name": f"box{len(boxes)}", "x_m": xs, "y_m": ys})
    directory.mkdir(parents=True, exist_ok=True)
    world = {
        "name": "load-100x100",
        "area": AREA,
        "objects": boxes,
    }
    (directory / "world.yaml").write_text(yaml.safe_dump(world, sort_keys=False))
    mission = {
        "name": "load-500",
        "description": "issue 6 load test: 500 steps, 100 x 100 cells, look-ahead T_H = 4, mapping only",
        "area": AREA,
        "start_m": list(START),
        "altitude_m": 1.5,
        "steps": STEPS,
        "radar": {"array": "10x10"},
        "policy": {"name": "lookahead", "horizon": 4, "gamma": 0.89},
        "world": "world.yaml",
    }
    path = directory / "mission.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


# --- sizes ----------------------------------------------------------------------------------------


def deep_size(obj: Any, seen: set[int] | None = None) -> int:
    """Bytes held by ``obj`` and what it references (numpy arrays: their buffers)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return sys.getsizeof(obj)  # includes the buffer when the array owns it
    size = sys.getsizeof(obj)
    if isinstance(obj, dict):
        size += sum(deep_size(k, seen) + deep_size(v, seen) for k, v in obj.items())
    elif isinstance(obj, list | tuple | set | frozenset):
        size += sum(deep_size(v, seen) for v in obj)
    elif is_dataclass(obj) and not isinstance(obj, type):
        size += sum(deep_size(getattr(obj, f.name), seen) for f in fields(obj))
    return size


def cache_bytes(agent: Any, sensors: Any) -> dict[str, int]:
    return {
        "reward_model_positions": deep_size(agent.model._cache.as_dict()),
        "belief_footprints": deep_size(agent.belief._fp_cache.as_dict()),
        "sensor_footprints": deep_size(sensors._fp.as_dict()),
    }


# --- offline ----------------------------------------------------------------------------------------


def run_offline(directory: Path, steps: int = STEPS, mark: int = MARK, seed: int = 0) -> dict[str, Any]:
    """The mission loop of ``sim.offline.run_episode`` with memory probes at step ``mark`` and ``steps``."""
    from planner.agent import Agent
    from planner.math.lattice import move_admissible
    from planner.math.radar import Pose
    from planner.random_streams import STREAM_DETECTOR, STREAM_RADAR, step_rng
    from sim.offline import load_sim_mission
    from sim.sensors import WorldSensors

    mission, world = load_sim_mission(write_scenario(directory))
    mission = mission.model_copy(update={"steps": steps})
    truth, grid = world.occupancy(), mission.grid
    tracemalloc.start()
    t0, cpu0 = time.perf_counter(), time.thread_time()
    sensors = WorldSensors(world, mission.radar)
    agent = Agent(mission, seed)
    base = tracemalloc.get_traced_memory()[0]
    probes: dict[int, dict[str, Any]] = {}
    collisions = 0
    for k in range(steps):
        x, y = agent.position_m
        decision = agent.decide(sensors.proximity(x, y))
        agent.apply(decision)
        nx, ny = agent.position_m
        if (nx, ny) != (x, y) and not move_admissible(grid, truth, x, y, nx - x, ny - y):
            collisions += 1
        det = sensors.detection(nx, ny, step_rng(seed, STREAM_DETECTOR, k))
        agent.observe(sensors.scan(Pose(nx, ny), step_rng(seed, STREAM_RADAR, k)), det.statistic)
        if k + 1 in (mark, steps):
            cur, peak = tracemalloc.get_traced_memory()
            probes[k + 1] = {
                "traced_mb": (cur - base) / 1e6,
                "traced_peak_mb": (peak - base) / 1e6,
                "caches_mb": {n: b / 1e6 for n, b in cache_bytes(agent, sensors).items()},
                "log_mb": deep_size(agent.records) / 1e6,
                "belief_mb": (agent.belief.logodds.nbytes + agent.belief.observed.nbytes) / 1e6,
                "positions_cached": len(agent.model._cache),
                "distinct_points_visited": len(set(agent.history_m)),
                "wall_s": time.perf_counter() - t0,
                "cpu_s": time.thread_time() - cpu0,  # this loop's own CPU: the machine's load aside
            }
    tracemalloc.stop()
    a, b = probes[mark], probes[steps]
    growth = b["traced_mb"] - a["traced_mb"]
    cache_growth = sum(b["caches_mb"].values()) - sum(a["caches_mb"].values())
    return {
        "steps": steps,
        "cells": grid.n_cells,
        "collisions": collisions,
        "inside": all(grid.contains(*p) for p in agent.history_m),
        "probes": probes,
        "growth_mb": growth,
        "cache_growth_mb": cache_growth,
        "log_growth_mb": b["log_mb"] - a["log_mb"],
        "growth_without_caches_mb": growth - cache_growth,
        "peak_traced_mb": b["traced_peak_mb"],
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "mean_step_s": b["wall_s"] / steps,
        "mean_step_cpu_s": b["cpu_s"] / steps,
        "final_entropy_nats": agent.belief.entropy(),
    }


# --- live ------------------------------------------------------------------------------------------


def _rss_mb(pid: int) -> dict[str, float]:
    out = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = float(value.split()[0]) / 1024
    except OSError:
        pass
    return out


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def stream_stats(tlog: Path) -> dict[str, Any]:
    """Rate and gaps of the SET_POSITION_TARGET_LOCAL_NED stream recorded in a daemon ``.tlog``."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tlog), dialect="common")
    times = []
    while True:
        msg = conn.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")
        if msg is None:
            break
        times.append(float(msg._timestamp))
    conn.close()
    t = np.asarray(times)
    gaps = np.diff(t) if len(t) > 1 else np.zeros(0)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return {
        "setpoints": len(t),
        "duration_s": duration,
        "rate_hz": (len(t) - 1) / duration if duration > 0 else 0.0,
        "max_gap_s": float(gaps.max()) if len(gaps) else math.inf,
        "p99_gap_s": float(np.percentile(gaps, 99)) if len(gaps) else math.inf,
        "median_gap_s": float(np.median(gaps)) if len(gaps) else math.inf,
    }


def run_live(directory: Path, speedup: float = SPEEDUP, timeout_s: float = 300.0) -> dict[str, Any]:
    """``radarnav replay`` of the load mission; RSS of the daemon (and the sim) at step 100 and at the end."""
    mission = write_scenario(directory)
    out = directory / "run"
    cmd = [
        sys.executable,
        "-m",
        "radarnav",
        "replay",
        str(mission),
        "--speedup",
        str(speedup),
        "--out",
        str(out),
    ]
    log = (directory / "replay.log").open("wb")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
    rss: dict[str, dict[str, float]] = {}
    steps_file = out / "steps.jsonl"
    last: dict[str, float] = {}
    try:
        while proc.poll() is None:
            if time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"radarnav replay did not finish within {timeout_s} s")
            n = sum(1 for _ in steps_file.open()) if steps_file.exists() else 0
            daemon = _rss_mb(proc.pid)
            sims = [_rss_mb(c) for c in _children(proc.pid)]
            if daemon:
                last = {**daemon, **{f"sim_{k}": v for s in sims for k, v in s.items()}, "steps": n}
            if n >= MARK and "step_100" not in rss and last:
                rss["step_100"] = dict(last)
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        log.close()
    rss["end"] = last
    wall = time.monotonic() - t0
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    sim_log = (out / "sim.log").read_text(errors="replace") if (out / "sim.log").exists() else ""
    found = re.search(r"sim: stopped \((\d+) scans published, (\d+) collisions\)", sim_log)
    n_steps = sum(1 for _ in steps_file.open()) if steps_file.exists() else 0
    return {
        "returncode": proc.returncode,
        "wall_s": wall,
        "steps_done": n_steps,
        "stream": stream_stats(out / "mission.tlog"),
        "rss_mb": rss,
        "rss_growth_mb": rss.get("end", {}).get("VmRSS", math.nan)
        - rss.get("step_100", {}).get("VmRSS", math.nan),
        "peak_rss_mb": rss.get("end", {}).get("VmHWM", math.nan),
        "sim_collisions": int(found.group(2)) if found else None,
        "scans_published": int(found.group(1)) if found else None,
        "summary": {
            k: summary.get(k)
            for k in ("status", "steps_done", "final_entropy_nats", "counters")
            if k in summary
        },
        "out": str(out),
    }


def run() -> dict[str, Any]:
    import tempfile

    with tempfile.TemporaryDirectory(prefix="radarnav-load-") as d:
        offline = run_offline(Path(d) / "offline")
        live = run_live(Path(d) / "live")
    return {"offline": offline, "live": live}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2, default=str))
