"""Compiled kernels (numba) on plain arrays: closed-form flows, crossings, the integrated
hazard of the noise clocks, the ensemble simulation loop, the curve intensity, and a
counter-free per-trajectory random stream.

Developer note
--------------
Every numba-compiled function of refsync lives in this package; the layers above
(``refsync.simulation``, ``refsync.analysis``, ...) check the input, pack it into arrays, call a
kernel and wrap its output arrays in result objects. Modules:

``flows``
    Closed-form flows of a mode (pressure, closed/open temperature, rate) and exact level
    crossings; scalar arguments, shared by all kernels.
``ensemble``
    The dense simulation kernel (exact and sampled methods, switching noise, every clock).
``queue``, ``heap``
    The event-queue simulation kernel (cost per event independent of N) and its binary heaps;
    ``queue.run_one_queue_distance_norack`` is the same kernel compiled without the time
    clock and the rack, for a quicker first compile where a run cannot reach them.
``queue_arc``
    The event-queue kernel of the ``arclength`` clock (every valve thinned against a global
    speed bound, the speed at a candidate in O(1) from per-group sums), for plants whose
    cases share their rates a, k and g (``queue_arc.eligible``).
``small``
    The small-N simulation kernel (a scan over the cases at every event; N <= 6, distance
    clock, no rack, no remedy), the fastest at N = 2.
``small_clock``
    The small-N kernel of the ``time`` and ``arclength`` clocks (thinning of the hazard).
``threads``
    Trajectories on several cores: the per-trajectory ``nogil`` kernels called from Python
    threads (no ``prange`` wrappers: they cost as much cold compilation as the kernel).
``rng``
    xoshiro256** streams, one uint64[4] state per trajectory.
``hazard``
    The integrated hazard of the ``time`` and ``arclength`` clocks on a window of a mode
    (closed form, or product integration on Chebyshev pieces) and its inverse.
``intensity``
    The curve-intensity estimators E[Z(A_i, I)] (exact crossings and quadrature per cell, the
    paper's sample counting, dense evaluation of a trajectory) of
    :mod:`refsync.analysis.intensity`.
``layout``
    The packed arrays the simulation and curve-intensity kernels take (case table, stage table, controller and
    remedy parameters, per-trajectory state block, event buffers) and their column constants.
``rack``
    Closed forms of a mode with the compressor rack (alpha(0) = 0 limits) and the
    neutral-zone controller's next stage change.
``summaries``
    Streaming reducers that fold the event buffers into fixed-size per-trajectory summaries
    (valve time integrals, episode peaks, dwell runs) as the simulation runs.
``callee``
    ``@callee``: numba's njit for helpers only compiled code calls (no CPython wrapper), and
    ``hold(...)``, which keeps numba's reference counting out of a branching helper's
    callers' loops.
``cache_load``
    Functions loaded from numba's on-disk cache without numba's refresh of its lowering
    registries (0.43 s of every command's start; the first compilation refreshes them).
``refcounts``
    A developer's check (no compiled code): the reference counting numba left in a compiled
    function's IR (``tests/test_refcounts.py``, ``benchmarks/refcounts.py``).

Conventions for packed arrays
-----------------------------
* The plant is passed as a per-case table ``cases`` float64 [N, CASE_COLS] (row i = case
  i + 1; columns CASE_A, CASE_B, CASE_K, CASE_G, CASE_F, CASE_M, CASE_TL, CASE_TU holding a, b,
  k = a + c, g = d, f = b + e, m, T_l, T_u) and a manifold array float64 [2]
  (MANIFOLD_ALPHA, MANIFOLD_BETA) = (alpha, beta), plus CASE_EPS (eps) for the simulation
  kernels; see :mod:`refsync.kernels.layout`,
  whose ``case_table(plant)`` and ``manifold_array(plant)`` build them. Kernels index columns
  only through the named constants (module globals, compiled in as constants), never by bare
  numbers, so a column can be added without touching them.
* Arrays are C-contiguous float64 (states, times, coefficients), int8 (valves), int64
  (indices, counts); units are those of the model: s, degrees C, bar.
* A coordinate index c is 0..N-1 for T_{c+1} and N for P; case indices inside kernels are
  0-based (1-based in event tables).
* Outputs are written into arrays the caller allocates (grids, buffers, counters); a kernel
  allocates only small per-trajectory scratch.
* The simulation kernels (``ensemble``, ``queue``) take the whole case table (with
  CASE_EPS), the stage table and the controller; the intensity kernels read the case columns
  before CASE_EPS and one stage row (MANIFOLD_ALPHA, MANIFOLD_BETA).

Compilation options (cold start: ``benchmarks/cold_start.py``, docs/performance.md)
-----------------------------------------------------------------------------------
* Every function is compiled with ``no_cfunc_wrapper=True``: numba otherwise builds a
  C-callable wrapper around each one, used only where a function is passed as a first-class
  value (nowhere here); it cost 2.6 s of the distance kernel's 20.6 s cold compile.
* Helpers called per event are ``forceinline=True`` (LLVM's ``alwaysinline``), never numba's
  ``inline="always"``, which copies, types and lowers the callee's IR anew at every call site
  (10 s more cold compile for the distance kernel, 42 s for the time-clock one, same speed).
* Helpers that only compiled code calls skip the CPython wrapper: ``kernels.callee``'s
  ``@callee`` (a call from Python runs a twin compiled with the wrapper, never cached; numba
  would crash), the intensity kernels' ``helper``. The wrapper was most of a small helper's
  cold compile: 36.5 against 18.6 ms for a two-float function, 369 against 217 ms for one
  taking twelve 2-d arrays (one process, CPU time, numba 0.68). The kernels' entry points
  (called from Python threads) keep it.
* Allocations: each ``np.empty``/``np.zeros``/``np.full`` signature (shape type, dtype) is a
  compile of its own (about 0.05 CPU s, and numba's allocation code 0.2 s more per
  process): ``run_one_small`` and ``intensity.exact_intensity_kernel`` take their work
  arrays from the caller (``small_work``, ``intensity_work``).
* One set of argument types per callee: numba compiles a callee once per distinct argument
  types, and a constant is a type of its own (``Literal[int](0)``), also where a variable
  starts as a constant and becomes an int64 later (type inference types the calls with
  both). Such variables start as ``np.int64(...)``, and constants go to callees as
  variables (``hazard_represent``'s point counts, the heap sizes of ``queue``, the loop's
  "no case" in ``small_clock``; a rack event's direction as int8, a valve's type). Cold
  compile, CPU s, one process, alternated: the time-clock kernel 52.2 to 41.5, the event
  queue (distance clock, physical preset with 8 cases) 21.7 and 22.1 to 18.7 and 19.3; the
  events bit for bit the same. ``python benchmarks/cold_start.py --signatures`` lists the
  functions compiled more than once.
"""

import hashlib as _hashlib
import os as _os
from pathlib import Path as _Path


def _numba_cache_dir(folder=None) -> str:
    """Where numba caches the compiled kernels: a folder named after a hash of every source
    file of this package, ``$XDG_CACHE_HOME/refsync/numba-<hash>`` (``~/.cache`` without it;
    :mod:`refsync.cache`).

    Why: numba's ``cache=True`` checks only the compiled function's own source file, so a
    change in a callee defined in another file (``flows.py``, ``hazard.py``, ...) would
    silently reuse stale machine code. Any change to any kernel file here gives a new folder.
    A ``NUMBA_CACHE_DIR`` set by the user is kept as it is. ``folder``: the package folder
    to hash (default this one; tests hash a copy)."""
    digest = _hashlib.sha256()
    for path in sorted(_Path(folder or _Path(__file__).parent).glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    from ..cache import cache_root
    return _os.path.join(cache_root(), f"numba-{digest.hexdigest()[:16]}")


# numba without the modules its import loads for nothing here (refsync.kernels.cache_load)
from .cache_load import import_numba as _import_numba  # noqa: E402

_SET_CACHE_DIR = not _os.environ.get("NUMBA_CACHE_DIR")
if _SET_CACHE_DIR:
    # Through the environment (not numba.config alone): numba's compiler re-reads NUMBA_*
    # variables, and worker processes inherit them.
    _os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
_import_numba()
if _SET_CACHE_DIR:  # (where numba was imported before refsync)
    import numba.core.config as _numba_config
    _numba_config.reload_config()


# Cache loads without numba's registry refresh (0.43 s of every command's start): see
# refsync.kernels.cache_load. Before any kernel module can load a function.
from .cache_load import install as _install_cache_load  # noqa: E402

_install_cache_load()
