"""Monte-Carlo evaluation: missions x policies x seeds of offline episodes, in parallel processes.

Each job is one episode (mission file, policy spec, seed) run by ``sim.offline.run_episode`` in a
worker process (missions, worlds and the planning caches are loaded once per worker). Results are
per-episode summaries, aggregated per mission x policy as mean, std and a 95 % interval of the mean
(``sim.intervals``: Student-t, or the BCa bootstrap for quantities in [0, 1], ``BOUNDED_METRICS``).

A policy spec is a built-in policy (``lookahead``, ``greedy``, ..., ``fixed:T1``) or a plug-in
``module:callable`` / ``path/to/file.py:callable``: a callable mapping the observation of the Gymnasium
environment (``sim.gym_env``, docs/gym.md) to an action, flown by ``sim.gym_env.run_policy_episode``.

Backends (docs/gym.md "Evaluation on Ray"): ``process`` (a process pool on this machine, the default)
or ``ray`` (every episode a Ray task on a local Ray started on demand, or on the cluster at
``address``; a task whose worker dies is retried, ``RAY_MAX_RETRIES`` times). Both give the same
rows for the same jobs: an episode depends only on its job (E.4), except the decision times
(``TIMING_KEYS``).
"""

from __future__ import annotations

import importlib
import importlib.util
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from planner.mission import Mission
from planner.policy.config import POLICY_NAMES
from planner.validation import ConfigError
from sim import intervals
from sim.gym_env import MissionEnv, PolicyFn, run_policy_episode
from sim.offline import load_sim_mission, policy_config, run_episode
from sim.world import World

BACKENDS = ("process", "ray")
#: Episode fields that measure the machine, not the episode (they differ between runs and backends).
TIMING_KEYS = ("mean_decision_time_s", "max_decision_time_s")
#: Ray retries of a task whose worker process died (Ray's own default for tasks is 3).
RAY_MAX_RETRIES = 3

#: Metrics aggregated per mission x policy (name in the episode summary, label, format).
METRICS: tuple[tuple[str, str, str], ...] = (
    ("discounted_reward", "discounted joint reward", ".3f"),
    ("final_entropy_nats", "final entropy [nats]", ".1f"),
    ("error_rate_observed", "map error rate (observed cells)", ".3f"),
    ("error_rate_all", "map error rate (all cells)", ".3f"),
    ("n_observed", "observed cells", ".0f"),
    ("final_pd", "final P_D", ".3f"),
    ("mean_pd", "mean P_D", ".3f"),
    ("detection_rate", "detector decision rate", ".3f"),
    ("collisions", "collisions", ".2f"),
    ("path_length_m", "path length [m]", ".1f"),
    ("final_detection_correct", "final detector decision correct", ".3f"),
    ("final_p_present", "final posterior P(target present)", ".3f"),
    ("final_p_error", "final error probability P_e", ".3f"),
    ("presence_correct", "presence decision correct (P > 0.5)", ".3f"),
    ("map_location_error_m", "MAP target location error [m]", ".2f"),
    ("located", "P(present) > 0.99 reached", ".3f"),
    ("steps_to_locate", "scans until P(present) > 0.99 (the episodes reaching it)", ".1f"),
    ("mean_decision_time_ms", "decision time [ms]", ".2f"),
)
#: Aggregated keys the table derives from an episode key by a unit change: key -> (source key, factor).
DERIVED: dict[str, tuple[str, float]] = {"mean_decision_time_ms": ("mean_decision_time_s", 1e3)}
#: Aggregated beside ``METRICS``, not shown in results.md (results.json keeps the unit of the key).
EXTRA_KEYS = ("mean_decision_time_s",)
#: Per-episode outcomes that are 0 or 1 (a Bernoulli per episode): Wilson's interval of the rate.
BERNOULLI_METRICS = frozenset({"final_detection_correct", "presence_correct", "located"})


@dataclass(frozen=True)
class Job:
    mission_path: str
    policy: str  # policy spec: name or fixed:TRAJECTORY
    seed: int


@lru_cache(maxsize=32)
def _load(path: str) -> tuple[Mission, World]:
    return load_sim_mission(path)


def is_plugin(spec: str) -> bool:
    """``module:callable`` or ``file.py:callable`` (a built-in name before the colon is not a plug-in)."""
    name, sep, attr = spec.rpartition(":")
    return bool(sep) and bool(name) and name not in POLICY_NAMES


@lru_cache(maxsize=32)
def load_plugin(spec: str) -> PolicyFn:
    """The callable a plug-in spec names: ``package.module:attr`` is imported (the current directory
    first on the module path), ``path/to/file.py:attr`` is loaded from that file."""
    target, _, attr = spec.rpartition(":")
    try:
        if target.endswith(".py"):
            path = os.path.abspath(target)
            mod_spec = importlib.util.spec_from_file_location(f"radarnav_plugin_{abs(hash(path))}", path)
            if mod_spec is None or mod_spec.loader is None or not os.path.isfile(path):
                raise ConfigError(f"policy = {spec!r}: no file {target}")
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
        else:
            if os.getcwd() not in sys.path:
                sys.path.insert(0, os.getcwd())
            module = importlib.import_module(target)
    except ConfigError:
        raise
    except Exception as exc:  # the user's module: any error while importing it is a bad spec
        raise ConfigError(f"policy = {spec!r}: cannot import {target}: {type(exc).__name__}: {exc}") from exc
    fn = module
    for part in attr.split("."):
        if not hasattr(fn, part):
            raise ConfigError(f"policy = {spec!r}: {target} has no attribute {attr!r}")
        fn = getattr(fn, part)
    if not callable(fn):
        raise ConfigError(f"policy = {spec!r}: {attr} is a {type(fn).__name__}, not a callable")
    return fn  # type: ignore[no-any-return]


def plugin_spec(spec: str) -> str:
    """A plug-in spec with its file made absolute (workers may run in another directory)."""
    target, _, attr = spec.rpartition(":")
    return f"{os.path.abspath(target)}:{attr}" if target.endswith(".py") else spec


@lru_cache(maxsize=32)
def _env(path: str) -> MissionEnv:
    mission, world = _load(path)
    return MissionEnv(mission, world)


def run_job(job: Job) -> dict[str, Any]:
    mission, world = _load(job.mission_path)
    if is_plugin(job.policy):
        res = run_policy_episode(_env(job.mission_path), job.seed, load_plugin(job.policy), job.policy)
    else:
        res = run_episode(mission, world, job.seed, job.policy)
    return {**res.summary(), "mission_path": job.mission_path, "policy_spec": job.policy}


def check_jobs(mission_paths: Sequence[str], policies: Sequence[str]) -> None:
    """Load every mission and resolve every policy spec before any worker starts (errors early)."""
    for path in mission_paths:
        mission, _ = _load(path)
        for spec in policies:
            if is_plugin(spec):
                load_plugin(spec)
            else:
                policy_config(mission, spec)


def jobs_for(mission_paths: Sequence[str], policies: Sequence[str], seeds: Iterable[int]) -> list[Job]:
    seeds = list(seeds)
    return [Job(m, p, s) for m in mission_paths for p in policies for s in seeds]


def run_jobs(
    jobs: Sequence[Job],
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    backend: str = "process",
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Run the episodes on ``workers`` processes (default: every core) or as Ray tasks (``backend =
    "ray"``, see ``run_jobs_ray``); results in job order."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend = {backend!r}: not one of {list(BACKENDS)}")
    if backend == "ray":
        return run_jobs_ray(jobs, workers, progress, address)
    n = workers or os.cpu_count() or 1
    if n <= 1 or len(jobs) <= 1:
        out = []
        for j in jobs:
            out.append(run_job(j))
            if progress:
                progress(1)
        return out
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    # forkserver, not fork: a forked child of a process that runs threads (a Ray client, a Zenoh
    # session) inherits their locks mid-use and can crash (seen: SIGSEGV in Ray's GCS client).
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
        futures = {pool.submit(run_job, j): i for i, j in enumerate(jobs)}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if progress:
                progress(1)
    return [r for r in results if r is not None]


def ray_init(workers: int | None = None, address: str | None = None) -> bool:
    """Connect to Ray: the cluster at ``address`` (``auto``, ``ray://HOST:PORT``, ``HOST:PORT``), else a
    local Ray started on demand with ``workers`` CPUs (default: every core). Already connected: kept
    (False); True when this call connected (the caller then shuts it down)."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigError("backend = 'ray': Ray is not installed (pip install 'radarnav[ray]')") from exc
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=workers or os.cpu_count() or 1, **kwargs)
    return True


def run_jobs_ray(
    jobs: Sequence[Job],
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Every episode one Ray task (``run_job``), results in job order, ``progress(1)`` as each finishes.

    A task whose worker process dies (killed, out of memory, a lost node) is retried by Ray up to
    ``RAY_MAX_RETRIES`` times, so its episode is not lost; an exception inside an episode is not
    retried (the same job would raise again) and is raised here (``ray.exceptions.RayTaskError``, which
    is also the original exception's type). The missions must be readable at the same paths on every
    node (docs/gym.md). A Ray this call started is shut down at the end."""
    if not jobs:
        return []
    started = ray_init(workers, address)
    import ray

    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(run_job)
        refs = [task.remote(j) for j in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[dict[str, Any] | None] = [None] * len(jobs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                results[index[ref]] = ray.get(ref)
                if progress:
                    progress(1)
    finally:
        if started:  # a Ray this run started (or connected to) is left as it was found
            ray.shutdown()
    return [r for r in results if r is not None]


#: Metrics whose per-episode values are bounded, in [0, 1] or (the MAP location error, a distance
#: that is mostly 0 with a few far misses) >= 0: their 95 % interval is the BCa bootstrap, whose ends
#: are means of resampled values and so stay inside the bounds; the others get the Student-t interval
#: (``sim.intervals``), which can leave them.
BOUNDED_METRICS = frozenset(
    {"error_rate_observed", "error_rate_all", "final_pd", "mean_pd", "detection_rate", "final_p_present",
     "final_p_error", "map_location_error_m"}
)  # fmt: skip


def summarise(values: Sequence[float], method: intervals.Method = "t") -> dict[str, Any]:
    """mean, std (ddof 1), 95 % interval of the mean (``method``: t or bootstrap), n, the method."""
    return intervals.summarise(values, method)


def _values(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    """The per-episode values of ``key`` (a derived key from its source); rows without it (a metric the
    episode does not have, e.g. the location error in a target-absent world) are left out."""
    src, factor = DERIVED.get(key, (key, 1.0))
    return [float(r[src]) * factor for r in rows if r.get(src) is not None]


def aggregate(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (mission, policy) in first-seen order, each metric summarised over seeds (a
    metric no episode of the group has is left out of the entry). ``mean_decision_time_s`` is in
    seconds, ``mean_decision_time_ms`` the same in milliseconds (the table's)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["mission"], r["policy"]), []).append(r)
    out = []
    for (mission, policy), rs in groups.items():
        entry: dict[str, Any] = {"mission": mission, "policy": policy, "seeds": len(rs)}
        for key in [k for k, _, _ in METRICS] + list(EXTRA_KEYS):
            vals = _values(rs, key)
            if not vals:
                continue
            if key in BERNOULLI_METRICS:
                entry[key] = intervals.summarise_bernoulli(vals)
            else:
                entry[key] = summarise(vals, "bootstrap" if key in BOUNDED_METRICS else "t")
        out.append(entry)
    return out


def markdown(table: Sequence[dict[str, Any]], title: str = "Monte-Carlo evaluation") -> str:
    """results.md: per mission, one table of mean +- std [95 % CI] per policy and metric."""
    lines = [f"# {title}", ""]
    missions: dict[str, list[dict[str, Any]]] = {}
    for e in table:
        missions.setdefault(e["mission"], []).append(e)
    for mission, entries in missions.items():
        lines += [f"## {mission} ({entries[0]['seeds']} seeds)", ""]
        lines.append("| metric | " + " | ".join(e["policy"] for e in entries) + " |")
        lines.append("|---|" + "---|" * len(entries))
        for key, label, fmt in METRICS:
            if not any(key in e for e in entries):
                continue
            cells = []
            for e in entries:
                if key not in e:
                    cells.append("–")
                    continue
                s = e[key]
                cells.append(
                    f"{s['mean']:{fmt}} ± {s['std']:{fmt}} [{s['ci95_low']:{fmt}}, {s['ci95_high']:{fmt}}]"
                )
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(
        "mean ± std [95 % interval of the mean: Student-t; for P_D, P(present), P_e, error rates and the "
        "decision rate, which lie in [0, 1], and the MAP location error, which is >= 0, the BCa "
        "bootstrap; for the rates of a per-episode outcome (a decision correct or not, P(present) > 0.99 "
        "reached), Wilson's score interval]. Discounted joint reward: "
        "sum_k gamma^k (w_map r_map(H_k) + w_d D_k), k = 0..T_M-1, with the mission's gamma and reward "
        "for every policy, the realised posterior entropy H_k and D_k = P_D(true LOS at p_k), or in a "
        "target-absent world 1 - P_FA (the probability of the correct decision). Map error rate: MAP map "
        "vs truth among observed cells / all cells. Detector decision rate: fraction of steps with "
        "Lambda > xi(P_FA*). A cell '–': the policy's episodes do not have the metric."
    )
    return "\n".join(lines) + "\n"
