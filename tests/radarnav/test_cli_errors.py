"""Clean failures of every sub-command (issue 9 item 8): a bad argument or input file is one error line
naming the option (or field) and the value, exit code 2, no traceback, and nothing is written into
``--out``. In-process ``radarnav.cli.main`` calls (fast), plus a subprocess check of the real exit code.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from radarnav.cli import main
from tests.fs_helpers import small_tmpfs
from tests.paths import REPO_ROOT

ROOT = REPO_ROOT
DEFAULT = ROOT / "missions" / "default.yaml"
ZENOH = ["--zenoh-listen", "tcp/127.0.0.1:1"]  # never opened: every case fails before

#: Every case fails before anything starts; a validation gap would start a service: fail, do not hang.
pytestmark = pytest.mark.timeout(60)


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    """``main(argv)`` returns 2 with the error on the last stderr line (argparse's usage lines before it
    are fine), naming every needle; no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    last = lines[-1]
    assert last.startswith(f"radarnav {argv[0]}: error: "), err
    assert len([ln for ln in lines if "error:" in ln]) == 1, err
    for n in needles:
        assert n in last, (n, last)
    return last


@pytest.fixture()
def out(tmp_path: Path) -> Path:
    return tmp_path / "out"


@pytest.fixture()
def afile(tmp_path: Path) -> Path:
    p = tmp_path / "afile"
    p.write_text("x\n")
    return p


@pytest.fixture()
def blocked(tmp_path: Path) -> tuple[Path, Path, Path]:
    """(mission with its start inside an object, mission whose start has no admissible move, their world)."""
    w = tmp_path / "w.yaml"
    w.write_text(
        "name: walls\nobjects:\n"
        "  - {x_m: [2.0, 2.0], y_m: [4.5, 4.5]}\n  - {x_m: [0.0, 0.0], y_m: [4.5, 4.5]}\n"
        "  - {x_m: [1.0, 1.0], y_m: [5.5, 5.5]}\n  - {x_m: [1.0, 1.0], y_m: [3.5, 3.5]}\n"
        "  - {x_m: [5.0, 5.0], y_m: [5.0, 5.0]}\n"
    )
    inside = tmp_path / "inside.yaml"
    inside.write_text("name: inside\nstart_m: [5.0, 5.0]\nworld: w.yaml\n")
    trapped = tmp_path / "trapped.yaml"
    trapped.write_text("name: trapped\nworld: w.yaml\n")  # default start (1, 4.5), walled in
    return inside, trapped, w


# --- seeds ------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["-1", str(2**32), "1.5", "x"])
@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", str(DEFAULT)],
        ["map"],
        ["roc", "--quiet"],
        ["replay", str(DEFAULT)],
        ["run", str(DEFAULT)],
    ],
    ids=lambda a: a[0],
)
def test_bad_seed(capsys: pytest.CaptureFixture[str], out: Path, argv: list[str], value: str) -> None:
    _fails(capsys, [*argv, "--seed", value, "--out", str(out)], "--seed", value)
    assert not out.exists()


def test_bad_seed_sim_and_evaluate(capsys: pytest.CaptureFixture[str], out: Path) -> None:
    _fails(capsys, ["sim", "--seed", "-1", *ZENOH], "--seed", "-1")
    _fails(capsys, ["evaluate", str(DEFAULT), "--seed0", "-1", "--out", str(out)], "--seed0", "-1")
    _fails(
        capsys,
        ["evaluate", str(DEFAULT), "--seed0", str(2**32 - 2), "--seeds", "3", "--out", str(out)],
        "--seed0",
        "2**32",
    )
    assert main(["sim", "--seed", str(2**32 - 1), "--mavlink-out", "bogus"]) == 2  # the top seed is fine
    assert "--mavlink-out" in capsys.readouterr().err
    assert not out.exists()


# --- speedup ----------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "1e9", "fast"])
def test_bad_speedup(capsys: pytest.CaptureFixture[str], out: Path, value: str) -> None:
    _fails(capsys, ["replay", str(DEFAULT), "--speedup", value, "--out", str(out)], "--speedup", value)
    _fails(capsys, ["sim", "--speedup", value, *ZENOH], "--speedup", value)
    assert not out.exists()


def test_bad_speedup_from_the_environment(
    capsys: pytest.CaptureFixture[str], out: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("RADARNAV_SPEEDUP", "0")
    _fails(capsys, ["replay", str(DEFAULT), "--out", str(out)], "--speedup", "'0'")
    assert not out.exists()


# --- --out ------------------------------------------------------------------------------------
OUT_COMMANDS = [
    ["simulate", str(DEFAULT)],
    ["evaluate", str(DEFAULT), "--seeds", "1"],
    ["map"],
    ["roc", "--quiet"],
    ["replay", str(DEFAULT)],
    ["run", str(DEFAULT)],
]


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_out_is_a_file(capsys: pytest.CaptureFixture[str], afile: Path, argv: list[str]) -> None:
    _fails(capsys, [*argv, "--out", str(afile)], "--out", str(afile), "not a directory")
    _fails(capsys, [*argv, "--out", str(afile / "sub")], "--out", str(afile), "not a directory")
    assert afile.read_text() == "x\n"


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_out_not_writable(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    parent = tmp_path / "ro"
    parent.mkdir()
    real_access = os.access
    monkeypatch.setattr(  # root passes a chmod: make the check itself see an unwritable directory
        "radarnav.cli.common.os.access", lambda p, mode: False if Path(p) == parent else real_access(p, mode)
    )
    _fails(capsys, [*argv, "--out", str(parent / "a" / "b")], "--out", "not writable")
    _fails(capsys, [*argv, "--out", str(parent)], "--out", "not writable")
    assert list(parent.iterdir()) == []


def test_out_not_writable_for_real(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """No patched check: a mode-500 directory, or for root (who writes into those) a read-only tmpfs."""
    parent = tmp_path / "ro"
    argv = ["simulate", str(DEFAULT), "--out", str(parent / "x")]
    if os.geteuid() == 0:
        with small_tmpfs(parent, 64, read_only=True):
            _fails(capsys, argv, "--out", "not writable")
        return
    parent.mkdir(mode=0o500)
    try:
        _fails(capsys, argv, "--out", "not writable")
    finally:
        parent.chmod(0o700)


# --- counts and lists -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["roc", "--trials", "0"], ["--trials", "0"]),
        (["roc", "--trials", "many"], ["--trials", "many"]),
        (["roc", "--pfa-grid", "0,0.5"], ["--pfa-grid", "0,0.5"]),
        (["roc", "--pfa-grid", "0.1,1"], ["--pfa-grid", "0.1,1"]),
        (["roc", "--pfa-grid", "nan"], ["--pfa-grid", "nan"]),
        (["roc", "--pfa-grid", ","], ["--pfa-grid", "','"]),
        (["roc", "--distances", "-1"], ["--distances", "-1"]),
        (["roc", "--distances", "5,inf"], ["--distances", "inf"]),
        (["roc", "--distances", "1,x"], ["--distances", "1,x"]),
        (["evaluate", str(DEFAULT), "--seeds", "0"], ["--seeds", "0"]),
        (["evaluate", str(DEFAULT), "--jobs", "0"], ["--jobs", "0"]),
        (["evaluate", str(DEFAULT), "--policies", "bogus"], ["policy", "bogus"]),
        (["evaluate", str(DEFAULT), "--policies", ","], ["--policies", "','"]),
        (["simulate", str(DEFAULT), "--policy", "bogus"], ["policy", "bogus"]),
        (["simulate", str(DEFAULT), "--policy", "fixed:T9"], ["trajectory", "T9"]),
        (["map", "--trajectory", "T9"], ["trajectory", "T9"]),
        (["map", "--array", "3x3"], ["--array", "3x3"]),
    ],
    ids=lambda v: (
        " ".join(v) if isinstance(v, list) and v and v[0] in ("roc", "map", "evaluate", "simulate") else ""
    ),
)
def test_bad_numbers_and_names(
    capsys: pytest.CaptureFixture[str], out: Path, argv: list[str], needles: list[str]
) -> None:
    _fails(capsys, [*argv, "--out", str(out)], *needles)
    assert not out.exists()


# --- input files ------------------------------------------------------------------------------
def test_bad_files(capsys: pytest.CaptureFixture[str], tmp_path: Path, out: Path) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: d\nsteps: 3\nsteps: 4\n")
    high = tmp_path / "high.yaml"
    high.write_text(f"name: h\naltitude_m: 10000\nworld: {ROOT / 'missions/worlds/paper-room.yaml'}\n")
    for cmd in (["simulate"], ["evaluate"], ["replay"], ["run"]):
        _fails(capsys, [*cmd, str(empty), "--out", str(out)], str(empty), "empty mission")
        _fails(capsys, [*cmd, str(dup), "--out", str(out)], "duplicate key 'steps'", "line 3")
        _fails(capsys, [*cmd, str(high), "--out", str(out)], "altitude_m = 10000 m", "flight.ceiling_m")
        _fails(capsys, [*cmd, str(tmp_path / "none.yaml"), "--out", str(out)], "none.yaml", "cannot read")
    _fails(capsys, ["map", "--world", str(empty), "--out", str(out)], str(empty), "empty world")
    _fails(capsys, ["replay", str(DEFAULT), "--world", str(empty), "--out", str(out)], "empty world")
    _fails(capsys, ["sim", "--world", str(empty), *ZENOH], str(empty), "empty world")
    _fails(capsys, ["sim", "--mission", str(high), *ZENOH], "altitude_m")
    _fails(capsys, ["radar", "--world", str(empty), *ZENOH], "empty world")
    assert not out.exists()


# --- the start-point check, identical in simulate, replay, run and sim ---------------------------
@pytest.mark.parametrize("cmd", ["simulate", "evaluate", "replay", "run"])
def test_start_refused_everywhere(
    capsys: pytest.CaptureFixture[str], out: Path, blocked: tuple[Path, Path, Path], cmd: str
) -> None:
    inside, trapped, _ = blocked
    extra = ZENOH if cmd == "run" else []
    _fails(capsys, [cmd, str(inside), *extra, "--out", str(out)], "start_m = [5.0, 5.0]", "inside an object")
    _fails(
        capsys,
        [cmd, str(trapped), *extra, "--out", str(out)],
        "start_m = [1.0, 4.5]",
        "no admissible first move",
    )
    assert not out.exists()


def test_start_refused_by_replay_world_and_sim(
    capsys: pytest.CaptureFixture[str], out: Path, blocked: tuple[Path, Path, Path]
) -> None:
    inside, trapped, world = blocked
    _fails(
        capsys, ["replay", str(DEFAULT), "--world", str(world), "--out", str(out)], "no admissible first move"
    )
    _fails(capsys, ["sim", "--mission", str(inside), "--world", str(world), *ZENOH], "inside an object")
    _fails(capsys, ["sim", "--mission", str(trapped), "--world", str(world), *ZENOH], "no admissible")
    assert not out.exists()


# --- radarnav sim names its options -------------------------------------------------------------
@pytest.mark.parametrize(
    ("option", "value"),
    [("--mavlink-out", "bogus"), ("--mavlink-out", "udp:127.0.0.1:99999"), ("--mavlink-in", "x"),
     ("--mavlink-in", "70000"), ("--gcs-out", "udp:host"), ("--sysid", "0"), ("--sysid", "256"),
     ("--vehicle-id", "bad id")],
)  # fmt: skip
def test_sim_names_the_option(capsys: pytest.CaptureFixture[str], option: str, value: str) -> None:
    _fails(capsys, ["sim", option, value, *ZENOH], option, value)


@pytest.mark.parametrize(
    ("option", "value"),
    [("--altitude-m", "nan"), ("--origin-ned", "nan,0"), ("--start", "1"), ("--start", "1,inf"),
     ("--vehicle-id", "bad id"), ("--seed", "-1")],
)  # fmt: skip
def test_radar_names_the_option(capsys: pytest.CaptureFixture[str], option: str, value: str) -> None:
    _fails(capsys, ["radar", option, value, *ZENOH], option)


# --- the real process -------------------------------------------------------------------------
def test_exit_code_and_one_line_in_a_subprocess(tmp_path: Path) -> None:
    out = tmp_path / "out"
    for argv in (
        ["simulate", str(DEFAULT), "--seed", "-1", "--out", str(out)],
        ["replay", str(DEFAULT), "--speedup", "nan", "--out", str(out)],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "radarnav", *argv], capture_output=True, text=True, timeout=60, cwd=ROOT
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert proc.stderr.strip().splitlines()[-1].startswith(f"radarnav {argv[0]}: error: argument --")
        assert not out.exists()
