"""The wheel as a new user gets it: built with ``pip wheel . --no-deps``, installed (not editable) into
a fresh virtual environment, and run from a directory that is not the repository.

Offline and fast: the fresh environment reaches the project environment's third-party packages through
one ``.pth`` line (the radarnav code and data come only from the wheel: its editable finder is not
loaded, which the test checks), and the wheel is installed with ``--no-deps --no-index``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.paths import REPO_ROOT

#: What the wheel is built from (a copy, so that the build never writes into the working tree).
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "planner", "sim", "radarnav", "missions")


def _python_packages(root: Path) -> set[str]:
    return {
        ".".join(p.parent.relative_to(root).parts)
        for top in ("planner", "sim", "radarnav")
        for p in (root / top).rglob("__init__.py")
    }


def test_pyproject_lists_every_code_package_and_the_missions() -> None:
    conf = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    code = _python_packages(REPO_ROOT)
    assert code - listed == set(), "packages missing from pyproject.toml [tool.setuptools] packages"
    assert listed - code == {
        "planner.missions",
        "planner.missions.worlds",
        "planner.missions.trajectories",
        "planner.missions.scenarios",
        "radarnav.monitor.static",  # the live page's files: a data directory, as setuptools wants it listed
    }
    assert conf["package-dir"] == {"planner.missions": "missions"}


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the fresh environment's bin directory, a working directory outside the repository)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in SOURCES:
        p = REPO_ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=ignore)
        else:
            shutil.copy2(p, src / name)
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    subprocess.run(
        [*pip, "wheel", str(src), "--no-deps", "--no-build-isolation", "--no-index", "-q", "-w", str(dist)],
        check=True,
        cwd=tmp,
        timeout=300,
    )
    (wheel,) = dist.glob("radarnav-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for f in (
        "planner/missions/default.yaml",
        "planner/missions/worlds/paper-room.yaml",
        "planner/missions/scenarios/warehouse.yaml",
    ):
        assert f in names
    assert "planner/missions/trajectories/T1.yaml" in names
    assert not [n for n in names if n.startswith(("tests/", "missions/"))]

    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    # Third-party packages of the project environment, appended after the fresh site-packages.
    (site / "zz_project_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [*pip, "--python", str(py), "install", "--no-deps", "--no-index", "-q", str(wheel)],
        check=True,
        timeout=300,
    )
    work = tmp / "elsewhere"
    work.mkdir()
    return venv / "bin", work


def _radarnav(installed: tuple[Path, Path], *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    bindir, work = installed
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    return subprocess.run(
        [str(bindir / "radarnav"), *args], cwd=work, env=env, capture_output=True, text=True, timeout=timeout
    )


def test_the_installed_code_and_data_come_from_the_wheel(installed: tuple[Path, Path]) -> None:
    bindir, work = installed
    code = "import planner, planner.catalog as c; print(planner.__file__); print(c.missions_root())"
    out = subprocess.run(
        [str(bindir / "python"), "-c", code], cwd=work, capture_output=True, text=True, check=True
    ).stdout.split()
    venv = bindir.parent
    assert Path(out[0]).is_relative_to(venv), out
    assert Path(out[1]).is_relative_to(venv) and Path(out[1]).name == "missions", out


def test_missions_version_and_help_from_any_directory(installed: tuple[Path, Path]) -> None:
    r = _radarnav(installed, "missions")
    assert r.returncode == 0, r.stderr
    for name in ("default", "paper-10x10-t1", "paper-room", "T1", "T2", "T3"):
        assert name in r.stdout
    r = _radarnav(installed, "--version")
    assert r.returncode == 0 and r.stdout.strip() == "radarnav 0.1.0", (r.stdout, r.stderr)


def test_simulate_map_and_replay_by_name_from_a_temporary_directory(installed: tuple[Path, Path]) -> None:
    _, work = installed
    r = _radarnav(installed, "simulate", "paper-4x4-t1", "--policy", "fixed:T1", "--out", "sim")
    assert r.returncode == 0, r.stderr
    summary = json.loads((work / "sim" / "summary.json").read_text())
    assert summary["mission"] == "paper-4x4-t1" and summary["policy"] == "fixed:T1"
    assert (work / "sim" / "trajectory.png").stat().st_size > 0

    r = _radarnav(installed, "map", "--array", "4x4", "--out", "map")  # defaults: paper-room, T1
    assert r.returncode == 0, r.stderr
    m = json.loads((work / "map" / "map.json").read_text())
    assert m["world"] == "paper-room" and m["trajectory"] == "T1"
    r = _radarnav(installed, "map", "--world", "paper-room-t2", "--trajectory", "T3", "--out", "map3")
    assert r.returncode == 0, r.stderr
    assert json.loads((work / "map3" / "map.json").read_text())["trajectory"] == "T3"

    r = _radarnav(installed, "replay", "default", "--quiet", "--out", "replay", timeout=400)
    sim_log = work / "replay" / "sim.log"
    assert r.returncode == 0, r.stderr[-3000:] + "\nsim.log:\n" + sim_log.read_text()[-3000:]
    assert " INFO " not in r.stderr  # --quiet: warnings and errors only
    assert "run: default seed 0: completed" in r.stdout  # the one-line result stays
    s = json.loads((work / "replay" / "summary.json").read_text())
    assert s["status"] == "completed", s
    assert len(s["trajectory_m"]) == s["steps"] > 0


def test_an_unknown_name_lists_the_bundled_ones(installed: tuple[Path, Path]) -> None:
    r = _radarnav(installed, "map", "--trajectory", "T9", "--out", "x")
    assert r.returncode == 2
    assert "trajectory = 'T9': not a file and not one of ['T1', 'T2', 'T3']" in r.stderr
    assert not (installed[1] / "x").exists()


#: Test-only tools: the runtime modules must import without them (pyproject.toml `test` extra).
TEST_ONLY = ("mavsdk", "pytest", "_pytest", "hypothesis", "xdist")

_IMPORT_ALL = """
import importlib, importlib.abc, pkgutil, sys
BLOCKED = set(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"test-only package {name} imported")
        return None
sys.meta_path.insert(0, Block())
names = []
for top in ("planner", "sim", "radarnav"):
    pkg = importlib.import_module(top)
    names.append(top)
    mods = pkgutil.walk_packages(pkg.__path__, top + ".")
    names += [m.name for m in mods if not m.name.endswith("__main__")]
for n in names:
    importlib.import_module(n)
print(len(names))
"""


def test_runtime_modules_never_import_test_only_tools() -> None:
    """Every module of planner, sim and radarnav imports with mavsdk, pytest and hypothesis absent."""
    r = subprocess.run(
        [sys.executable, "-c", _IMPORT_ALL, ",".join(TEST_ONLY)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert int(r.stdout.strip()) > 50  # every module was imported


def test_the_runtime_dependencies_leave_out_the_test_tools() -> None:
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    runtime = {d.split(">")[0].split("<")[0].split("=")[0].strip() for d in project["dependencies"]}
    assert not runtime & {"mavsdk", "pytest", "hypothesis", "pytest-xdist", "pytest-timeout"}
    test = " ".join(project["optional-dependencies"]["test"])
    assert "mavsdk" in test and "pytest" in test and "hypothesis" in test
    assert project["license"] == "Apache-2.0"
    text = (REPO_ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text  # the full text, not a notice
