"""Files that are either whole or absent (write to a temporary name in the same folder, then rename), and the two
conversions every result file goes through: plain JSON types, file-name-safe labels.

A crash, a full disk or Ctrl-C in the middle of a write must never leave a half-written checkpoint, config or
result that a later command would read as valid. ``os.replace`` within one folder is atomic on POSIX and Windows.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np


class WriteError(OSError):
    """A file that could not be written, with its path and why in one line (``run_cli`` prints it so): a full disk,
    a folder made read-only, a path through a file. Writers that fail in their own words (torch.save's
    ``unexpected pos``) are turned into this, so every write failure reads the same."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"cannot write {path}: {reason}")
        self.filename = str(path)
        self.reason = reason

    def __str__(self) -> str:
        return str(self.args[0])


@contextmanager
def atomic_write(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path`` for writing; on a clean exit it replaces ``path``, else it is removed.

    ``mode`` is ``"w"`` (text) or ``"wb"`` (bytes). The parent folder is created if needed.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a read-only folder: say which file (a bare write error names none)
        if isinstance(exc, WriteError):
            raise
        raise WriteError(path, exc.strerror or str(exc) or type(exc).__name__) from exc
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def atomic_target(path: str | Path) -> Path:
    """A fresh temporary sibling of ``path`` for writers that need a file name (torch.save, onnx export); the
    caller ``os.replace``-s it into place and unlinks it on failure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; the renamed file gets the usual permissions
    return Path(tmp)


def check_writable(path: str | Path) -> None:
    """Raise ValueError now if ``path`` could not be written later (a folder, a missing or read-only parent),
    so a long computation never ends in a lost result."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output {path} is a folder: give a file name")
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write {path}: {parent} is not a writable folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"cannot write {path}: the file is read-only")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def jsonable(x: Any) -> Any:
    """Plain JSON types: numpy scalars to Python, NaN and inf to None (JSON has neither), tuples to lists."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def safe_name(label: str) -> str:
    """``label`` as a file-name part: anything but letters, digits and ``-_.`` becomes ``_``."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label)
