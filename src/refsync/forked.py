"""Side work in a forked child process whose only product is files: numba's cache on a cold
start (:mod:`refsync.analysis.cold_start`), a share of a command's figures
(:func:`refsync.plots.io.save_figures`).

Why a fork: numba's compiler and matplotlib's rendering hold the GIL, so threads do not run
them side by side; a forked child starts with every module already imported and every
object already built (nothing to pickle), and gives nothing back but its files and its exit
status. The caller always has a way to do the work itself: a child that fails, is stopped or
never starts costs only its time.

Only where it is safe and can pay (:func:`fork_possible`): Linux (``fork``), not in a forked
child itself (one level: the two cores are taken), no other Python thread running in this
process (forking a threaded process can deadlock the child: it
inherits locks that other threads held), numba's JIT not disabled, and a free core (the
caller's test). An environment variable per use overrides the core test: ``1`` forks whatever
the load, ``0`` never.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

STOP_GRACE_S = 2.0  # s between SIGTERM and SIGKILL when a child is stopped
_in_child = False  # set in a forked child: it forks no children of its own
WAIT_S = 600.0  # s; a child still working then is stopped (the caller does its work itself)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
            else (os.cpu_count() or 1)
    except OSError:
        return 1


def spare_core_now() -> bool:
    """Whether a second core is free at this instant: at least 2 cores and fewer runnable
    tasks on the machine than cores (``/proc/loadavg``'s fourth field, this process's running
    thread included). An instantaneous count rather than the load average: a command that
    has just kept both cores busy itself lifts its own 1-minute average."""
    n = cores()
    if n < 2:
        return False
    try:
        with open("/proc/loadavg") as f:
            running = int(f.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return False
    return running < n


# Every switch of a forked side job (read by :func:`check_switches` at the command's start).
SWITCHES = ("REFSYNC_COLD_OVERLAP", "REFSYNC_PLOT_FORK", "REFSYNC_COMPILE_AHEAD")


def switch_value(switch_env: str) -> str:
    """``os.environ[switch_env]``: ``""`` (unset: where a core is free), ``"0"`` or ``"1"``;
    anything else is an InputError naming the variable."""
    switch = os.environ.get(switch_env, "").strip()
    if switch not in ("", "0", "1"):
        from . import validation
        validation.fail(f"environment variable {switch_env}", switch,
                        "0 (never fork), 1 (fork whatever the load) or unset (fork where a "
                        "core is free)")
    return switch


def check_switches() -> None:
    """Check every switch in :data:`SWITCHES` (the ``refsync`` command does, before any
    work, so that a wrong value fails at once rather than after the computation)."""
    for name in SWITCHES:
        switch_value(name)


def fork_possible(switch_env: str, spare_core=spare_core_now) -> bool:
    """Whether to fork now (see the module docstring): ``os.environ[switch_env]`` ``"0"``
    never, ``"1"`` whatever the load, unset where ``spare_core()`` says so (another value:
    InputError)."""
    switch = switch_value(switch_env)
    return (not _in_child and sys.platform.startswith("linux") and hasattr(os, "fork")
            and threading.active_count() == 1 and switch != "0"
            and os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
            and (switch == "1" or spare_core()))


class Child:
    """A forked child doing side work (or none: ``pid`` None)."""

    def __init__(self, pid: int | None):
        self.pid = pid
        self.status = None  # the child's wait status once reaped

    @property
    def active(self) -> bool:
        return self.pid is not None

    @property
    def succeeded(self) -> bool:
        """The child ran to its end (exit status 0)."""
        return self.status is not None and os.WIFEXITED(self.status) \
            and os.WEXITSTATUS(self.status) == 0

    def wait(self, timeout: float = WAIT_S) -> None:
        """Wait for the child (at most ``timeout`` s, then stop it)."""
        if self.pid is None or self.status is not None:
            return
        deadline = time.monotonic() + timeout
        while True:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.status = status
                return
            if time.monotonic() > deadline:
                self.stop()
                return
            time.sleep(0.02)

    def stop(self) -> None:
        """Stop the child if it still runs (SIGTERM, which lets it remove a file it is
        writing; SIGKILL after STOP_GRACE_S), and reap it."""
        if self.pid is None or self.status is not None:
            return
        for sig, grace in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, None)):
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass
            if grace is None:
                _, self.status = os.waitpid(self.pid, 0)
                return
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
                if pid:
                    self.status = status
                    return
                time.sleep(0.02)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()  # after an error here, the child's work is not waited for
        return False


def _terminated(signum, frame):
    raise SystemExit(1)  # unwinds the child's atomic writes (their temporary files go)


def fork_call(function, *args, switch_env: str, spare_core=spare_core_now) -> Child:
    """Fork a child that calls ``function(*args)`` and leaves (exit status 0 if it returned,
    1 if it raised), saying nothing and running none of this process's exit handlers; returns
    at once. No child (``Child(None)``) where :func:`fork_possible` says no."""
    if not fork_possible(switch_env, spare_core):
        return Child(None)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:
        return Child(pid)
    global _in_child
    _in_child = True
    code = 1
    try:
        signal.signal(signal.SIGTERM, _terminated)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        function(*args)
        code = 0
    finally:
        os._exit(code)
