"""A real full file system for the tests: a small tmpfs mounted in a temporary directory.

Mounting needs root (CAP_SYS_ADMIN); the suite runs as root in CI. Where it cannot mount, a test
that needs it FAILS with the reason (it never skips: a disk-full guarantee that is not tested is not
a guarantee). ``fill`` takes every free block, so the next write that needs one gets ENOSPC.
"""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def small_tmpfs(mount_point: Path, size_kib: int, read_only: bool = False) -> Iterator[Path]:
    """``mount -t tmpfs -o size=<size_kib>k[,ro]`` on ``mount_point`` (created) while the block runs."""
    mount_point.mkdir(parents=True, exist_ok=True)
    options = f"size={size_kib}k,mode=0755" + (",ro" if read_only else "")
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mount_point)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if proc.returncode != 0:
        pytest.fail(
            f"cannot mount a {size_kib} KiB tmpfs on {mount_point} for a real full-disk test "
            f"(needs root / CAP_SYS_ADMIN): {proc.stderr.strip() or proc.returncode}"
        )
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "-l", str(mount_point)], capture_output=True, check=False)


def fill(directory: Path, name: str = "filler") -> Path:
    """Write ``directory/name`` until the file system answers ENOSPC to a 1-byte write; returns it."""
    path = directory / name
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        chunk = 1 << 16
        while chunk:
            try:
                if os.write(fd, b"\0" * chunk) < chunk:
                    chunk //= 2
            except OSError as exc:
                if exc.errno != errno.ENOSPC:
                    raise
                chunk //= 2
    finally:
        os.close(fd)
    return path
