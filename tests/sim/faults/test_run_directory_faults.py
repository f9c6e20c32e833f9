"""The run directory under the flying daemon: a REAL full file system and a REAL deletion.

Real parts only: ``radarnav sim`` and ``radarnav run`` as child processes (the rig of
``test_daemon_faults.py``). The full disk is a small tmpfs mounted on ``--out`` and filled by a file
written until the kernel answers ENOSPC (``tests/fs_helpers.py``): not a symlink to ``/dev/full``, not
RLIMIT_FSIZE (which gives EFBIG to one process, not a full file system), but the file system every
writer of the daemon shares (``.tlog``, ``steps.jsonl``, checkpoint, report). Mounting needs root
(CAP_SYS_ADMIN), which CI has; where it cannot mount, the test FAILS naming the reason, never skips.
The deletion is ``shutil.rmtree`` of ``--out`` while the daemon flies. docs/reliability.md lists both.
"""

from __future__ import annotations

import json
import shutil
import signal
import time
from pathlib import Path

import pytest

from tests.fs_helpers import fill, small_tmpfs
from tests.sim.faults.test_daemon_faults import EXIT_ABORTED, Rig, rig

pytestmark = pytest.mark.timeout(420)

#: Room for a whole mission's run directory (mission.tlog ~1 MB at speedup 5) with a margin.
TMPFS_KIB = 8192


def assert_no_torn_or_empty_file(out: Path) -> None:
    """Nothing half-written: no temporary file left, no 0-byte file (the empty step log of a run that
    has not yet taken a step aside), every JSON file parses, every step line parses."""
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(".tmp")], names
    for p in out.iterdir():
        if p.is_file() and p.name not in ("filler", "steps.jsonl", ".lock"):
            assert p.stat().st_size > 0, f"0-byte {p.name} in {names}"
    for p in out.glob("*.json"):
        json.loads(p.read_text())
    text = (out / "steps.jsonl").read_text()
    assert text == "" or text.endswith("\n"), "torn last line in steps.jsonl"
    for line in text.splitlines():
        json.loads(line)


def assert_checkpoint_consistent(out: Path, min_step: int) -> dict:
    """The checkpoint is a valid one of step >= ``min_step`` and the step log holds what it records."""
    saved = json.loads((out / "checkpoint.json").read_text())
    assert saved["format"] == "radarnav-checkpoint/1" and saved["agent"]["step"] >= min_step, saved
    assert (out / "steps.jsonl").stat().st_size >= saved["steps_offset"]
    return saved


def test_disk_full_mid_mission_holds_keeps_the_last_checkpoint_and_the_old_report(tmp_path: Path) -> None:
    """A real ENOSPC on --out (tmpfs of 8 MiB filled to the last block after step 4 of a resumed run).

    Run 1 is stopped by SIGINT after 2 steps, so a good summary.json and trajectory.png exist. Run 2
    resumes; the disk is filled: the first writer to need a block fails (the .tlog, at 20+ frames/s, or
    a step line), the daemon commands Hold, logs the file and the reason, does not write a report over
    the old one (exit 3); summary.json and trajectory.png are run 1's, byte for byte, the checkpoint is
    a valid one of step >= 4. Run 3, after the filler is removed, completes the mission equal to the
    offline run: no step lost or repeated."""
    with rig(tmp_path) as r, small_tmpfs(r.out, TMPFS_KIB):
        d = r.daemon()
        r.wait_steps(2, d)
        d.send_signal(signal.SIGINT)
        assert r.finish(d, 60) == 0, r.log()
        old_summary = (r.out / "summary.json").read_bytes()
        old_figure = (r.out / "trajectory.png").read_bytes()
        assert json.loads(old_summary)["status"] == "interrupted"

        d = r.daemon()
        r.wait_steps(5, d)  # 4 decision steps after the initial scan (step -1)
        filler = fill(r.out)
        t_full = time.monotonic()
        assert r.finish(d, 120) == EXIT_ABORTED, r.log()
        log = r.log()
        assert "No space left on device" in log and "mission aborted: cannot" in log, log
        assert "run report not written: cannot write" in log, log
        assert "Traceback" not in log, log
        assert r.fault(kind="status")["mode"] == "AUTO.LOITER", log  # Hold, verified on the vehicle
        assert time.monotonic() - t_full < 60
        assert (r.out / "summary.json").read_bytes() == old_summary  # never a 0-byte or torn report
        assert (r.out / "trajectory.png").read_bytes() == old_figure
        assert_no_torn_or_empty_file(r.out)
        assert_checkpoint_consistent(r.out, 4)

        filler.unlink()
        assert r.finish(r.daemon()) == 0, r.log()
        assert json.loads((r.out / "summary.json").read_text())["status"] == "completed"
        assert_no_torn_or_empty_file(r.out)
        r.assert_complete_and_offline()


def _rmtree_while_flying(r: Rig) -> None:
    """``shutil.rmtree`` of --out, retried until the directory itself is gone: the daemon still
    creates files in it ("Directory not empty") and renames its temporary files (a file listed
    by rmtree is gone when it gets to it: FileNotFoundError, the directory still there)."""
    for _ in range(200):
        try:
            shutil.rmtree(r.out)
        except OSError:
            time.sleep(0.005)
        if not r.out.exists():
            return
    raise AssertionError("could not delete the run directory")


def test_run_directory_deleted_mid_mission_holds_and_exits_3_without_a_traceback(tmp_path: Path) -> None:
    """The issue's case (was: uncaught FileNotFoundError, exit 1, setpoint stream stopped without
    Hold): the run directory deleted after step 3. The daemon notices within its next 20 ms check
    (or at the next write), commands Hold, says which directory is gone and that the report was not
    written, exits 3 and does not recreate the directory (a deleted or unmounted --out is the
    operator's decision, and writing in its place could fill another file system)."""
    with rig(tmp_path) as r:
        d = r.daemon()
        r.wait_steps(4, d)
        _rmtree_while_flying(r)
        t_gone = time.monotonic()
        assert r.finish(d, 120) == EXIT_ABORTED, r.log()
        log = r.log()
        assert "mission aborted:" in log and "is gone" in log, log
        assert "run report not written: cannot write" in log and "is gone" in log, log
        assert "Traceback" not in log, log
        assert r.fault(kind="status")["mode"] == "AUTO.LOITER", log
        assert time.monotonic() - t_gone < 60
        assert not r.out.exists()


def test_a_full_run_directory_at_start_is_an_input_error_and_nothing_is_sent(tmp_path: Path) -> None:
    """--out on a tmpfs that is already full: refused before the daemon sends anything (exit 2, one
    line naming --out and the reason); the vehicle stays disarmed in its boot mode."""
    with rig(tmp_path) as r, small_tmpfs(r.out, 256):
        fill(r.out)
        mode_before = r.fault(kind="status")["mode"]
        d = r.daemon()
        assert r.finish(d, 60) == 2, r.log()
        log = r.log()
        assert f"radarnav run: error: --out = '{r.out}': cannot " in log, log
        assert "No space left on device" in log and "Traceback" not in log, log
        status = r.fault(kind="status")
        assert status["armed"] is False and status["mode"] == mode_before, status
        assert_no_torn_or_empty_file_at_start(r.out)


def assert_no_torn_or_empty_file_at_start(out: Path) -> None:
    """Only the filler and empty placeholders the lock or the step log may have created."""
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(".tmp")], names
    assert not (out / "checkpoint.json").exists() and not (out / "summary.json").exists(), names
