"""`make mutation`: mutation testing (mutmut) of the safety-critical modules, one module at a time.

Each entry of ``MODULES`` names one source file, the functions of it that are mutated (mutmut name
globs; ``*`` = every function) and the tests that cover it; only those tests run against its mutants.
Every module runs in its own scratch copy of the working tree (the tree itself is never touched), so
a run can go on while the sources are being edited. The JSON summary (killed / survived / timeout per
module, the survivors with their diffs, seconds per module) goes to stdout and to ``--out``.

    python -m tests.mutation                      # every module
    python -m tests.mutation planner/safety.py    # one module
    python -m tests.mutation --list               # the table

docs/testing.md records the last result, the reason each survivor is equivalent, and the command.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.paths import REPO_ROOT

#: mutmut's wall-clock limit per mutant is (the tests' time in its clean run + CONSTANT) * MULTIPLIER
#: (mutmut's defaults, 1 s and 15, let a mutant that stops the setpoint stream hang a minute). A
#: mutant past the limit counts as killed (``timeout``): a test that waits for a stream or a step
#: does not end when the mutant stops it. 3x the clean run plus 5 s leaves a test slowed by a shared
#: machine its time (the clean run is timed on the same machine, under the same load).
TIMEOUT_MULTIPLIER = 3.0
TIMEOUT_CONSTANT_S = 5.0

#: What the scratch copy holds: the packages (every one is copied, so imports resolve; only the
#: module under test is mutated), the tests and the data files the tests read.
COPIED = ("planner", "sim", "radarnav", "tests", "missions", "docs", "pyproject.toml", "README.md")


@dataclass(frozen=True)
class Module:
    path: str
    tests: tuple[str, ...]
    functions: tuple[str, ...] = ("*",)
    #: mutants tested at once, as a multiple of ``--max-children``: more than 1 for a module whose
    #: tests mostly wait (a flight waits on the vehicle), so its mutants share the cores
    children_factor: int = 1


MODULES: tuple[Module, ...] = (
    Module("planner/safety.py", ("tests/planner/test_safety.py",)),
    Module(
        "planner/math/lattice.py",
        (
            "tests/planner/math/test_lattice.py",
            "tests/planner/math/test_lattice_rules.py",
            "tests/planner/test_safety.py",
            "tests/planner/test_agent_rules.py",
        ),
        # the move rule and the first-move mask (docs/model.md E.1); the policies' graph helpers are not
        (
            "action_set",
            "action_offsets",
            "destination",
            "move_admissible",
            "admissible",
            "first_moves",
            "cell_free",
            "cell_free_at",
            "inside",
            "cell_flat",
            "passed_fractions",
            "admissible_mask",
        ),
    ),
    Module(
        "planner/agent.py",
        (
            "tests/planner/test_agent_rules.py",
            "tests/sim/test_offline_reference.py",
            "tests/planner/test_random_streams.py",
            "tests/planner/test_target_belief_agent.py",  # the target belief in decide and the checkpoint
        ),
        # the epsilon schedule and draw, the first-move mask, decide / apply, checkpoint and restore
        (
            "epsilon",
            "Agent.first_move_mask",
            "Agent.decide",
            "Agent.apply",
            "Agent.checkpoint",
            "Agent.restore",
        ),
    ),
    Module(
        "planner/mission.py",
        (
            "tests/planner/test_mission_bounds.py",
            "tests/planner/test_mission_load.py",
            "tests/planner/test_mission_paths.py",
        ),
    ),
    Module(
        "planner/protocol/mavlink_signing.py",
        ("tests/planner/protocol/test_mavlink_signing.py", "tests/sim/vehicle/test_signing_replay.py"),
        # the signing and frame-checking rules; the EVENT codec and the TCP/serial framer are not signing
        (
            "signing_timestamp_now",
            "setup_signing",
            "reset_parser",
            "parse_datagram",
            "header_v2",
            "check_extra",
            "_x25",
        ),
    ),
    Module(
        "planner/protocol/scan.py",
        (
            "tests/planner/protocol/test_scan_header_bounds.py",
            "tests/planner/protocol/test_scan_format.py",
            "tests/planner/protocol/test_scan_trust.py",
            "tests/properties/test_scan_format_fuzz.py",
        ),
        # the receiving side: what a scan must be to be used (the encoder is the sender's side)
        (
            "ArrayConfig.mismatch",
            "ScanMessage.grid_pose",
            "decode_scan",
            "_check_header",
            "_check_energy_shape",
            "_check_energy_values",
        ),
    ),
    Module(
        "planner/protocol/scan_rejections.py",
        (
            "tests/planner/protocol/test_scan_rejection_messages.py",
            "tests/planner/protocol/test_scan_format.py",
            "tests/planner/protocol/test_scan_trust.py",
        ),
    ),
    Module(
        "planner/service/setpoints.py",
        # the streamer's own tests; the daemon tests of the same file fly a mission per mutant (minutes)
        tuple(
            f"tests/planner/service/test_setpoint_path.py::{name}"
            for name in (
                "test_the_streamer_takes_only_guarded_setpoints_at_10_hz_or_more",
                "test_the_streamer_sends_the_guarded_point_in_ned_at_its_rate_without_bursts",
                "test_the_streamer_defaults_to_20_hz_and_bounds_its_send_times",
            )
        ),
    ),
    Module(
        "planner/service/checkpoint.py",
        (
            "tests/planner/service/test_step_log.py",
            "tests/planner/service/test_checkpoint_rules.py",
            "tests/planner/report/test_checkpoint_export.py",
        ),
    ),
    Module("sim/vehicle/offboard.py", ("tests/sim/vehicle/test_offboard_entry.py",)),
    Module("planner/service/arrival.py", ("tests/planner/service/test_arrival.py",)),
    Module(
        "planner/service/daemon.py",
        # short flights (2-4 steps at 20x vehicle speed, a few seconds each), not the 13-step mission
        (
            "tests/planner/service/test_daemon_guard.py",
            *(
                f"tests/planner/service/test_setpoint_path.py::{name}"
                for name in (
                    "test_the_stream_holds_its_rate_while_planning_blocks_for_300_ms",
                    "test_a_decision_the_guard_refuses_never_reaches_the_tlog",
                )
            ),
        ),
        # the setpoint path: guard, decide off the loop, stream, arrival (its rule is arrival.py's)
        ("MissionDaemon._guard", "MissionDaemon._fly", "MissionDaemon._arrived"),
        # its flights use about a quarter of a core each (375 CPU s in 725 s with 2 at once)
        children_factor=2,
    ),
)


def _mangled(module: Module, function: str) -> str:
    """mutmut's mutant-name glob of ``function`` (``Class.method`` or ``name``) in ``module``."""
    dotted = module.path.removesuffix(".py").replace("/", ".")
    if function == "*":
        return f"{dotted}.*"
    if "." in function:
        cls, meth = function.split(".", 1)
        return f"{dotted}.x\u01c1{cls}\u01c1{meth}__mutmut_*"
    return f"{dotted}.x_{function}__mutmut_*"


def _scratch(module: Module, root: Path) -> Path:
    work = Path(tempfile.mkdtemp(prefix="mutation-"))
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis", ".pytest_cache")
    for name in COPIED:
        src = root / name
        if src.is_dir():
            shutil.copytree(src, work / name, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, work / name)
    cfg = work / "pyproject.toml"
    text = re.sub(r"(?ms)^\[tool\.mutmut\].*?(?=^\[|\Z)", "", cfg.read_text(encoding="utf-8"))
    toml_list = lambda xs: "[" + ", ".join(json.dumps(x) for x in xs) + "]"  # noqa: E731
    text += (
        "\n[tool.mutmut]\n"
        'source_paths = ["planner", "sim", "radarnav"]\n'
        'also_copy = ["missions", "docs", "README.md"]\n'
        f"only_mutate = {toml_list([module.path])}\n"
        f"pytest_add_cli_args_test_selection = {toml_list(module.tests)}\n"
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-p", "no:randomly", "-q", "-x"]\n'
        # Zenoh and asyncio do not survive a fork of a process that ran them: fork from a clean server.
        'process_isolation = "forkserver"\n'
        "use_git_change_detection = false\n"
        f"timeout_multiplier = {TIMEOUT_MULTIPLIER}\n"
        f"timeout_constant = {TIMEOUT_CONSTANT_S}\n"
    )
    cfg.write_text(text, encoding="utf-8")
    return work


def _mutmut(work: Path, *args: str, timeout_s: float | None = None) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("mutmut")
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run(
        [str(exe), *args], cwd=work, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )


def _diff(work: Path, name: str) -> str:
    shown = _mutmut(work, "show", name).stdout
    return "\n".join(
        line for line in shown.splitlines() if line[:1] in "+-" and not line.startswith(("+++", "---"))
    )


def _children_cpu_s() -> float:
    """User + system CPU seconds of this process's ended (waited-for) children and their children."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_module(module: Module, root: Path, max_children: int, keep: bool) -> dict[str, object]:
    """Mutate ``module`` in a scratch copy, run its tests against every mutant, return its counts."""
    started = time.monotonic()
    cpu_started = _children_cpu_s()
    work = _scratch(module, root)
    try:
        globs = [_mangled(module, f) for f in module.functions]
        children = max_children * module.children_factor
        run = _mutmut(work, "run", "--max-children", str(children), *globs)
        results = _mutmut(work, "results", "--all", "true").stdout
        status: dict[str, str] = {}
        for line in results.splitlines():
            name, sep, verdict = line.strip().rpartition(": ")
            if sep and name:
                status[name] = verdict.strip()
        wanted = [re.compile(re.escape(g).replace(r"\*", ".*") + "$") for g in globs]
        status = {n: v for n, v in status.items() if any(w.match(n) for w in wanted)}
        counts: dict[str, int] = {}
        for verdict in status.values():
            counts[verdict] = counts.get(verdict, 0) + 1
        killed = counts.get("killed", 0)
        timeout = counts.get("timeout", 0)
        survived = counts.get("survived", 0)
        scored = killed + timeout + survived + counts.get("no tests", 0) + counts.get("suspicious", 0)
        survivors = [
            {"mutant": n, "status": v, "diff": _diff(work, n) if v in ("survived", "suspicious") else ""}
            for n, v in sorted(status.items())
            if v not in ("killed", "timeout")
        ]
        return {
            "module": module.path,
            "functions": list(module.functions),
            "tests": list(module.tests),
            "mutants": len(status),
            "killed": killed,
            "timeout": timeout,
            "survived": survived,
            "other": {k: v for k, v in counts.items() if k not in ("killed", "timeout", "survived")},
            "killed_pct": round(100.0 * (killed + timeout) / scored, 1) if scored else None,
            "max_children": children,
            "seconds": round(time.monotonic() - started, 1),
            # CPU of mutmut and every process it ran (all waited for): the machine's load aside
            "cpu_seconds": round(_children_cpu_s() - cpu_started, 1),
            "mutmut_exit": run.returncode,
            "mutmut_tail": run.stdout[-400:].split("\r")[-1] + run.stderr[-800:] if run.returncode else "",
            "survivors": survivors,
            **({"scratch": str(work)} if keep else {}),
        }
    finally:
        if not keep:
            shutil.rmtree(work, ignore_errors=True)


def doc_name(mutant: str) -> str:
    """``Class.method #N`` or ``function #N`` of mutmut's mutant name (as docs/testing.md lists them)."""
    name, _, number = mutant.rpartition("__mutmut_")
    local = name.rsplit(".", 1)[-1]
    if local.startswith("x\u01c1"):
        local = ".".join(local[2:].split("\u01c1"))
    elif local.startswith("x_"):
        local = local[2:]
    return f"{local} #{number}"


def doc_diff(diff: str) -> str:
    """A mutant's diff on one line: the removed lines, then the added ones, joined by `` → ``."""
    lines = diff.splitlines()
    return " → ".join(
        [ln[1:].strip() for ln in lines if ln.startswith("-")]
        + [ln[1:].strip() for ln in lines if ln.startswith("+")]
    )


#: A survivor's line in docs/testing.md: "- `name #N`: `diff` — reason".
_DOC_LINE = re.compile(r"^- `(?P<name>[^`]+) #\d+`: `(?P<diff>.*)` — (?P<reason>.+)$")


def known_reasons(doc: str) -> dict[tuple[str, str], str]:
    """The reason given in ``doc`` (docs/testing.md) for each survivor, by function and diff (the
    numbers change when the function does; the diff does not)."""
    out: dict[tuple[str, str], str] = {}
    for line in doc.splitlines():
        if m := _DOC_LINE.match(line):
            out[(m["name"], m["diff"])] = m["reason"]
    return out


def markdown(rows: list[dict[str, Any]], reasons: dict[tuple[str, str], str] | None = None) -> str:
    """The result table and the survivors of ``rows`` (summary entries) as docs/testing.md shows them,
    each survivor with its reason from ``reasons`` (``known_reasons``) or **reason needed**."""
    out = [
        "| module | mutants | killed | timeout | survived | other | killed % | seconds | CPU seconds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        other = ", ".join(f"{k} {v}" for k, v in r["other"].items()) or "-"
        out.append(
            f"| `{r['module']}` | {r['mutants']} | {r['killed']} | {r['timeout']} | {r['survived']} "
            f"| {other} | {r['killed_pct']} | {r['seconds']} | {r.get('cpu_seconds', '-')} |"
        )
    for r in rows:
        if not r["survivors"]:
            continue
        out += ["", f"**`{r['module']}`**", ""]
        for s in r["survivors"]:
            name, diff = doc_name(s["mutant"]), doc_diff(s["diff"])
            func = name.split(" #")[0]
            reason = (reasons or {}).get((func, diff), "**reason needed**")
            status = "" if s["status"] == "survived" else f" ({s['status']})"
            out.append(f"- `{name}`{status}: `{diff}` — {reason}")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.mutation", description=__doc__.split("\n")[0])
    p.add_argument("modules", nargs="*", help="source files of MODULES to run (default: all)")
    p.add_argument("--out", type=Path, default=REPO_ROOT / "runs" / "mutation" / "summary.json")
    p.add_argument("--max-children", type=int, default=2, help="parallel mutant workers (default 2)")
    p.add_argument("--keep", action="store_true", help="keep the scratch copies (to inspect mutants)")
    p.add_argument("--list", action="store_true", help="print the module table and exit")
    p.add_argument(
        "--markdown", type=Path, nargs="+", metavar="JSON", help="print summaries as markdown and exit"
    )
    p.add_argument(
        "--reasons",
        type=Path,
        metavar="MD",
        help="with --markdown: carry each survivor's reason over from MD",
    )
    args = p.parse_args(argv)
    if args.markdown:
        rows = [row for f in args.markdown for row in json.loads(f.read_text(encoding="utf-8"))["modules"]]
        reasons = known_reasons(args.reasons.read_text(encoding="utf-8")) if args.reasons else None
        print(markdown(rows, reasons), end="")
        return 0
    known = {m.path: m for m in MODULES}
    if args.list:
        for m in MODULES:
            print(f"{m.path}  functions={','.join(m.functions)}  tests={' '.join(m.tests)}")
        return 0
    unknown = [m for m in args.modules if m not in known]
    if unknown:
        print(
            f"error: modules {unknown} not in tests/mutation.py MODULES ({', '.join(known)})", file=sys.stderr
        )
        return 2
    chosen = [known[m] for m in args.modules] if args.modules else list(MODULES)
    rows: list[dict[str, object]] = []
    summary: dict[str, object] = {"tool": "mutmut", "modules": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for module in chosen:
        print(f"mutating {module.path} ...", file=sys.stderr, flush=True)
        row = run_module(module, REPO_ROOT, args.max_children, args.keep)
        rows.append(row)
        print(
            f"  {row['killed']} killed, {row['timeout']} timeout, {row['survived']} survived of "
            f"{row['mutants']} ({row['killed_pct']} %) in {row['seconds']} s ({row['cpu_seconds']} CPU s)",
            file=sys.stderr,
            flush=True,
        )
        # after every module: a run stopped midway keeps the modules it finished
        args.out.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
