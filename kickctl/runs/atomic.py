"""Files that appear whole: atomic replacement, creation only if absent, with the umask's mode.

A file is written to a temporary file in the same folder, flushed, fsynced and then moved into
place (:func:`os.replace`), so a reader sees the old content or the new, never part of it. The
temporary file gets the mode a plain ``open(path, "w")`` would give (0666 less the umask), not
``mkstemp``'s 0600: ``run.json`` and the reports are for sharing.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from kickctl.io import jsonable

__all__ = ["write_json_atomic", "write_text_atomic", "create_file", "read_json"]


def write_json_atomic(path: Path | str, obj: Any) -> None:
    """Write JSON to a temporary file in the same folder, fsync it, and move it into place."""
    write_text_atomic(path, json.dumps(jsonable(obj), indent=2, sort_keys=False, allow_nan=False) + "\n")


def _write_fd(fd: int, text: str | bytes) -> None:
    """Write ``text`` (UTF-8) or bytes to an open file descriptor, flush and fsync it, and close it."""
    with os.fdopen(fd, "wb") as f:
        f.write(text.encode("utf-8") if isinstance(text, str) else text)
        f.flush()
        os.fsync(f.fileno())


def _umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def _mkstemp(path: Path) -> tuple[int, str]:
    """A temporary file beside ``path`` with the mode a plain ``open(path, "w")`` would give it
    (0666 less the umask): ``mkstemp`` makes it 0600, which would make every result file private."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


def write_text_atomic(path: Path | str, text: str | bytes) -> None:
    """Write text (or bytes, as they are) to a temporary file in the same folder, fsync it, and
    move it into place (the temporary file is removed if anything fails). The file gets the
    umask's mode, as one written in place would (``run.json`` and the report are for sharing)."""
    path = Path(path)
    fd, tmp = _mkstemp(path)
    try:
        _write_fd(fd, text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def create_file(path: Path, text: str) -> bool:
    """Create ``path`` holding ``text``, unless it exists (then return False).

    The file appears with its whole content in one step (a hard link to a complete,
    fsynced temporary file), so a concurrent reader never sees it empty or half
    written. On a filesystem without hard links it is created with ``O_EXCL`` and
    then written.
    """
    fd, tmp = _mkstemp(path)
    try:
        _write_fd(fd, text)
        try:
            os.link(tmp, path)
            return True
        except FileExistsError:
            return False
        except OSError:  # no hard links here
            pass
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            return False
        _write_fd(fd, text)
        return True
    finally:
        os.unlink(tmp)


def read_json(path: Path | str) -> Any:
    """The JSON value in ``path`` (its errors as :func:`open` and :func:`json.load` raise them)."""
    with open(path, encoding="utf-8") as f:
        return json.load(f)
