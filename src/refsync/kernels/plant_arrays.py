"""The plant as packed arrays for the curve-intensity kernels (:mod:`refsync.kernels.intensity`).

A kernel takes the plant as two arrays instead of one argument per coefficient:

``cases``: float64, shape (N, CASE_COLS), C-contiguous; row i is case i + 1, the columns
    are named by the constants below:

    =========  ======  ==============================================================
    CASE_A     a       1/s, closed-valve rate: dT/dt = -a T + b
    CASE_B     b       degrees C / s, closed-valve forcing
    CASE_K     k       1/s, open-valve rate k = a + c: dT/dt = -k T + g P + f
    CASE_G     g       degrees C / (s bar), open-valve pressure gain g = d
    CASE_F     f       degrees C / s, open-valve forcing f = b + e
    CASE_M     m       bar/s, the case's inflow to the manifold while its valve is open
    CASE_TL    T_l     degrees C, cut-out temperature (the valve closes there)
    CASE_TU    T_u     degrees C, cut-in temperature (the valve opens there)
    =========  ======  ==============================================================

``manifold``: float64, shape (MANIFOLD_COLS,): ``manifold[MANIFOLD_ALPHA]`` = alpha (1/s) and
    ``manifold[MANIFOLD_BETA]`` = beta (bar/s) of dP/dt = -alpha P + beta + sum_i m_i delta_i.

The constants are module globals, so numba compiles ``cases[i, CASE_K]`` as a constant
column index. The columns hold exactly the values of :meth:`refsync.model.Plant.as_arrays`
(k, g, f are computed there, once), so a kernel reading them does the same arithmetic as one
given the separate per-coefficient arrays.

The column indices 0..7 and the (alpha, beta) order are chosen to equal those planned for
the simulation kernels' plant tables (issue 10, item 5: a case table with a further column
for eps, and a stage table whose row s is (alpha(s), beta(s))), so that one table can serve
both: the intensity kernels read columns through these constants only and ignore further
ones (``tests/test_intensity_reference.py`` checks that), and a fixed-capacity plant's stage
row is a manifold array.
"""
import numpy as np

CASE_A = 0
CASE_B = 1
CASE_K = 2
CASE_G = 3
CASE_F = 4
CASE_M = 5
CASE_TL = 6
CASE_TU = 7
#: Names of the columns of the case table, in column order (keys of Plant.as_arrays()).
CASE_COLUMNS = ("a", "b", "k", "g", "f", "m", "T_l", "T_u")
CASE_COLS = len(CASE_COLUMNS)

MANIFOLD_ALPHA = 0
MANIFOLD_BETA = 1
MANIFOLD_COLS = 2


def case_table(plant) -> np.ndarray:
    """The per-case coefficient table (N, CASE_COLS) of a plant (see the module
    docstring); ``plant`` is a :class:`refsync.model.Plant` or anything with ``as_arrays()``."""
    arr = plant.as_arrays()
    table = np.empty((len(arr["a"]), CASE_COLS), dtype=np.float64)
    for col, name in enumerate(CASE_COLUMNS):
        table[:, col] = arr[name]
    return table


def manifold_array(plant) -> np.ndarray:
    """The manifold coefficients (alpha 1/s, beta bar/s) of a plant as a float64 array."""
    out = np.empty(MANIFOLD_COLS, dtype=np.float64)
    out[MANIFOLD_ALPHA] = float(plant.alpha)
    out[MANIFOLD_BETA] = float(plant.beta)
    return out
