"""Curve intensity: both estimators against an independent reference on the deterministic
synchronized orbit, their error bounds, and bad input.

The reference integrates the hybrid system with scipy's DOP853 (rtol 1e-12) and its own
event detection, samples it every H seconds and clips the polyline to the cells exactly
(chords split where they cross a cell edge). Its error per cell is of the order of the
linear-interpolation error at each crossing, about 1e-7 (degrees C, bar or s) at H = 0.001 s (4.6e-6 at H = 0.005 s: it falls as H^2).
"""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import refsync
from refsync.analysis.intensity import (curve_intensity, dense_trajectory, intensity_planes,
                                        parse_plane)
from refsync.errors import InputError

H = 0.001  # s, reference sampling step
BOUNDS = {"T_1": (-0.1, 5.1), "T_2": (-0.137, 5.117), "P": (0.0, 16.0)}
BINS = (13, 11)


def reference_run(plant, x0, t_end):
    """Dense (t, x) of the deterministic system from a diagonal start (identical cases switch
    together), by solve_ivp with events: closed until T_1 = T_u, open until T_1 = T_l."""
    arr = plant.as_arrays()
    N = plant.n_cases
    Tl, Tu = plant.cases[0].T_l, plant.cases[0].T_u

    def rhs(t, x, d):
        T, P = x[:N], x[N]
        dT = np.where(d > 0, -arr["k"] * T + arr["g"] * P + arr["f"], -arr["a"] * T + arr["b"])
        return np.append(dT, -plant.alpha * P + plant.beta + np.sum(arr["m"] * d))

    ts, xs = [], []
    t, x, d = 0.0, np.asarray(x0, float), np.zeros(N)
    while t < t_end - 1e-9:
        level = Tu if d[0] == 0 else Tl
        ev = lambda s, y, d=d, level=level: y[0] - level  # noqa: E731
        ev.terminal = True
        ev.direction = 1 if d[0] == 0 else -1
        # Skip the event at the start of the phase (the state sits on the level).
        sol = solve_ivp(rhs, (t, t_end), x, method="DOP853", rtol=1e-12, atol=1e-12,
                        events=ev, args=(d,), dense_output=True, first_step=1e-3)
        t1 = sol.t[-1]
        grid = np.arange(t, t1, H)
        ts.append(grid)
        xs.append(sol.sol(grid).T)
        t, x = t1, sol.y[:, -1]
        d = 1 - d
    ts.append([t_end])
    xs.append(x[None, :])
    return np.concatenate(ts), np.concatenate(xs)


def clip_polyline(t, X, Y, ex, ey):
    """Length and time per cell of the polyline through (X, Y) at times t, chords split at
    every cell edge; also the number of sojourns (entries) per cell."""
    nx, ny = len(ex) - 1, len(ey) - 1
    L = np.zeros((nx, ny))
    Tm = np.zeros((nx, ny))
    soj = np.zeros((nx, ny), dtype=int)
    ci = np.searchsorted(ex, X, side="right") - 1
    cj = np.searchsorted(ey, Y, side="right") - 1
    seg = np.hypot(np.diff(X), np.diff(Y))
    dt = np.diff(t)
    inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
    # A chord whose two ends lie in one cell (a rectangle, so convex) stays in it.
    same = (ci[:-1] == ci[1:]) & (cj[:-1] == cj[1:])
    k = np.nonzero(same & inside[:-1])[0]
    np.add.at(L, (ci[k], cj[k]), seg[k])
    np.add.at(Tm, (ci[k], cj[k]), dt[k])
    last = (ci[0], cj[0]) if inside[0] else None
    if last is not None:
        soj[last] += 1
    for k in np.nonzero(~same)[0]:
        x0, x1, y0, y1 = X[k], X[k + 1], Y[k], Y[k + 1]
        lam = [0.0, 1.0]
        for e, a0, a1 in [(ex, x0, x1), (ey, y0, y1)]:
            if a1 != a0:
                lo, hi = min(a0, a1), max(a0, a1)
                for edge in e[(e > lo) & (e < hi)]:
                    lam.append((edge - a0) / (a1 - a0))
        lam = np.sort(lam)
        for l0, l1 in zip(lam[:-1], lam[1:]):
            if l1 <= l0:
                continue
            lm = 0.5 * (l0 + l1)
            i = np.searchsorted(ex, x0 + lm * (x1 - x0), side="right") - 1
            j = np.searchsorted(ey, y0 + lm * (y1 - y0), side="right") - 1
            if 0 <= i < nx and 0 <= j < ny:
                L[i, j] += seg[k] * (l1 - l0)
                Tm[i, j] += dt[k] * (l1 - l0)
                if last != (i, j):
                    soj[i, j] += 1
                last = (i, j)
            else:
                last = None
    return L, Tm, soj


def _column(name, N):
    return N if name == "P" else int(name[2:]) - 1


@pytest.fixture(scope="module")
def orbit_case(paper):
    orbit = refsync.find_orbit(paper)
    x0 = [max(0.0, x) for x in orbit.cut_out_state]
    t_end = 2 * orbit.period_s
    run = refsync.simulate(paper, t_end, [x0], progress=False, sample_dt=0.05)
    t, x = reference_run(paper, x0, t_end)
    return paper, run, t, x


def _edges(axes, bins=BINS):
    return [np.linspace(*BOUNDS[a], n + 1) for a, n in zip(axes, bins)]


@pytest.mark.parametrize("axes", [("T_1", "P"), ("T_1", "T_2"), ("P", "T_2")])
def test_exact_estimator_matches_independent_reference(orbit_case, axes):
    """The exact estimator (projected arc length and time) agrees with the clipped reference
    polyline to 5e-7 per cell (the reference's own error is about 1e-7), and its quadrature
    error estimate is below 1e-7."""
    plant, run, t, x = orbit_case
    N = plant.n_cases
    ex, ey = _edges(axes)
    L, Tm, _ = clip_polyline(t, x[:, _column(axes[0], N)], x[:, _column(axes[1], N)], ex, ey)
    ds = intensity_planes(run, [axes], BINS, BOUNDS, quantities=("arclength", "time"))
    got_L = ds[f"exact_arclength_{axes[0]}_{axes[1]}"]
    got_T = ds[f"exact_time_{axes[0]}_{axes[1]}"]
    assert got_L.dims == axes
    assert np.count_nonzero(L) >= 8  # the orbit visits several cells
    np.testing.assert_allclose(got_L.values, L, rtol=0, atol=5e-7)
    np.testing.assert_allclose(got_T.values, Tm, rtol=0, atol=5e-7)
    assert got_L.attrs["error_bound"] < 1e-7
    assert got_L.attrs["generic_segments"] == 0
    assert got_T.attrs["outside"] == pytest.approx(0.0, abs=1e-9)
    assert got_T.values.sum() == pytest.approx(run.provenance["t_end"], rel=1e-12)


def test_exact_generic_path_matches_reference(paper):
    """A plant with k = a + c equal to alpha, where the exponential form of the open flow is
    singular, goes through the generic path (guarded closed forms); it agrees as well."""
    c0 = paper.cases[0]
    case = dataclasses.replace(c0, c=paper.alpha - c0.a)
    plant = paper.replace(cases=(case, case), name="k=alpha")
    x0 = [0.0, 0.0, 5.0]
    t_end = 700.0
    run = refsync.simulate(plant, t_end, [x0], progress=False)
    assert len(run.events) >= 4
    t, x = reference_run(plant, x0, t_end)
    axes = ("T_1", "P")
    bounds = {"T_1": BOUNDS["T_1"], "P": (0.0, float(x[:, 2].max()) * 1.05)}
    ex = np.linspace(*bounds["T_1"], BINS[0] + 1)
    ey = np.linspace(*bounds["P"], BINS[1] + 1)
    L, Tm, _ = clip_polyline(t, x[:, 0], x[:, 2], ex, ey)
    got = curve_intensity(run, axes, BINS, bounds)
    assert got.attrs["generic_segments"] >= 2
    np.testing.assert_allclose(got.values, L, rtol=0, atol=5e-7)
    got_t = curve_intensity(run, axes, BINS, bounds, quantity="time")
    np.testing.assert_allclose(got_t.values, Tm, rtol=0, atol=5e-7)


def test_sample_counts_within_their_bound_and_converge(orbit_case):
    """The paper's estimator (time): per cell |counts * dt - exact time| < dt * (sojourns in
    the cell), a bound that holds for every run, since each sojourn of length L holds
    L / dt +- 1 sample times. Arc length (dt times the speed at each sample): the error, of
    order dt times the speed per sojourn, shrinks linearly with dt (1.2 % at dt = 0.05 s,
    12 % at 0.5 s on this grid)."""
    plant, run, t, x = orbit_case
    axes = ("T_1", "P")
    ex, ey = _edges(axes)
    _, _, soj = clip_polyline(t, x[:, 0], x[:, 2], ex, ey)
    exact_t = curve_intensity(run, axes, BINS, BOUNDS, quantity="time")
    exact_l = curve_intensity(run, axes, BINS, BOUNDS)
    errs = []
    for dt, r in [(0.05, run), (0.5, refsync.simulate(plant, run.provenance["t_end"],
                                                      run.init, progress=False, sample_dt=0.5))]:
        s_t = curve_intensity(r, axes, BINS, BOUNDS, estimator="samples", quantity="time")
        assert s_t.attrs["sample_dt"] == dt
        assert np.all(np.abs(s_t.values - exact_t.values) <= dt * soj + 1e-9)
        s_l = curve_intensity(r, axes, BINS, BOUNDS, estimator="samples")
        errs.append(np.abs(s_l.values - exact_l.values).sum() / exact_l.values.sum())
    assert errs[0] < 0.02
    assert 0.05 < errs[0] / errs[1] < 0.2


def test_noisy_run_totals_interval_and_per_trajectory(paper):
    """With noise: over the default grid (band +- eps, pressure range) the time per trajectory
    sums to the interval; intervals are additive; the mean equals the per-trajectory mean."""
    run = refsync.simulate(paper, 2e4, [[0, 0, 15.23]], noise=refsync.NoiseSpec(0.1), n=3,
                           seed=4, progress=False)
    tm = curve_intensity(run, "T_1,T_2", 40, quantity="time")
    assert tm.attrs["outside"] == pytest.approx(0.0, abs=1e-9)
    assert tm.values.sum() == pytest.approx(2e4, rel=1e-12)
    assert tm.attrs["T_1_edges"][0] == pytest.approx(-0.1)
    assert tm.attrs["T_1_edges"][-1] == pytest.approx(5.1)
    a = curve_intensity(run, ("T_1", "P"), 30, interval=(0, 7e3))
    b = curve_intensity(run, ("T_1", "P"), 30, interval=(7e3, 2e4))
    whole = curve_intensity(run, ("T_1", "P"), 30)
    np.testing.assert_allclose(a.values + b.values, whole.values, rtol=1e-10, atol=1e-9)
    per = curve_intensity(run, ("T_1", "P"), 30, per_trajectory=True)
    assert per.dims == ("trajectory", "T_1", "P")
    np.testing.assert_allclose(per.mean("trajectory").values, whole.values, rtol=1e-12)
    # A grid smaller than the trajectory's range: what it misses is reported as outside.
    small = curve_intensity(run, ("T_1", "P"), 30, {"T_1": (1, 4), "P": (0, 10)},
                            quantity="time")
    assert small.values.sum() + small.attrs["outside"] == pytest.approx(2e4, rel=1e-12)
    assert small.attrs["units"] == "s" and whole.attrs["quantity"] == "arclength"
    assert whole["P"].attrs["units"] == "bar" and whole["T_1"].attrs["units"] == "degC"


def test_dense_trajectory_passes_through_events(paper):
    run = refsync.simulate(paper, 3000, [[0, 2.5, 0.068]], progress=False)
    t, x = dense_trajectory(run, 0, max_step=0.5)
    ev = run.events
    for _, row in ev.head(6).iterrows():
        k = np.searchsorted(t, row["t"])
        assert t[k] == pytest.approx(row["t"], abs=1e-9)
        assert x[k, 2] == pytest.approx(row["P"], abs=1e-9)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(bins=0), "bins"),
    (dict(bins=(10, 0)), "bins"),
    (dict(bins="x"), "bins"),
    (dict(axes=("T_1", "T_3")), "T_3"),
    (dict(axes=("T_1", "T_1")), "same axis"),
    (dict(axes="T_1"), "axes"),
    (dict(axes=("Q", "P")), "projection axis"),
    (dict(bounds={"T_1": (5, 0)}), "bounds[T_1]"),
    (dict(bounds={"T_1": (1, 1)}), "bounds[T_1]"),
    (dict(bounds={"X": (0, 1)}), "bounds"),
    (dict(interval=(0, 1e9)), "interval"),
    (dict(estimator="counts"), "estimator"),
    (dict(quantity="area"), "quantity"),
    (dict(estimator="samples"), "samples"),
])
def test_bad_input_is_one_line_input_error(paper, kwargs, needle):
    run = refsync.simulate(paper, 1000, [[0, 0, 15.23]], progress=False)
    with pytest.raises(InputError) as exc:
        curve_intensity(run, **kwargs)
    msg = str(exc.value)
    assert "\n" not in msg and needle in msg and "allowed" in msg


def test_parse_plane_accepts_strings_and_names_n_case_axes():
    assert parse_plane("T_1, P", 3) == ("T_1", "P")
    assert parse_plane(("T_3", "T_2"), 3) == ("T_3", "T_2")
    with pytest.raises(InputError, match="T_4"):
        parse_plane("T_4,P", 3)


def test_exact_grids_do_not_depend_on_the_threads(paper):
    """The exact estimator runs trajectories on the kernel threads: 1 and 2 threads give the
    same bits, per trajectory and in the mean."""
    import numba
    from refsync.simulation import set_threads
    run = refsync.simulate(paper, 2e4, [[0, 0, 15.23]], noise=refsync.NoiseSpec(0.1), n=5,
                           seed=8, progress=False)
    before = numba.get_num_threads()
    grids = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            set_threads(threads)
            grids.append((curve_intensity(run, ("T_1", "P"), 30, per_trajectory=True),
                          curve_intensity(run, ("T_1", "T_2"), 20)))
    finally:
        set_threads(before)
    for one, two in zip(*grids):
        assert np.array_equal(one.values, two.values)
        assert one.attrs["outside"] == two.attrs["outside"]
    assert grids[0][0].values.sum() > 0
