"""``radarnav simulate``: one offline mission (docs/model.md E.4) against the mission's world file.

Writes the run report of ``planner.report.run_report`` (the same files and keys as a live run):
``steps.jsonl`` (one record per step, the agent's log plus the truth: true P_D, LOS, collision),
``summary.json`` (plus the episode's metrics), ``trajectory.png`` and ``curves.png`` (``--format``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from radarnav.cli.common import add_figure_args, figure_output, make_out_dir, out_dir, seed


def cmd_simulate(args: argparse.Namespace) -> int:
    from planner.report.run_report import write_report, write_steps
    from sim.offline import load_sim_mission, policy_config, run_episode

    mission, world = load_sim_mission(args.mission)
    cfg = policy_config(mission, args.policy)
    res = run_episode(mission, world, args.seed, cfg)
    out = make_out_dir(args.out)
    write_steps(out, res.records)
    tgt = res.target_m or mission.target_m
    extra = {
        **res.summary(),
        "mission_file": str(args.mission),
        "world": mission.world,
        "policy_config": cfg.model_dump(),
        "target_m": None if tgt is None else list(tgt),
    }
    flown = mission.model_copy(update={"policy": cfg})
    write_report(
        out,
        flown,
        args.seed,
        res.records,
        res.belief,
        extra,
        figure_output(args),
        res.initial_true_pd,
        target_belief=res.target_belief,
    )
    m = res.metrics
    print(
        f"simulate: {mission.name} {res.policy} seed {args.seed}: H = {m['final_entropy_nats']:.1f} nats, "
        f"final P_D = {m['final_pd']:.3f}, discounted reward = {m['discounted_reward']:.3f}, "
        f"collisions {m['collisions']} -> {out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="fly one mission offline against its world file")
    p.add_argument(
        "mission",
        type=Path,
        help="a bundled mission (radarnav missions) or a mission YAML; its world: key names the true world",
    )
    p.add_argument(
        "--policy",
        default=None,
        help="lookahead | greedy | sweep | random | frontier | fixed:T1 (default: the mission's policy)",
    )
    p.add_argument("--seed", type=seed, default=0, help="0 <= S < 2**32")
    p.add_argument("--out", type=out_dir, required=True, help="output directory (created)")
    add_figure_args(p)
    p.set_defaults(func=cmd_simulate)
