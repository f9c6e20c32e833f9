"""planner/atomic_files.py: whole files replaced atomically, log lines appended whole.

Failures are real ones the kernel makes on demand: writes into ``/dev/full`` (ENOSPC for every write),
a directory removed under the writer (ENOENT), a name taken by a directory (EISDIR), and a real full
file system for the short-write case (a small tmpfs, see ``tests/fs_helpers.py``).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from planner.atomic_files import FileWriteError, append_line, replacing, temp_path, write_bytes, write_text
from tests.fs_helpers import fill, small_tmpfs


def test_write_replaces_the_file_and_leaves_no_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    write_text(path, "one\n")
    write_text(path, "two\n")
    assert path.read_text() == "two\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_disk_full_keeps_the_old_file_and_removes_the_temporary_file(tmp_path: Path) -> None:
    """The temporary file is a symlink to /dev/full: the kernel answers ENOSPC to the write."""
    path = tmp_path / "summary.json"
    write_text(path, '{"old": 1}\n')
    temp_path(path).symlink_to("/dev/full")
    with pytest.raises(FileWriteError) as info:
        write_bytes(path, b'{"new": 2}\n' * 1000)
    assert info.value.errno == errno.ENOSPC
    assert str(info.value) == f"cannot write {path}: No space left on device"
    assert path.read_text() == '{"old": 1}\n'
    assert not os.path.lexists(temp_path(path))


def test_vanished_directory_is_named(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    shutil.rmtree(run)
    with pytest.raises(FileWriteError) as info:
        write_text(run / "summary.json", "{}")
    assert info.value.errno == errno.ENOENT and info.value.directory_gone
    assert str(info.value).endswith(f"No such file or directory (the directory {run} is gone)")
    with pytest.raises(FileWriteError, match="cannot append to .*steps.jsonl.*is gone"):
        append_line(run / "steps.jsonl", "{}")


def test_a_writer_failing_inside_replacing_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.png"
    write_bytes(path, b"old")

    def half_written(tmp: Path) -> None:
        tmp.write_bytes(b"new, but")
        raise RuntimeError("writer crashed")

    with pytest.raises(RuntimeError, match="writer crashed"), replacing(path) as tmp:
        half_written(tmp)
    assert path.read_bytes() == b"old"
    assert not temp_path(path).exists()


def test_name_taken_by_a_directory_is_a_write_error(tmp_path: Path) -> None:
    path = tmp_path / "map.pgm"
    temp_path(path).mkdir()
    with pytest.raises(FileWriteError, match="cannot write .*map.pgm: Is a directory"):
        write_bytes(path, b"P5")
    assert not path.exists()


def test_append_writes_whole_lines_and_returns_the_length(tmp_path: Path) -> None:
    path = tmp_path / "steps.jsonl"
    write_bytes(path, b"")
    n1 = append_line(path, json.dumps({"step": 0}))
    n2 = append_line(path, json.dumps({"step": 1}) + "\n")
    assert n2 == path.stat().st_size and n1 < n2
    assert [json.loads(x) for x in path.read_text().splitlines()] == [{"step": 0}, {"step": 1}]
    with pytest.raises(ValueError, match="one line expected"):
        append_line(path, "a\nb")
    assert path.stat().st_size == n2


def test_append_never_creates_a_log_that_vanished(tmp_path: Path) -> None:
    with pytest.raises(FileWriteError, match="cannot append to .*: No such file or directory"):
        append_line(tmp_path / "steps.jsonl", "{}")
    assert not (tmp_path / "steps.jsonl").exists()


def test_append_to_dev_full_changes_nothing() -> None:
    with pytest.raises(FileWriteError) as info:
        append_line(Path("/dev/full"), "{}")
    assert info.value.errno == errno.ENOSPC


def test_a_real_full_file_system_never_gets_a_torn_line_or_a_0_byte_file(tmp_path: Path) -> None:
    """A 64 KiB tmpfs filled to a few bytes short of full: the line that does not fit is cut back
    (the kernel writes what fits, then ENOSPC), the log ends on its last whole line; a file written
    whole fails without replacing the old one or leaving a 0-byte file."""
    with small_tmpfs(tmp_path / "fs", size_kib=64) as fs:
        log = fs / "steps.jsonl"
        summary = fs / "summary.json"
        write_text(summary, '{"good": true}\n')
        write_bytes(log, b"")
        good = [json.dumps({"step": k, "pad": "x" * 200}) for k in range(10)]
        for line in good:
            append_line(log, line)
        fill(fs)  # every free block taken
        with pytest.raises(FileWriteError) as info:
            append_line(log, json.dumps({"step": 10, "pad": "y" * 5000}))
        assert info.value.errno == errno.ENOSPC
        assert log.read_text().splitlines() == good
        with pytest.raises(FileWriteError, match="No space left on device"):
            write_text(summary, json.dumps({"big": "z" * 100_000}))
        assert summary.read_text() == '{"good": true}\n'
        assert not [p for p in fs.iterdir() if p.name.endswith(".tmp")]
