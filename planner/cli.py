"""``radarnav`` command line: one sub-command per job; errors name the argument and the value."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from planner.validation import ConfigError

log = logging.getLogger("radarnav")


def _floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not vals:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return vals


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def _write_json(path: Path, data: object) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


# --- roc -------------------------------------------------------------------------------------
def cmd_roc(args: argparse.Namespace) -> int:
    from planner.math.detector import LinkBudget
    from planner.report.plots import plot_roc
    from planner.roc import roc_curves

    for p in args.pfa_grid:
        if not 0.0 < p < 1.0:
            raise ConfigError(f"--pfa-grid value {p} is outside (0, 1)")
    link = LinkBudget()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=len(args.distances), desc="roc", unit="distance", disable=args.quiet) as bar:
        curves = roc_curves(link, args.distances, args.pfa_grid, args.trials, args.seed, bar.update)
    _write_json(out / "roc.json", {"n_samples": link.n_samples, "seed": args.seed,
                                   "curves": [c.as_dict() for c in curves]})
    plot_roc(out / "roc.png", curves, link.n_samples)
    i = int(np.argmin(np.abs(np.log(np.asarray(args.pfa_grid)) - np.log(1e-3))))
    pd_at = ", ".join(f"{c.distance_m:g} m: {c.cdr_sim[i]:.3f}/{c.pd_theory[i]:.3f}" for c in curves)
    print(f"roc: {len(curves)} distances x {args.trials} trials; CDR sim/theory at FAR {args.pfa_grid[i]:.2g}: "
          f"{pd_at} -> {out}")
    return 0


# --- map -------------------------------------------------------------------------------------
def cmd_map(args: argparse.Namespace) -> int:
    from planner.math.radar import RadarConfig
    from planner.report.plots import plot_map
    from planner.trajectory import load_trajectory
    from sim.mapping import MapMetrics, map_along
    from sim.world import load_world

    world = load_world(args.world)
    traj = load_trajectory(args.trajectory)
    radar = RadarConfig(array=args.array, beams=args.beams)
    positions = traj.positions_m()
    for i, (x, y) in enumerate(positions):
        if not world.grid.contains(x, y) or world.is_blocked(x, y):
            raise ConfigError(f"trajectory {traj.name}: moves[{i}] reaches ({x}, {y}) m, outside the area "
                              "or inside an object of the world")
    belief = map_along(world, radar, positions, args.seed)
    m = MapMetrics.of(belief, world.occupancy())
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    tgt = (world.target.x_m, world.target.y_m) if world.target else None
    plot_map(out / "map.png", world.grid, world.occupancy(), belief.belief, traj.start_m, positions,
             f"estimated belief, {args.array}, {traj.name}, seed {args.seed}", tgt)
    _write_json(out / "map.json", {
        "world": world.name, "array": args.array, "trajectory": traj.name, "seed": args.seed,
        "beams": args.beams, "positions_m": positions,
        "error_rate_observed": m.error_rate_observed, "error_rate_all": m.error_rate_all,
        "entropy_nats": m.entropy_nats, "n_observed": m.n_observed, "n_cells": world.grid.n_cells,
        "belief": belief.belief.round(6).tolist(),
    })
    print(f"map: {world.name} {args.array} {traj.name} seed {args.seed}: error {m.error_rate_observed:.3f} "
          f"(observed {m.n_observed}/{world.grid.n_cells}), {m.error_rate_all:.3f} (all), "
          f"H = {m.entropy_nats:.1f} nats -> {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from planner.roc import DEFAULT_DISTANCES_M, DEFAULT_PFA_GRID

    p = argparse.ArgumentParser(prog="radarnav", description=__doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("roc", help="detector ROC vs distance (paper Fig. 4)")
    r.add_argument("--pfa-grid", type=_floats, default=DEFAULT_PFA_GRID, help="comma-separated P_FA values")
    r.add_argument("--distances", type=_floats, default=DEFAULT_DISTANCES_M, help="comma-separated metres")
    r.add_argument("--trials", type=_positive_int, default=20_000, help="Monte Carlo trials per hypothesis")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_roc)

    m = sub.add_parser("map", help="map a world along a fixed trajectory (paper Fig. 3)")
    m.add_argument("--world", type=Path, default=Path("missions/worlds/paper-room.yaml"))
    m.add_argument("--array", choices=["4x4", "10x10"], default="10x10")
    m.add_argument("--trajectory", default="T1", help="T1 | T2 | T3 | path to a trajectory YAML")
    m.add_argument("--beams", choices=["all", "nearest", "mainlobe"], default="all")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--out", type=Path, required=True)
    m.set_defaults(func=cmd_map)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s %(message)s")
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as exc:
        print(f"radarnav {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
