"""``radarnav missions`` and the bundled files by name; the conventions of every sub-command (global
options after the sub-command, help text with defaults, exit codes in ``--help``, ``--version``); the
generated mission reference equals the committed docs/mission-reference.md."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from planner import catalog
from planner.mission import load_mission
from planner.trajectory import load_trajectory
from planner.validation import ConfigError
from radarnav.cli import COMMANDS, build_parser, main
from radarnav.cli.missions import mission_reference
from sim.world import load_world
from tests.paths import REPO_ROOT


def test_the_committed_mission_reference_is_the_generated_one() -> None:
    committed = (REPO_ROOT / "docs" / "mission-reference.md").read_text()
    assert committed == mission_reference(), (
        "docs/mission-reference.md is stale: radarnav missions --reference > docs/mission-reference.md"
    )


def test_the_reference_names_every_field_of_every_section() -> None:
    from pydantic import BaseModel

    from planner.mission import Mission

    text = mission_reference()

    def keys(model: type[BaseModel], prefix: str) -> list[str]:
        out = []
        for name, info in model.model_fields.items():
            out.append(prefix + name)
            ann = info.annotation
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                out += keys(ann, f"{prefix}{name}.")
        return out

    all_keys = keys(Mission, "")
    assert {"flight.ceiling_m", "policy.reward.w_map", "detector.link.observation_s", "radar.array"} <= set(
        all_keys
    )
    for k in all_keys:
        assert f"| `{k}` |" in text, k
    assert "| `flight.ceiling_m` | float | 3 | > 0, ≤ 120 |" in text
    assert "| `flight.stop_action` | `hold` \\| `land` \\| `rtl` | `hold` |" in text
    assert "| `name` | str | *required* |" in text


def test_the_reference_names_every_field_of_a_world_file() -> None:
    """The world part: its top level, every object's, the target's and the target draw's fields; its
    area and link budget point at the mission's sections instead of repeating them."""
    from sim.world import Box, Point, TargetDraw, World

    text = mission_reference()
    world = text[text.index("# World file reference") :]
    for prefix, model in (("", World), ("objects[].", Box), ("target.", Point), ("target_draw.", TargetDraw)):
        for name in model.model_fields:
            assert f"| `{prefix}{name}` |" in world, prefix + name
    assert "(the section `area` above)" in world and "(the section `detector.link` above)" in world
    assert "## `area`" not in world and "## `link_budget`" not in world


def test_the_bundled_names_resolve_to_the_repository_files() -> None:
    root = REPO_ROOT / "missions"
    assert catalog.missions_root() == root  # a checkout reads missions/ itself
    assert catalog.resolve("mission", "paper-10x10-t1") == root / "paper-10x10-t1.yaml"
    assert catalog.resolve("world", "paper-room") == root / "worlds" / "paper-room.yaml"
    assert catalog.resolve("trajectory", "T2") == root / "trajectories" / "T2.yaml"
    assert catalog.names("trajectory") == ["T1", "T2", "T3"]
    assert {"default", "real-flight", "paper-4x4-t2-eps"} <= set(catalog.names("mission"))
    # a path stays a path, whatever it names
    assert catalog.resolve("world", "missions/worlds/paper-room.yaml") == Path(
        "missions/worlds/paper-room.yaml"
    )
    assert load_mission("paper-10x10-t1") == load_mission(root / "paper-10x10-t1.yaml")
    assert load_world("paper-room-t2") == load_world(root / "worlds" / "paper-room-t2.yaml")
    assert load_trajectory("T3") == load_trajectory(str(root / "trajectories" / "T3.yaml"))


@pytest.mark.parametrize(
    ("kind", "value", "message"),
    [
        ("mission", "paper-99x99", "mission = 'paper-99x99': not a file and not one of ['default',"),
        (
            "world",
            "nowhere",
            "world = 'nowhere': not a file and not one of ['cluttered-room', 'corridor', 'empty-office', "
            "'hall', 'hall-drawn-target', 'occluded-target', 'office-floor', 'paper-room', 'paper-room-t2', "
            "'two-rooms', 'warehouse', 'warehouse-drawn-target']",
        ),
        ("trajectory", "T9", "trajectory = 'T9': not a file and not one of ['T1', 'T2', 'T3']"),
    ],
)
def test_an_unknown_name_is_an_error_listing_the_bundled_names(kind: str, value: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        catalog.resolve(kind, value)  # type: ignore[arg-type]
    assert str(exc.value).startswith(message)


def test_a_suffixless_file_that_is_no_bundled_name_is_a_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "mine").write_text((REPO_ROOT / "missions" / "paper-4x4-t1.yaml").read_text())
    (tmp_path / "default").write_text("name: shadowed\n")
    monkeypatch.chdir(tmp_path)
    assert catalog.resolve("mission", "mine") == Path("mine")
    assert catalog.resolve("mission", "default") == REPO_ROOT / "missions" / "default.yaml"  # bundled first


def test_a_mission_may_name_a_bundled_world(tmp_path: Path) -> None:
    text = (REPO_ROOT / "missions" / "paper-4x4-t1.yaml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("world:")]
    (tmp_path / "m.yaml").write_text("\n".join([*lines, "world: paper-room-t2", ""]))
    m = load_mission(tmp_path / "m.yaml")
    assert m.world == str(REPO_ROOT / "missions" / "worlds" / "paper-room-t2.yaml")


def test_missions_lists_what_is_shipped(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["missions"]) == 0
    out = capsys.readouterr().out
    for kind in ("mission", "world", "trajectory"):
        for name in catalog.names(kind):  # type: ignore[arg-type]
            assert f"  {name} " in out or out.count(f"  {name}\n"), name
    assert "middle row" in out  # T1's description


def test_missions_schema_is_the_pydantic_schema(capsys: pytest.CaptureFixture[str]) -> None:
    from planner.mission import Mission

    assert main(["missions", "--schema"]) == 0
    assert json.loads(capsys.readouterr().out) == Mission.model_json_schema()


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_every_option_of_every_command_has_help_with_its_default() -> None:
    subs = _subparsers(build_parser())
    assert set(COMMANDS) | {"router"} == set(subs)
    missing = []
    for name, p in subs.items():
        fmt = p._get_formatter()
        for a in p._actions:
            if a.help == argparse.SUPPRESS or isinstance(a, argparse._HelpAction):
                continue
            text = fmt._get_help_string(a) if a.help else ""  # type: ignore[attr-defined]
            if not text.strip():
                missing.append(f"{name} {a.option_strings or a.dest}: no help")
                continue
            shows_default = (
                a.required
                or a.nargs == 0
                or not a.option_strings
                or "default" in text
                or a.default in (None, [])
            )
            if not shows_default:
                missing.append(f"{name} {a.option_strings}: help does not show the default")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("command", [*COMMANDS, "router"])
def test_help_states_the_exit_codes(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "exit status:" in out and "\n  2  an input error" in out
    if command == "health":  # a healthcheck follows Docker's convention
        assert "\n  0  healthy" in out and "\n  1  unhealthy" in out
    else:
        assert "\n  0  success" in out and "\n  3  run/replay" in out
    assert "-q, --quiet" in out and "-v, --verbose" in out


def test_global_options_before_or_after_the_sub_command() -> None:
    p = build_parser()
    for argv, verbose, quiet in [
        (["missions"], False, False),
        (["-v", "missions"], True, False),
        (["missions", "-v"], True, False),
        (["missions", "--quiet"], False, True),
        (["-q", "missions"], False, True),
    ]:
        a = p.parse_args(argv)
        assert (a.verbose, a.quiet) == (verbose, quiet), argv
    a = p.parse_args(["replay", "default", "--quiet", "--out", "x"])
    assert a.quiet and a.command == "replay"
    a = p.parse_args(["run", "default", "-q", "--out", "x"])
    assert a.quiet and a.command == "run"
    assert main(["missions", "-v", "-q"]) == 2  # one or the other


def test_version_prints_the_distribution_version() -> None:
    from importlib import metadata

    r = subprocess.run(
        [sys.executable, "-m", "radarnav", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0
    assert r.stdout.strip() == f"radarnav {metadata.version('radarnav')}"


def _readme_commands(section: str) -> list[list[str]]:
    """The ``radarnav ...`` command lines in the sh blocks of a README section (continuations joined,
    comments dropped)."""
    import shlex

    text = (REPO_ROOT / "README.md").read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    cmds = []
    for block in body.split("```sh\n")[1:]:
        code = block.split("```", 1)[0].replace("\\\n", " ")
        for line in code.splitlines():
            argv = shlex.split(line, comments=True)
            if argv and argv[0] == "radarnav":
                cmds.append(argv[1:])
    return cmds


def test_the_first_five_minutes_commands_are_valid_and_use_shipped_names() -> None:
    cmds = _readme_commands("First five minutes")
    wanted = {"missions", "simulate", "evaluate", "map", "roc", "replay", "radar", "run"}
    assert {c[0] for c in cmds} >= wanted
    p = build_parser()
    for argv in cmds:
        args = p.parse_args(argv)
        for attr, kind in (("mission", "mission"), ("world", "world"), ("trajectory", "trajectory")):
            value = getattr(args, attr, None)
            if value is not None:
                assert catalog.resolve(kind, value).is_file(), (argv, value)  # type: ignore[arg-type]
        for m in getattr(args, "missions", None) or []:
            assert catalog.resolve("mission", m).is_file()
