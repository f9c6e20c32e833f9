"""`make bench`: every benchmark section, JSON on stdout (medians; ratios against in-process baselines)."""

from __future__ import annotations

import importlib
import json
import platform
import sys

SECTIONS = [
    "bench_estimator",
    "bench_policy",
    "bench_service",
    "bench_px4_noise",
    "bench_load",
    "bench_evaluation",
    "bench_scan_trust",
    "bench_state",
    "bench_monitor",
]


def main() -> int:
    out: dict[str, object] = {"python": platform.python_version(), "machine": platform.machine()}
    for name in SECTIONS:
        try:
            mod = importlib.import_module(f"tests.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"tests.{name}":
                raise
            continue
        print(f"bench: {name} ...", file=sys.stderr)
        out[name.removeprefix("bench_")] = mod.run()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
