"""The dither and lockout remedies (issue 11) in the kernels and the solve_ivp reference:
each mechanism checked directly on the event record, the two kernels against each other, the
kernels against the reference, validation, and no remedy (or level 0) as today."""
import numpy as np
import pytest
from scipy import stats

import refsync
import refsync.simulation as S
from refsync import Remedy
from refsync.errors import InputError
from refsync.noise.thickening import NoiseSpec
from refsync.reference.ivp import simulate_ivp

PAPER_INIT = [0.0, 2.5, 0.068]
STORE_SYNC = [2.5] * 8 + [0.8]          # every case alike: all reach T_u at one instant
STORE_SPREAD = list(np.linspace(0.3, 4.7, 8)) + [0.8]


def run(plant, t_end, init, kernel="auto", **kw):
    old = S.KERNEL
    S.KERNEL = kernel
    try:
        res = S.simulate(plant, t_end, init, threads=1, progress=False, **kw)
        return res, S.LAST_KERNEL_STATS["kernel"]
    finally:
        S.KERNEL = old


def valve_rows(ev):
    return ev[ev["case"] >= 1]


def band_offsets(ev, plant):
    """Per case: T at each cut-in minus T_u and T at each cut-out minus T_l (no noise), one
    trajectory; valves start closed, so the k-th cut-in and the k-th cut-out share a cycle."""
    ins, outs = [], []
    for i, c in enumerate(plant.cases):
        e = ev[ev["case"] == i + 1]
        ins.append(e.loc[e["valve"] == 1, f"T_{i + 1}"].to_numpy() - c.T_u)
        outs.append(e.loc[e["valve"] == 0, f"T_{i + 1}"].to_numpy() - c.T_l)
    return ins, outs


# --- validation and the untreated plant -----------------------------------------------------

@pytest.mark.parametrize("remedy, match", [
    (Remedy("stagger", 0.1), r"argument remedy kind: 'stagger' is unknown; allowed: one of dither, lockout"),
    (Remedy("dither", -0.1), r"argument remedy level: -0.1 .*allowed"),
    (Remedy("dither", 2.5), r"argument remedy level: 2.5 is too large; allowed: \[0, 2.5\) degrees C"),
    (Remedy("lockout", -1.0), r"argument remedy level: -1.0"),
    (Remedy("lockout", 10.0, 0.0), r"argument remedy max_overshoot: 0.0"),
])
def test_bad_remedies_are_refused_in_one_line(remedy, match):
    with pytest.raises(InputError, match=match) as err:
        refsync.simulate(refsync.preset("paper"), 100.0, PAPER_INIT, remedy=remedy)
    assert "\n" not in str(err.value)


def test_dither_with_noise_needs_level_plus_eps_below_half_band():
    with pytest.raises(InputError, match=r"\[0, 2.1\) degrees C for dither"):
        refsync.simulate(refsync.preset("paper"), 100.0, PAPER_INIT,
                         noise=NoiseSpec(epsilon=0.4), remedy=Remedy("dither", 2.2))
    with pytest.raises(InputError, match="method: 'sampled'.*exact"):
        refsync.simulate(refsync.preset("paper"), 100.0, PAPER_INIT,
                         noise=NoiseSpec(epsilon=0.1, method="sampled", clock="time", dt=1.0),
                         remedy=Remedy("dither", 0.2))


@pytest.mark.parametrize("kind", ["dither", "lockout"])
def test_level_zero_is_the_untreated_plant(kind):
    plant = refsync.preset("paper")
    base, _ = run(plant, 2e4, PAPER_INIT, kernel="queue")  # the remedies' kernel ("auto":
    same, _ = run(plant, 2e4, PAPER_INIT, remedy=Remedy(kind, 0.0))  # kernels/small.py)
    np.testing.assert_array_equal(base.events["t"], same.events["t"])
    np.testing.assert_array_equal(base.events["case"], same.events["case"])
    assert same.provenance["remedy"] == {"kind": kind, "level": 0.0, "max_overshoot": 1.0}
    assert "remedy" not in base.provenance


# --- dither ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dithered():
    plant = refsync.preset("paper")
    res, kernel = run(plant, 2e5, PAPER_INIT, n=4, seed=5, remedy=Remedy("dither", 0.4))
    return plant, res, kernel


def test_dither_offsets_are_uniform_and_held_per_cycle(dithered):
    plant, res, kernel = dithered
    assert kernel == "queue"
    level = 0.4
    all_ins = []
    for r in range(4):
        ins, outs = band_offsets(res.events[res.events["trajectory"] == r], plant)
        for i in range(plant.n_cases):
            n = min(len(ins[i]), len(outs[i]))
            assert n > 100
            # The cut-in and the cut-out of one cycle share the offset.
            np.testing.assert_allclose(ins[i][:n], outs[i][:n], rtol=0, atol=1e-9)
            # A fresh draw each cycle: consecutive offsets differ.
            assert np.all(np.diff(ins[i]) != 0.0)
            all_ins.append(ins[i])
    offsets = np.concatenate(all_ins)
    assert np.all(np.abs(offsets) <= level + 1e-9)
    # KS test against U[-level, level] at alpha = 1e-3 (false-failure rate 1e-3; seed fixed).
    p = stats.kstest(offsets, stats.uniform(loc=-level, scale=2 * level).cdf).pvalue
    assert p > 1e-3


def test_dither_dense_and_queue_agree_with_noise_and_on_the_store():
    for plant, init, noise in [(refsync.preset("paper"), PAPER_INIT, NoiseSpec(epsilon=0.2)),
                               (refsync.preset("store"), STORE_SPREAD, None)]:
        kw = dict(n=2, seed=11, noise=noise, remedy=Remedy("dither", 0.3))
        q, kq = run(plant, 2e4, init, **kw)
        d, kd = run(plant, 2e4, init, kernel="dense", **kw)
        assert (kq, kd) == ("queue", "dense")
        assert len(q.events) == len(d.events) > 50
        for col in ("trajectory", "j", "case", "valve"):
            np.testing.assert_array_equal(q.events[col], d.events[col])
        np.testing.assert_allclose(q.events["t"], d.events["t"], rtol=1e-12, atol=1e-8)


@pytest.mark.parametrize("name, init, t_end", [("paper", PAPER_INIT, 4000.0),
                                                ("store", STORE_SPREAD, 1500.0)])
def test_dither_kernel_against_reference_with_the_kernels_offsets(name, init, t_end):
    plant = refsync.preset(name)
    res, _ = run(plant, t_end, init, seed=2, remedy=Remedy("dither", 0.5))
    ev = res.events
    ins, _ = band_offsets(ev, plant)
    # The reference takes the offsets the kernel drew (seen at the cut-ins), then one that is
    # never reached (the kernel's next cycle ends after t_end).
    feed = [list(o) + [50.0] for o in ins]
    ref = simulate_ivp(plant, t_end, init, remedy=Remedy("dither", 0.5), band_offsets=feed)
    assert len(ref) == len(ev) > 10
    for col in ("case", "valve", "j"):
        np.testing.assert_array_equal(ref[col].to_numpy(), ev[col].to_numpy())
    np.testing.assert_allclose(ref["t"], ev["t"], rtol=0, atol=1e-6)


# --- lockout --------------------------------------------------------------------------------

def check_lockout(ev, plant, level, over, eps=0.0):
    """Openings are level seconds apart unless the later one is forced at T_u + over; a
    deferred opening happens at its free time or at the overshoot. Returns the counts of
    (deferred by the timer, forced by the overshoot). With noise (eps) a cut-in lies within eps
    of T_u."""
    deferred = forced = 0
    for _, e in ev.groupby("trajectory"):
        op = valve_rows(e)
        op = op[op["valve"] == 1]
        t = op["t"].to_numpy()
        cases = op["case"].to_numpy()
        T = np.array([row[f"T_{c}"] for c, (_, row) in zip(cases, op.iterrows())])
        Tu = np.array([plant.cases[c - 1].T_u for c in cases])
        is_forced = np.abs(T - (Tu + over)) <= 1e-9
        gaps = np.diff(t)
        close = gaps < level - 1e-9
        assert np.all(is_forced[1:][close]), "two openings within the lockout, not forced"
        # Every opening is at the cut-in, at a free time (level after the previous opening
        # of another case) or forced.
        for p in range(1, len(t)):
            at_cut_in = abs(T[p] - Tu[p]) <= eps + 1e-9
            prev_other = t[:p][cases[:p] != cases[p]]
            at_free = len(prev_other) and abs(t[p] - (prev_other.max() + level)) <= 1e-6
            assert at_cut_in or at_free or is_forced[p]
            deferred += bool(at_free and not at_cut_in)
        forced += int(is_forced.sum())
    return deferred, forced


@pytest.mark.parametrize("noise", [None, NoiseSpec(epsilon=0.2)])
def test_lockout_store_spaces_openings_or_forces_them_in_both_kernels(noise):
    plant = refsync.preset("store")
    kw = dict(n=2, seed=1, noise=noise, remedy=Remedy("lockout", 60.0))
    q, kq = run(plant, 2e4, STORE_SYNC, **kw)
    d, kd = run(plant, 2e4, STORE_SYNC, kernel="dense", **kw)
    assert (kq, kd) == ("queue", "dense")
    assert len(q.events) == len(d.events)
    for col in ("trajectory", "j", "case", "valve"):
        np.testing.assert_array_equal(q.events[col], d.events[col])
    np.testing.assert_allclose(q.events["t"], d.events["t"], rtol=1e-12, atol=1e-8)
    for res in (q, d):
        deferred, forced = check_lockout(res.events, plant, 60.0, 1.0,
                                         eps=0.0 if noise is None else 0.2)
        assert deferred > 20 and forced > 0  # both branches of the rule were exercised


def test_lockout_deferred_valves_free_at_once_open_one_at_a_time():
    plant = refsync.preset("paper", n_cases=3)
    level = 10.0
    for kernel in ("auto", "dense"):
        res, _ = run(plant, 400.0, [2.5, 2.5, 2.5, 0.068], kernel=kernel,
                     remedy=Remedy("lockout", level, 5.0))
        check_chain(res, plant, level)


def check_chain(res, plant, level):
    op = res.events[res.events["valve"] == 1]
    first = op.iloc[:3]
    # All three reach T_u together: case 1 opens, then 2 and 3, each level seconds later.
    np.testing.assert_array_equal(first["case"], [1, 2, 3])
    np.testing.assert_allclose(np.diff(first["t"]), [level, level], rtol=0, atol=1e-9)
    assert first["T_1"].iloc[0] == pytest.approx(plant.cases[0].T_u, abs=1e-9)
    assert first["T_3"].iloc[2] > plant.cases[2].T_u + 1e-3  # it waited above its cut-in


@pytest.mark.parametrize("name, init, t_end, level", [
    ("paper", [2.5, 2.45, 0.068], 4000.0, 60.0),
    ("paper", [2.5, 2.45, 0.068], 3000.0, 200.0),  # the overshoot limit forces openings
    ("store", STORE_SYNC, 1500.0, 60.0),
])
def test_lockout_kernel_against_reference(name, init, t_end, level):
    plant = refsync.preset(name)
    rem = Remedy("lockout", level)
    res, _ = run(plant, t_end, init, remedy=rem)
    ev = res.events
    ref = simulate_ivp(plant, t_end, init, remedy=rem)
    assert len(ref) == len(ev) > 10
    for col in ("case", "valve", "j"):
        np.testing.assert_array_equal(ref[col].to_numpy(), ev[col].to_numpy())
    np.testing.assert_allclose(ref["t"], ev["t"], rtol=0, atol=1e-6)
    deferred, forced = check_lockout(ev, plant, level, 1.0)
    assert deferred + forced > 0


@pytest.mark.parametrize("kernel", ["auto", "dense"])
def test_lockout_with_noise_and_chunked_runs_resume(kernel):
    plant = refsync.preset("store")
    kw = dict(n=2, seed=4, noise=NoiseSpec(epsilon=0.2), remedy=Remedy("lockout", 45.0))
    a, _ = run(plant, 1e4, STORE_SYNC, kernel=kernel, **kw)
    old = S.EVENTS_PER_CALL
    S.EVENTS_PER_CALL = 64  # flushes the buffers often: the waiting state must survive
    try:
        b, _ = run(plant, 1e4, STORE_SYNC, kernel=kernel, **kw)
    finally:
        S.EVENTS_PER_CALL = old
    # (a resumed call re-sums the open valves' pressure steps: rounding differs, not events)
    for col in ("trajectory", "j", "case", "valve"):
        np.testing.assert_array_equal(a.events[col], b.events[col])
    np.testing.assert_allclose(a.events["t"], b.events["t"], rtol=0, atol=1e-8)
    deferred, forced = check_lockout(a.events, plant, 45.0, 1.0, eps=0.2)
    assert deferred > 0


@pytest.mark.parametrize("clock", ["time", "distance"])
def test_dither_with_noise_switches_near_the_shifted_band(clock):
    """With switching noise the cut-in lies within eps of the cycle's shifted T_u: the cut-in
    and the following cut-out of a cycle are both within level + eps of the band, and their
    offsets (T - T_u, T - T_l) differ by at most 2 eps (the same shift, two noise draws)."""
    plant = refsync.preset("paper")
    level, eps = 0.5, 0.05
    res, kernel = run(plant, 2e4, PAPER_INIT, n=2, seed=8,
                      noise=NoiseSpec(epsilon=eps, clock=clock), remedy=Remedy("dither", level))
    assert kernel == ("dense" if clock == "time" else "queue")
    for r in range(2):
        ins, outs = band_offsets(res.events[res.events["trajectory"] == r], plant)
        for i in range(2):
            n = min(len(ins[i]), len(outs[i]))
            assert n > 20
            assert np.all(np.abs(ins[i]) <= level + eps + 1e-9)
            assert np.all(np.abs(outs[i]) <= level + eps + 1e-9)
            assert np.all(np.abs(ins[i][:n] - outs[i][:n]) <= 2 * eps + 1e-9)
            assert np.std(ins[i]) > 2 * eps  # the shift, not only the noise, moves the cut-in
