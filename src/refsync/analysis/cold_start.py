"""The first run of ``refsync reproduce`` on an empty numba cache: its kernels compiled in two
processes at once.

Why: numba compiles a kernel when it is first called, in the calling process, one after the
other; compilation holds the GIL (threads do not help), so on a machine with two cores one of
them idles while the Quickstart compiles. The simulation kernel
(:func:`refsync.kernels.small.run_one_small` with its callees, the noise's first draws) is
needed first and costs the most; the curve-intensity kernels
(:mod:`refsync.kernels.intensity`) come later and do not depend on it. So :func:`overlapped` forks a child process
that compiles the simulation kernels by a one-second simulation of the same kind
(:func:`compile_child`; numba writes them to its cache), while this process compiles the
small-N kernel's crossing fallbacks (:func:`compile_crossing_fallback`: numba loads a callee
another process has cached while it types the caller; the child first compiles the dense
evaluation of a trajectory, :data:`CHILD_LEAD`, so that they are there in time) and the exact
intensity kernel on a small synthetic run (:func:`compile_intensity`: the same functions, the
same argument types), and imports the plotting modules last (:func:`compile_here`). The
dense evaluation of a trajectory and the sample-counting intensity, needed only after the
first simulations, go to whichever process is free first (:data:`SHARED_UNITS`,
:class:`Claims`).
:meth:`ColdStart.wait` then waits for the child, and the first simulation here (the orbit's)
loads the kernels from the cache. The two processes compile a few small flow helpers both
(``kernels/flows.py``), with the same signatures: they write the same cache entries.

Only where it can pay and is safe (:mod:`refsync.forked`): Linux, no other thread running in
this process, numba's JIT not disabled, and the simulation kernel not in the cache yet;
otherwise nothing is forked and every kernel compiles when it is first called. Nor where no
second core is free (fewer than two cores, or the load average at their count or above: the
child would only compete). The environment variable ``REFSYNC_COLD_OVERLAP`` overrides the
load test: ``1`` forks whatever the load, ``0`` never (benchmarks/cold_start.py compares).
The results are the same either way: the same kernels run, only compiled elsewhere
(``tests/test_cold_start.py``). A child that fails or takes longer than ``WAIT_S`` seconds
costs nothing but its time: this process then compiles what is missing itself.
"""
from __future__ import annotations

import os

import numpy as np

from .. import forked
from ..kernels.ahead import cached

WAIT_S = forked.WAIT_S  # s; a child still compiling then is stopped (this process compiles)
ENV_SWITCH = "REFSYNC_COLD_OVERLAP"
ColdStart = forked.Child  # a forked compiler (or none: ``pid`` None)


def _idle_core() -> bool:
    """Whether a second core is usable and not saturated: at least 2 cores for this process
    and a 1-minute load average below their count. On a saturated machine the child mostly
    adds its own work (measured at load 3 to 4 on 2 cores: 2 to 4 CPU s more per cold
    Quickstart for at most 1.5 s less wall time). Not "at most cores - 1": the Quickstart runs
    right after ``pip install``, whose own work lifts the 1-minute average to about 1 for a
    while on an otherwise idle machine."""
    try:
        n = forked.cores()
        return n >= 2 and os.getloadavg()[0] < n
    except OSError:
        return False


def compile_simulation(plant, noise) -> None:
    """Compile the kernels a simulation of ``plant`` with ``noise`` runs (one trajectory on
    [0, 1] s from :func:`refsync.analysis.sync.spread_start`, sampled, on one thread): the
    kernel and argument types do not depend on the horizon, the start or the seed."""
    from ..simulation import simulate
    from .sync import spread_start
    simulate(plant, 1.0, [spread_start(plant)], noise=noise, n=1, seed=0, threads=1,
             sample_dt=0.5, progress=False)


def fork_compile(function, *args) -> ColdStart:
    """Fork a child that calls ``function(*args)`` (to compile kernels into numba's cache) and
    leaves; returns at once. No child (``ColdStart(None)``) where forking is not safe or no
    core is idle (see the module docstring; :mod:`refsync.forked`)."""
    return forked.fork_call(function, *args, switch_env=ENV_SWITCH, spare_core=_idle_core)


class Claims:
    """Units of compilation that the two processes share out as they come free: the first to
    claim a unit compiles it, the other leaves it (a flag per unit in memory shared across the
    fork, under a lock). Without claims (``None``) a process compiles every unit itself."""

    def __init__(self, names):
        import multiprocessing as mp
        self.names = list(names)
        self._lock = mp.Lock()
        self._taken = mp.RawArray("b", len(self.names))

    def take(self, name: str) -> bool:
        """Claim unit ``name``: True for the first caller (which then compiles it). Also True
        if the lock is not had within 5 s (a child killed while holding it): compiling a
        unit twice writes the same cache entries, only the time is lost."""
        i = self.names.index(name)
        if not self._lock.acquire(timeout=5.0):
            return True
        try:
            if self._taken[i]:
                return False
            self._taken[i] = 1
            return True
        finally:
            self._lock.release()


def _compile_dense(plant) -> None:
    from .intensity import dense_trajectory
    dense_trajectory(synthetic_run(plant), 0, (1.0, 2.0), max_step=0.5, plant=plant)


def _compile_samples_intensity(plant) -> None:
    compile_intensity(plant, estimators=("samples",))


# What either process may compile, needed only after the first simulations (the dense
# evaluation of a trajectory, the sample-counting intensity).
# The child starts with the first
# (CHILD_LEAD, below) and takes the rest after the simulation; this process takes them from
# the end after the intensity, so whichever is free first works on.
SHARED_UNITS = {"dense_kernel": _compile_dense, "samples_intensity": _compile_samples_intensity}
# What the child compiles before the simulation: the time this process needs to have the
# small-N kernel's crossing fallbacks in the cache before the child's compile reaches them
# (compile_crossing_fallback). Measured with numba's compile events in a cold run: with the
# simulation first, the child reached both 2.2 s after the fork, before this process had
# them, and compiled them itself; with the dense kernel first (1.7 s after the fork, numba's
# start-up included), it loaded both, and the two processes finished within 0.7 s.
CHILD_LEAD = ("dense_kernel",)


def compile_shared(plant, claims: Claims | None, reverse: bool = False, only=None) -> None:
    """Compile the :data:`SHARED_UNITS` (those named in ``only`` where given) that ``claims``
    leaves to this process (all where ``claims`` is None), in their order or the reverse."""
    names = [n for n in SHARED_UNITS if only is None or n in only]
    for name in (reversed(names) if reverse else names):
        if claims is None or claims.take(name):
            SHARED_UNITS[name](plant)


def compile_child(plant, noise, claims: Claims | None = None) -> None:
    """What the forked child compiles: the :data:`CHILD_LEAD` units, :func:`compile_simulation`,
    then the other shared units it claims (:func:`compile_shared`: the dense evaluation of a
    trajectory and the sample-counting intensity, which the main process needs only after
    its first simulations)."""
    compile_shared(plant, claims, only=CHILD_LEAD)
    compile_simulation(plant, noise)
    compile_shared(plant, claims)


def start_simulation_compile(plant, noise, claims: Claims | None = None) -> ColdStart:
    """:func:`fork_compile` of :func:`compile_child`, unless the simulation kernel is cached
    already."""
    from ..kernels.small import run_one_small
    if cached(run_one_small):
        return ColdStart(None)
    return fork_compile(compile_child, plant, noise, claims)


def compile_crossing_fallback() -> None:
    """Compile :func:`refsync.kernels.flows.open_cross` and
    :func:`refsync.kernels.small.halley_bracketed` (and their callees) with the signatures
    the small-N kernel calls them with (``halley_lazy``'s fallbacks: where the frozen-pressure
    bracket has no finite end, and the bracketed Halley iteration), unless they are cached.
    The simulation kernel calls them but does not inline them; numba loads a callee that
    another process has cached while it types the caller, so compiled here they leave the
    child's compile (measured for open_cross alone: 2.6 CPU s here, the child's 13.3 s down to
    9.9 s). ``tests/test_cold_start.py`` checks that the child then does not compile them
    again. The first two of what a first ``simulate`` compiles ahead
    (:mod:`refsync.kernels.ahead`)."""
    from ..kernels import ahead
    # Only the crossing's two fallbacks: the child's compile reaches the later callees (the
    # samples, the noise draw, the event record) about when this process could have them
    # (measured: each compiled in both processes, within 0.3 s of each other), so they
    # stay with the child and this process goes on to the intensity kernels.
    ahead.compile_callees("small", first=2)


def synthetic_run(plant):
    """A one-trajectory :class:`~refsync.results.simulation_result.SimulationResult` without
    events (valves closed from :func:`refsync.analysis.sync.spread_start`, 2 s, three samples),
    built with the simulation's own table and sample constructors, so that the intensity
    functions pass its arrays to the kernels with the types of a real run's."""
    from ..results.simulation_result import SimulationResult
    from ..simulation import _events_frame, _samples_dataset
    from .sync import spread_start
    N = plant.n_cases
    x0 = np.array([spread_start(plant)], dtype=np.float64)
    v0 = np.zeros((1, N), dtype=np.int8)
    k = 3  # at least 2: the T and P views of the samples are then non-contiguous, as in a run
    samples = _samples_dataset(np.repeat(x0[:, None, :], k, axis=1), np.zeros((1, k, N), np.int8),
                               0.0, 1.0, k)
    return SimulationResult(events=_events_frame([], N, True), samples=samples, init=x0,
                            init_valves=v0, final=x0.copy(), final_valves=v0.copy(),
                            n_jumps=np.zeros(1, dtype=np.int64),
                            provenance={"t0": 0.0, "t_end": 2.0, "sample_dt": 1.0,
                                        "epsilon": 0.0, "n": 1})


def compile_intensity(plant, planes=None, estimators=("exact", "samples")) -> None:
    """Compile the curve-intensity kernels of ``estimators`` that
    :func:`refsync.analysis.reproduction.reproduce_figure4` runs after its simulations (on
    :func:`synthetic_run`, through the same functions)."""
    from .intensity import DEFAULT_PLANES, intensity_planes
    run = synthetic_run(plant)
    for est in estimators:
        intensity_planes(run, planes or DEFAULT_PLANES, bins=2, estimators=(est,),
                         quantities=("arclength", "time"), interval=(0.0, 1.0), plant=plant)


def import_plotting() -> None:
    """Import matplotlib's pyplot with the Agg backend (about 0.5 s: the warm run does it too,
    so this process does it last, while the child may still be compiling)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401


def compile_here(plant, planes=None, claims: Claims | None = None) -> None:
    """What this process compiles while the child compiles the simulation:
    :func:`compile_crossing_fallback`, the exact curve intensity (:func:`compile_intensity`),
    the shared units the child has not claimed yet (:func:`compile_shared`, from the end),
    then :func:`import_plotting`."""
    compile_crossing_fallback()
    compile_intensity(plant, planes, estimators=("exact",))
    compile_shared(plant, claims, reverse=True)
    import_plotting()


def overlapped(plant, noise) -> ColdStart:
    """Start the child compiling the simulation kernels and compile the rest here (see the
    module docstring); call :meth:`ColdStart.wait` before the first simulation. Where no
    child is started, nothing is compiled ahead."""
    claims = Claims(SHARED_UNITS)
    child = start_simulation_compile(plant, noise, claims)
    if child.active:
        try:
            compile_here(plant, claims=claims)
        except BaseException:
            child.stop()
            raise
    return child
