"""Atomic file writes (write beside the target, fsync, rename) and versioned JSON reads.

Every file pinsa writes goes through ``replaced_atomically``: the content is written to a
temporary file beside the target, flushed to disk, and renamed over the target (then the folder is
synced), so a crash at any moment leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pinsa.errors import InputError


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems cannot fsync a folder; the rename is still atomic
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def replaced_atomically(path: str | Path) -> Iterator[Path]:
    """Give a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The caller writes the whole file to the yielded path (by any library: h5py, numpy, plain
    bytes); on leaving the block it is fsynced and renamed over ``path``. On an error the
    temporary file is removed and ``path`` is left as it was.

    Raises:
        InputError: the folder cannot be created or written.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        # mkstemp makes the file 0600; a written file gets the mode any new file would (umask)
        os.fchmod(fd, 0o666 & ~_umask())
        os.close(fd)
    except OSError as exc:
        raise InputError(f"{path}: cannot write here ({exc.strerror})") from None
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` so that readers see either the old or the new content.

    Raises:
        InputError: the folder cannot be created or written.
    """
    with replaced_atomically(path) as tmp:
        tmp.write_bytes(data)


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    write_bytes_atomic(path, (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode())


def read_json_versioned(path: str | Path, format_version: int, what: str, how_to_make: str) -> Any:
    """Read a JSON report written by pinsa, checking its ``format_version``.

    Args:
        path: the file.
        format_version: the version this pinsa reads.
        what: what the file is, for messages (``press_effect.json``).
        how_to_make: the command that makes one, said when the file is missing.

    Raises:
        InputError: missing, not JSON, or another format_version.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: not found; run: {how_to_make}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format_version") != format_version:
        raise InputError(
            f"{path}: unknown {what} format_version (this pinsa reads {format_version})"
        )
    return doc
