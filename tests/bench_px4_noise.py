"""The default mission on the bundled vehicle with PX4's stock position noise (``--noise 1``, the
default) against the same mission noise-free (``--noise 0``), both flown by the daemon.

* Step time (wall clock between consecutive steps of ``steps.jsonl``) at speedup 1: median and max;
  targets median <= 2.5 s, max <= 6 s (PX4 v1.16 SITL at stock noise with the old speed-threshold rule:
  median 4.2 s, max 18.2 s).
* Map error rate among observed cells (MAP map vs the world) for ``SEEDS`` at speedup ``FAST``: noisy
  minus noise-free, target <= 0.01; and, for robustness, with an EKF position error of
  ``EKF_ERROR_M`` (``--estimate-error``: the radar measures at the truth, the scan carries the estimate).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "missions" / "default.yaml"
SEEDS = (0, 1, 2, 3, 4, 5)
EKF_ERROR_M = 0.08
FAST = 5.0
TARGET_STEP_MEDIAN_S = 2.5
TARGET_STEP_MAX_S = 6.0
TARGET_MAP_ERROR_DELTA = 0.01


def replay(out: Path, seed: int, noise: float, speedup: float, estimate_error_m: float = 0.0) -> Path:
    subprocess.run(
        [sys.executable, "-m", "radarnav", "replay", str(DEFAULT), "--seed", str(seed), "--noise",
         str(noise), "--estimate-error", str(estimate_error_m), "--speedup", str(speedup), "--out", str(out)],
        check=True, capture_output=True, timeout=600, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    return out


def step_records(out: Path) -> list[dict[str, float]]:
    return [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines() if line.strip()]


def step_times_s(out: Path) -> list[float]:
    wall = [r["wall_time_s"] for r in step_records(out) if "wall_time_s" in r]
    return [float(t) for t in np.diff(wall)]


def map_error_observed(out: Path, seed: int) -> float:
    from planner.agent import Agent
    from planner.mission import load_mission
    from sim.mapping import MapMetrics
    from sim.world import load_world

    mission = load_mission(DEFAULT)
    world = load_world(mission.world_path or "")
    agent = Agent.restore(mission, seed, json.loads((out / "checkpoint.json").read_text())["agent"])
    return MapMetrics.of(agent.belief, world.occupancy()).error_rate_observed


def run() -> dict[str, object]:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        timing: dict[str, object] = {}
        for noise in (1.0, 0.0):
            out = replay(tmp / f"timing-noise{noise}", 0, noise, 1.0)
            times = step_times_s(out)
            hops = [r["hop_s"] for r in step_records(out) if "hop_s" in r]
            timing[f"noise_{noise:g}"] = {
                "step_s_median": statistics.median(times),
                "step_s_max": max(times),
                "hop_s_median": statistics.median(hops),
                "hop_s_max": max(hops),
            }
        errors: dict[str, list[float]] = {"noise_1": [], "noise_0": [], "noise_1_ekf": []}
        runs = {"noise_1": (1.0, 0.0), "noise_0": (0.0, 0.0), "noise_1_ekf": (1.0, EKF_ERROR_M)}
        for name, seed in [(n, s) for n in errors for s in SEEDS]:
            noise, ekf = runs[name]
            out = replay(tmp / f"map-{name}-seed{seed}", seed, noise, FAST, ekf)
            errors[name].append(map_error_observed(out, seed))
    noisy, exact, ekf_mean = (float(np.mean(errors[n])) for n in ("noise_1", "noise_0", "noise_1_ekf"))
    stock = timing["noise_1"]
    assert isinstance(stock, dict)
    return {
        "speedup": 1.0,
        "timing": timing,
        "step_time_ratio_noisy_over_exact": stock["step_s_median"] / timing["noise_0"]["step_s_median"],  # type: ignore[index]
        "map_error_observed": {
            "seeds": list(SEEDS),
            "speedup": FAST,
            "noise_1_per_seed": errors["noise_1"],
            "noise_0_per_seed": errors["noise_0"],
            "noise_1_mean": noisy,
            "noise_0_mean": exact,
            "delta": noisy - exact,
            "with_ekf_error_m": EKF_ERROR_M,
            "noise_1_ekf_per_seed": errors["noise_1_ekf"],
            "noise_1_ekf_mean": ekf_mean,
            "delta_ekf": ekf_mean - exact,
        },
        "targets_met": {
            "step_median": stock["step_s_median"] <= TARGET_STEP_MEDIAN_S,
            "step_max": stock["step_s_max"] <= TARGET_STEP_MAX_S,
            "map_error_delta": noisy - exact <= TARGET_MAP_ERROR_DELTA,
        },
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
