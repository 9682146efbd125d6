"""What the mission file writers and readers share: atomic writes and a file error type."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

from ..validation import FieldError

__all__ = ["MissionFileError", "atomic_write_text", "read_text_file"]


class MissionFileError(FieldError):
    """A bad mission file. The message names the file, the place (``line N: FIELD`` for a text
    file, a JSON path such as ``mission.items[2].params[4]`` for a plan) and what was expected.

    ``line`` is the 1-based line number when known, else None.
    """

    def __init__(self, source: str, field: str, expected: str, got: Any = None,
                 detail: str = "", line: int | None = None):
        self.line = line
        where = f"line {line}: {field}" if line is not None and field else (
            f"line {line}" if line is not None else field)
        super().__init__(source, where, expected, got, detail)


def read_text_file(path: str | Path, what: str) -> str:
    """The UTF-8 text of a mission file (a BOM is dropped); a file that cannot be read or is
    not UTF-8 raises :class:`MissionFileError` naming it (``what``: e.g. "a .plan file")."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise MissionFileError(str(path), "", f"a readable {what}",
                               detail=exc.strerror or str(exc)) from exc
    except UnicodeDecodeError as exc:
        raise MissionFileError(str(path), "", "a UTF-8 text file",
                               detail=f"undecodable byte at offset {exc.start}") from exc


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder, flushed
    to disk and then renamed over ``path``: a reader sees the old file or the whole new one,
    and a failed write leaves an existing file untouched. Returns the path."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file 0600: keep the mode of the file replaced, else rw-r--r--.
        try:
            mode = path.stat().st_mode & 0o777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # make the rename itself durable where the OS allows
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return path
