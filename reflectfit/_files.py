"""Small file helpers: outputs are written atomically, so a failed command never leaves a half-written file."""

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_path", "require_readable", "ensure_out_dir", "read_csv_rows"]


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success it replaces ``path`` in one step, on error it is
    removed and ``path`` is left as it was."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise InputError(f"{path}: directory '{directory}' does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=directory)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def require_readable(path, what="file"):
    """Raise a one-line :class:`InputError` unless ``path`` is a readable regular file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: {what} not found")
    if not p.is_file():
        raise InputError(f"{path}: {what} is not a regular file")
    if not os.access(p, os.R_OK):
        raise InputError(f"{path}: {what} is not readable")
    return p


def ensure_out_dir(path):
    """Create output directory ``path`` (and parents) or raise a one-line error."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{path}: cannot create output directory ({exc.strerror})") from None
    return p


def read_csv_rows(path, what):
    """The non-empty, non-comment (``#``) rows of a CSV file, or a one-line :class:`InputError` naming ``what``."""
    import csv

    require_readable(path, what)
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read {what} ({exc})") from None
    if not rows:
        raise InputError(f"{path}: empty {what}")
    return rows
