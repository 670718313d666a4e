"""The refsync kernel against a straightforward scipy ``solve_ivp``-with-events simulator of
the same model, side by side on the same workload and machine.

* Deterministic (eps = 0): ``refsync.reference.simulate_ivp`` (DOP853 with terminal events on
  the active facets, restarted after every switching, rtol = atol = 1e-12, and 1e-8) against
  ``refsync.simulate`` on the same trajectory; their event times are compared too, to show
  that they do the same work.
* Noisy (eps = 0.1, distance clock): the same ``solve_ivp`` loop with each facet's level moved
  by the offset U ~ uniform[-eps, eps] drawn when it becomes active (written below, about
  forty lines), against ``refsync.simulate`` over the same horizon.

One trajectory of the paper preset (N = 2) from (0, 2.5, beta/alpha) and, for scale, the
physical preset from the same start. refsync runs the trajectory n = 200 times (identical
copies at eps = 0) so that its time is measurable; rates are events per second of wall time,
compile time excluded (a warm-up run first). Rates and ratios, not pass/fail.

    python benchmarks/bench_ivp.py            # horizon 2e4 s per trajectory (a minute)
    python benchmarks/bench_ivp.py --quick    # horizon 5e3 s
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import refsync
from refsync.noise.thickening import NoiseSpec
from refsync.reference import simulate_ivp

sys.path.insert(0, str(Path(__file__).parent))
from bench_kernel import machine  # noqa: E402

N_REFSYNC = 200


def ivp_noisy(plant, t_end, init, eps, seed=0, rtol=1e-12, atol=1e-12):
    """solve_ivp with terminal events at the noisy levels T_u + U (closed valve) and T_l - U
    (open valve), U ~ uniform[-eps, eps] drawn when a facet becomes active. Returns the
    number of switchings."""
    rng = np.random.default_rng(seed)
    N = plant.n_cases
    get = lambda name: np.array([getattr(c, name) for c in plant.cases])  # noqa: E731
    a, b, c, d, e, m, T_l, T_u = (get(k) for k in ("a", "b", "c", "d", "e", "m", "T_l", "T_u"))
    alpha, beta = plant.alpha, plant.beta

    def rhs(t, y, delta, level):
        T, P = y[:N], y[N]
        return np.append(-a * T + b - delta * (c * T - d * P - e), -alpha * P + beta + m @ delta)

    def event(i):
        def f(t, y, delta, level):
            return level[i] - y[i] if delta[i] else y[i] - level[i]
        f.terminal, f.direction = True, 1.0
        return f

    events = [event(i) for i in range(N)]
    t, y, delta = 0.0, np.array(init, dtype=float), np.zeros(N)
    level = T_u + rng.uniform(-eps, eps, N)
    count = 0
    while t < t_end:
        sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=rtol, atol=atol,
                        args=(delta, level), events=events)
        if sol.status != 1:
            break
        t, i = min((float(te[0]), i) for i, te in enumerate(sol.t_events) if len(te))
        y = sol.y_events[i][0].copy()
        delta[i] = 1.0 - delta[i]
        u = rng.uniform(-eps, eps)
        level[i] = T_l[i] - u if delta[i] else T_u[i] + u
        count += 1
    return count


def time_refsync(plant, t_end, init, eps, repeat=3):
    """refsync on N_REFSYNC copies of the trajectory, events and states recorded as
    solve_ivp records them; the fastest of ``repeat`` runs after a compile run."""
    noise = NoiseSpec(epsilon=eps)
    refsync.simulate(plant, 10.0, [init], noise=noise, n=1, threads=1, progress=False)
    runs = [refsync.simulate(plant, t_end, [init], noise=noise, n=N_REFSYNC, threads=1,
                             progress=False) for _ in range(repeat)]
    res = min(runs, key=lambda r: r.kernel_seconds)
    return res, res.n_events, res.kernel_seconds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="horizon 5e3 s instead of 2e4 s")
    ap.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    args = ap.parse_args(argv)
    t_end = 5e3 if args.quick else 2e4
    print(f"# refsync {refsync.__version__}; {machine()}")
    print(f"# one trajectory over [0, {t_end:g}] s from (0, 2.5, beta/alpha); refsync runs "
          f"{N_REFSYNC} of them, 1 thread")
    print(f"{'preset':9s} {'eps':>4s} {'simulator':26s} {'events':>7s} {'seconds':>8s} "
          f"{'events/s':>9s} {'refsync x':>9s}")
    rows = []
    for name in ("paper", "physical"):
        plant = refsync.preset(name)
        init = [0.0, 2.5, plant.beta / plant.alpha]
        for eps in (0.0, 0.1):
            res, ev, secs = time_refsync(plant, t_end, init, eps)
            ref_rate = ev / secs
            out = [("refsync.simulate", ev, secs, None)]
            for tol in (1e-12, 1e-8):
                started = time.perf_counter()
                if eps == 0.0:
                    df = simulate_ivp(plant, t_end, init, rtol=tol, atol=tol)
                    n_ev = len(df)
                    mine = res.events[res.events.trajectory == 0]
                    k = min(len(df), len(mine))
                    dt = float(np.abs(df.t.values[:k] - mine.t.values[:k]).max())
                else:
                    n_ev = ivp_noisy(plant, t_end, init, eps, rtol=tol, atol=tol)
                    dt = None
                out.append((f"solve_ivp DOP853 tol {tol:g}", n_ev, time.perf_counter() - started,
                            dt))
            for label, n_ev, s, dt in out:
                rate = n_ev / s
                row = {"preset": name, "epsilon": eps, "simulator": label, "events": n_ev,
                       "seconds": s, "events_per_second": rate,
                       "refsync_speedup": ref_rate / rate, "max_abs_dt_vs_refsync": dt}
                rows.append(row)
                note = "" if dt is None else f"   (event times vs refsync: max |dt| = {dt:.1e} s)"
                print(f"{name:9s} {eps:4.1f} {label:26s} {n_ev:7d} {s:8.3f} {rate:9.3g} "
                      f"{ref_rate / rate:9.3g}{note}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
