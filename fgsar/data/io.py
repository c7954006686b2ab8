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


def available_cores():
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


#: The jobs of the running :func:`parallel_outputs` (forked workers inherit them: nothing pickled).
_JOBS = None


def _worker_signals():
    """A forked worker's signals: SIGTERM ends it (not the command line's KeyboardInterrupt, which
    it inherited), Ctrl-C is the parent's to handle."""
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_job(i):
    """Job ``i`` of ``_JOBS`` in a forked worker, its :func:`atomic_path` writes collected:
    ``("ok", result, [(temporary, final), ...])`` or ``("error", exception)``, its files removed."""
    import pickle

    fn, args = _JOBS[i]
    files = []
    token = _SET.set(files)
    try:
        return "ok", fn(*args), files
    except BaseException as err:  # noqa: BLE001  (carried to the parent, which raises it)
        for tmp, _ in files:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        try:
            pickle.dumps(err)
        except Exception:  # noqa: BLE001
            err = RuntimeError(f"{type(err).__name__}: {err}")
        return "error", err
    finally:
        _SET.reset(token)


def parallel_outputs(jobs, workers=None):
    """Run ``jobs`` (``(function, args)``, each writing its files through :func:`atomic_path`) on
    ``workers`` forked processes (None: :func:`available_cores`); their results in order.

    The files are renamed into place as if written here: at the end of the enclosing
    :func:`output_set` (all or none), or, without one, when the jobs are done. A job's error is
    raised here after every job has ended (its own files removed). With one worker, one job, or
    no ``fork`` start method, the jobs run here one by one.
    """
    import multiprocessing as mp

    global _JOBS
    workers = min(available_cores() if workers is None else int(workers), len(jobs))
    if workers <= 1 or "fork" not in mp.get_all_start_methods():
        return [fn(*args) for fn, args in jobs]
    _JOBS = jobs
    pool = mp.get_context("fork").Pool(workers, initializer=_worker_signals)
    try:
        done = pool.map(_run_job, range(len(jobs)), chunksize=1)
        pool.close()  # the workers end on their own (a terminated worker would print a traceback)
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
        _JOBS = None
    pending = _SET.get()
    results, error = [], None
    for status, *rest in done:
        if status == "ok":
            result, files = rest
            if pending is None:
                for tmp, path in files:
                    os.replace(tmp, path)
            else:
                pending.extend(files)
            results.append(result)
        elif error is None:
            error = rest[0]
    if error is not None:
        raise error
    return results
