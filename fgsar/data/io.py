"""File writing that never leaves a half-written file looking complete."""

from __future__ import annotations

import contextlib
import contextvars
import os
import tempfile
from pathlib import Path

from fgsar.errors import FgsarError

#: The open :func:`output_set`, if any: its list of (temporary, final) paths written so far.
_SET = contextvars.ContextVar("fgsar_output_set", default=None)


@contextlib.contextmanager
def output_set():
    """Outputs that stand or fall together: every :func:`atomic_path` write inside the block goes
    to its temporary file, and all are renamed into place only when the block ends without an
    error (a full disk at the second file leaves neither, not a first that looks complete)."""
    if _SET.get() is not None:  # nested: the outer set decides
        yield
        return
    done = []
    token = _SET.set(done)
    try:
        yield
    except BaseException:
        for tmp, _ in done:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise
    finally:
        _SET.reset(token)
    for tmp, path in done:
        os.replace(tmp, path)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it into place on success (at the end of
    the enclosing :func:`output_set`, when there is one).

    On any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise FgsarError(f"{path}: the folder {directory} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=directory)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        pending = _SET.get()
        if pending is None:
            os.replace(tmp, path)
        else:
            pending.append((tmp, path))
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
