"""Exception types. Every message is one line that names the bad value, the allowed range
and where the value came from (a CLI flag, a config key or an API argument)."""


class RefsyncError(Exception):
    """Base class of refsync's own errors."""


class InputError(RefsyncError, ValueError):
    """Bad input: a flag, config key or API argument out of its allowed range.

    The CLI turns it into a one-line message and exit code 2.
    """


class ZenoError(RefsyncError, RuntimeError):
    """The simulation met infinitely many switchings in finite time (a Zeno execution)."""


class SimulationError(RefsyncError, RuntimeError):
    """A failure at run time (exit code 1 in the CLI)."""
