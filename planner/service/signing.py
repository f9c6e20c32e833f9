"""MAVLink 2 signing key files: 32 raw bytes or 64 hex characters, readable by the owner only."""

from __future__ import annotations

import stat
from pathlib import Path


class KeyFileError(ValueError):
    """A signing key file that must not be used; the message names the file and the problem."""


def load_signing_key(path: Path) -> bytes:
    try:
        mode = path.stat().st_mode
        raw = path.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"--signing-key {path}: cannot read: {exc.strerror or exc}") from exc
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(
            f"--signing-key {path}: permissions {stat.filemode(mode)} let group/others read it; chmod 600 it"
        )
    text = raw.strip()
    if len(raw) == 32:
        return raw
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise KeyFileError(
        f"--signing-key {path}: expected 32 raw bytes or 64 hex characters, got {len(raw)} bytes"
    )
