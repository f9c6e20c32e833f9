"""``radarnav evaluate``: Monte-Carlo comparison of policies over missions and seeds.

Runs every mission x policy x seed episode offline on all cores (processes, or Ray tasks with
``--backend ray``) with a progress bar and writes
``results.json`` (per-episode summaries and the aggregate), ``results.md`` (mean ± std and
95 % CI per mission x policy of final entropy, map error rates, final and mean P_D, detector decision
rate, collisions, path length, decision time and the discounted joint reward, then the paired
comparison of each look-ahead with the best baseline, ``sim.intervals.compare``) and the comparison figure
``evaluation.png`` (``--format``: mean reward, final entropy and mean P_D with 95 % intervals, per
mission and policy, and the paired differences of the look-ahead). A policy is a built-in
name or a plug-in ``module:callable`` / ``file.py:callable`` mapping the Gymnasium observation to an
action (docs/gym.md).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from planner import atomic_files
from planner.validation import ConfigError
from radarnav.cli.common import (
    SEED_MAX,
    add_figure_args,
    figure_output,
    make_out_dir,
    out_dir,
    positive_int,
    seed,
    write_json,
)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim import intervals
    from sim.evaluation import aggregate, check_jobs, is_plugin, jobs_for, markdown, plugin_spec, run_jobs

    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    policies = [plugin_spec(p) if is_plugin(p) else p for p in policies]
    if args.address and args.backend != "ray":
        raise ConfigError(f"--address = {args.address!r}: only with --backend ray")
    if not policies:
        raise ConfigError(f"--policies = {args.policies!r}: no policy given")
    if args.seed0 + args.seeds - 1 > SEED_MAX:
        raise ConfigError(
            f"--seed0 = {args.seed0}, --seeds = {args.seeds}: the last seed {args.seed0 + args.seeds - 1} "
            "is not below 2**32"
        )
    missions = [str(m) for m in args.missions]
    check_jobs(missions, policies)
    jobs = jobs_for(missions, policies, range(args.seed0, args.seed0 + args.seeds))
    workers = min(args.jobs or os.cpu_count() or 1, len(jobs))  # never more processes than episodes
    t0 = time.perf_counter()
    with tqdm(total=len(jobs), desc="episodes", unit="ep", disable=args.quiet) as bar:
        rows = run_jobs(jobs, workers, bar.update, backend=args.backend, address=args.address)
    elapsed = time.perf_counter() - t0
    table = aggregate(rows)
    paired = intervals.compare(rows)
    out = make_out_dir(args.out)
    write_json(
        out / "results.json",
        {
            "missions": missions,
            "policies": policies,
            "seeds": list(range(args.seed0, args.seed0 + args.seeds)),
            "workers": workers,
            "backend": args.backend,
            "elapsed_s": elapsed,
            "episodes_per_minute": 60.0 * len(jobs) / elapsed if elapsed > 0 else None,
            "aggregate": table,
            "comparisons": paired,
            "episodes": rows,
        },
    )
    paired_md = intervals.comparison_markdown(paired)
    atomic_files.write_text(out / "results.md", markdown(table) + "\n" + paired_md)
    write_figure(args, out, table, paired)
    where = f"on {workers} processes"
    if args.backend == "ray" and args.address:
        where = f"as Ray tasks on the cluster at {args.address}"
    elif args.backend == "ray":
        where = f"as Ray tasks on {workers} local CPUs"
    print(
        f"evaluate: {len(jobs)} episodes ({len(missions)} missions x {len(policies)} policies x "
        f"{args.seeds} seeds) in {elapsed:.1f} s {where} -> {out}"
    )
    return 0


#: The comparison figure's panels (key in the aggregate, axis label, y range; None: from the data).
FIGURE_METRICS: tuple[tuple[str, str, tuple[float, float] | None], ...] = (
    ("discounted_reward", "discounted joint reward", None),
    ("final_entropy_nats", "final map entropy H [nats]", None),
    ("mean_pd", "mean P_D (true LOS)", (-0.02, 1.02)),
)


def write_figure(
    args: argparse.Namespace,
    out: Path,
    table: list[dict[str, Any]],
    paired: list[dict[str, Any]] | None = None,
) -> Path:
    """``evaluation.<format>`` beside results.md: per mission and policy the mean discounted joint
    reward, final map entropy and mean P_D with their 95 % intervals (``sim.intervals``), and with
    ``paired`` (``sim.intervals.compare``) the look-ahead's paired reward difference and entropy ratio
    against the best baseline."""
    from planner.report.plots import evaluation_figure

    last = args.seed0 + args.seeds - 1
    title = (
        f"Monte-Carlo evaluation: {len({e['policy'] for e in table})} policies, "
        f"seeds {args.seed0}..{last} ({args.seeds} per mission x policy)"
    )
    note = (
        "points: mean over seeds; bars: 95 % interval of the mean (Student-t for reward and entropy, "
        "BCa bootstrap for P_D, which stays in [0, 1]); paired panels: look-ahead - best baseline per seed "
        "(Student-t), entropy ratio (paired BCa bootstrap)"
    )
    fig = evaluation_figure(table, FIGURE_METRICS, title, note, paired or [])
    return figure_output(args).save(fig, out, "evaluation")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="Monte-Carlo comparison of policies (offline, all cores)")
    p.add_argument("missions", nargs="+", type=Path, help="bundled missions or mission YAML files")
    p.add_argument(
        "--policies",
        default="lookahead,greedy,sweep,random,frontier",
        help="comma-separated: lookahead (the mission's), lookahead:default (the belief-aware planner), "
        "lookahead:paper (the paper-literal look-ahead), greedy, sweep, random, frontier, fixed:T1 ..., "
        "or a plug-in module:callable / file.py:callable (observation -> action, docs/gym.md)",
    )
    p.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="process: a process pool on this machine; ray: one Ray task per episode "
        "(pip install 'radarnav[ray]')",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the cluster (auto, ray://HOST:PORT); "
        "default: a local Ray started on demand",
    )
    p.add_argument("--seeds", type=positive_int, default=50, help="number of seeds per mission x policy")
    p.add_argument("--seed0", type=seed, default=0, help="first seed (0 <= S < 2**32)")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="worker processes, or the CPUs of a local Ray (default: all cores; at most one per episode)",
    )
    p.add_argument("--out", type=out_dir, required=True, help="output directory (created)")
    add_figure_args(p)
    p.set_defaults(func=cmd_evaluate)
