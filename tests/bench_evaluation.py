"""`make bench` section: evaluation throughput of the process pool and of Ray, side by side (docs/gym.md).

The same jobs run in-process (one core, the baseline), on the process pool and as Ray tasks on a local
Ray with as many CPUs as the pool has processes. Two workloads: the look-ahead on the default mission
(about a second of planning per episode: what a study pays) and the sweep baseline (no planning: the
per-episode cost of the backend shows). Per backend: episodes per minute, and the overhead per
episode against the in-process baseline, ``(elapsed_backend * workers - elapsed_serial) / episodes``
(the CPU time a backend adds to each episode). Each backend starts cold, as one ``radarnav evaluate``
meets it (new worker processes, empty caches); Ray's start-up (``ray.init`` of a local Ray) is timed
apart (``ray_start_s``, and ``ray_with_start``). Run alone with ``python -m tests.bench_evaluation``.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from sim.evaluation import jobs_for, ray_init, run_jobs
from tests.paths import REPO_ROOT

DEFAULT = str(REPO_ROOT / "missions" / "default.yaml")
WORKLOADS = {"lookahead": ("lookahead", 16), "sweep": ("sweep", 64)}


def _timed(fn: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def run() -> dict[str, Any]:
    import ray

    workers = min(os.cpu_count() or 1, 4)
    out: dict[str, Any] = {"workers": workers, "mission": "default"}
    for name, (policy, n) in WORKLOADS.items():
        jobs = jobs_for([DEFAULT], [policy], range(n))
        run_jobs(jobs[:1], 1)  # the in-process baseline with warm caches (mission, footprints)
        t_serial, _ = _timed(lambda jobs=jobs: run_jobs(jobs, 1))
        # each backend as one `radarnav evaluate` meets it: fresh workers (cold caches)
        t_pool, _ = _timed(lambda jobs=jobs: run_jobs(jobs, workers))
        ray.shutdown()
        t_start, _ = _timed(lambda: ray_init(workers))
        try:
            t_ray, _ = _timed(lambda jobs=jobs: run_jobs(jobs, workers, backend="ray"))
        finally:
            ray.shutdown()
        out[name] = {
            "episodes": n,
            "episodes_per_minute": {
                "serial": round(60 * n / t_serial, 1),
                "process_pool": round(60 * n / t_pool, 1),
                "ray": round(60 * n / t_ray, 1),
                "ray_with_start": round(60 * n / (t_ray + t_start), 1),
            },
            "overhead_per_episode_ms": {
                "process_pool": round(1e3 * (t_pool * workers - t_serial) / n, 1),
                "ray": round(1e3 * (t_ray * workers - t_serial) / n, 1),
            },
            "ray_start_s": round(t_start, 2),
            "ray_vs_pool_elapsed": round(t_ray / t_pool, 2),
        }
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
