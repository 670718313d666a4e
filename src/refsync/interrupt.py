"""Ctrl-C for long runs: always honoured, and reported in one line.

:func:`install` (called by the ``refsync`` command) makes SIGINT raise ``KeyboardInterrupt``
even where the process inherited it ignored (a shell starts background jobs that way), and
records that it came, so a loop that a library let swallow the ``KeyboardInterrupt`` still
sees it through :func:`requested`. :class:`Interrupted` carries the one line the command
prints. :func:`sigint_deferred` holds a SIGINT back until a step that must not be cut in the
middle is done.
"""
from __future__ import annotations

import contextlib
import signal
import threading

_requested = threading.Event()


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C; ``str()`` is the line to print (without the ``refsync:``)."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


def _on_sigint(signum, frame):
    _requested.set()
    raise KeyboardInterrupt


def install() -> None:
    """SIGINT raises KeyboardInterrupt and is recorded (main thread only; else a no-op)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)
        _requested.clear()


def requested() -> bool:
    """True once a SIGINT has come since :func:`install`."""
    return _requested.is_set()


@contextlib.contextmanager
def sigint_deferred(raise_after: bool = False):
    """Run a step that Ctrl-C must not cut in the middle (starting a Dask cluster, which
    leaves a half-built cluster and atexit errors behind; a clean-up): meanwhile SIGINT is
    only recorded. With ``raise_after`` a SIGINT that came meanwhile raises KeyboardInterrupt
    as soon as the step is done (so it is honoured, seconds late); without, it is dropped
    (for a clean-up of a run that is already stopping)."""
    if not hasattr(signal, "pthread_sigmask") or \
            threading.current_thread() is not threading.main_thread():
        yield
        return
    came = threading.Event()

    def record(signum, frame):
        came.set()
        _requested.set()
    old_handler = signal.signal(signal.SIGINT, record)
    try:
        yield
    except Exception:
        # The step failed because of the Ctrl-C (Dask's worker processes got it too, and
        # "Nanny failed to start"): report the Ctrl-C, not the failure.
        if raise_after and came.is_set():
            raise KeyboardInterrupt from None
        raise
    finally:
        signal.signal(signal.SIGINT, old_handler)
    if raise_after and came.is_set():
        raise KeyboardInterrupt
