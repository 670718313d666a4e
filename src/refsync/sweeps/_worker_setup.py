"""Preloaded by the worker processes of the local cluster a sweep starts (Dask's
``preload``): they ignore SIGINT, so a terminal's Ctrl-C, which reaches the whole process
group, stops only the process that runs the sweep; it closes the cluster, which stops them.
Without this each worker dies of its own KeyboardInterrupt and its nanny restarts it while
the cluster closes. They also take the ``refsync`` command's process settings (:mod:`refsync.process`)."""
import signal
import threading

from refsync.process import tune


def dask_setup(worker):  # noqa: ARG001 - Dask's preload hook
    tune()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
