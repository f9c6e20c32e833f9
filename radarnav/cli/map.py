"""``radarnav map``: map a world along a fixed trajectory (the paper's Fig. 4)."""

from __future__ import annotations

import argparse
from pathlib import Path

from planner.validation import ConfigError
from radarnav.cli.common import add_figure_args, figure_output, make_out_dir, out_dir, seed, write_json


def cmd_map(args: argparse.Namespace) -> int:
    from planner.math.radar import RadarConfig
    from planner.report.plots import map_figure
    from planner.trajectory import load_trajectory
    from sim.mapping import MapMetrics, map_along
    from sim.world import load_world

    world = load_world(args.world).for_seed(args.seed)
    traj = load_trajectory(args.trajectory)
    radar = RadarConfig(array=args.array, beams=args.beams)
    positions = traj.positions_m()
    for i, (x, y) in enumerate(positions):
        if not world.grid.contains(x, y) or world.is_blocked(x, y):
            raise ConfigError(
                f"trajectory {traj.name}: moves[{i}] reaches ({x}, {y}) m, outside the area "
                "or inside an object of the world"
            )
    belief = map_along(world, radar, positions, args.seed)
    m = MapMetrics.of(belief, world.occupancy())
    out = make_out_dir(args.out)
    tgt = (world.target.x_m, world.target.y_m) if world.target else None
    title = f"{world.name}: fixed:{traj.name}, {args.array} array, {args.beams} beams, seed {args.seed}"
    fig = map_figure(world.grid, world.occupancy(), belief.belief, traj.start_m, positions, title, tgt)
    figure_output(args).save(fig, out, "map")
    write_json(
        out / "map.json",
        {
            "world": world.name,
            "array": args.array,
            "trajectory": traj.name,
            "seed": args.seed,
            "beams": args.beams,
            "trajectory_m": positions,
            "error_rate_observed": m.error_rate_observed,
            "error_rate_all": m.error_rate_all,
            "entropy_nats": m.entropy_nats,
            "n_observed": m.n_observed,
            "n_cells": world.grid.n_cells,
            "belief": belief.belief.round(6).tolist(),
        },
    )
    print(
        f"map: {world.name} {args.array} {traj.name} seed {args.seed}: error {m.error_rate_observed:.3f} "
        f"(observed {m.n_observed}/{world.grid.n_cells}), {m.error_rate_all:.3f} (all), "
        f"H = {m.entropy_nats:.1f} nats -> {out}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    m = sub.add_parser("map", help="map a world along a fixed trajectory (paper Fig. 4)")
    m.add_argument(
        "--world",
        type=Path,
        default=Path("paper-room"),
        help="a bundled world (radarnav missions) or a YAML file",
    )
    m.add_argument("--array", choices=["4x4", "10x10"], default="10x10", help="radar antenna array")
    m.add_argument("--trajectory", default="T1", help="T1 | T2 | T3 | path to a trajectory YAML")
    m.add_argument(
        "--beams",
        choices=["all", "nearest", "mainlobe"],
        default="all",
        help="beams used in the map update (docs/model.md B.2)",
    )
    m.add_argument("--seed", type=seed, default=0, help="0 <= S < 2**32")
    m.add_argument("--out", type=out_dir, required=True, help="output directory (created)")
    add_figure_args(m)
    m.set_defaults(func=cmd_map)
