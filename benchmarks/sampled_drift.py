"""How the paper's sampled implementation drifts from the exact method as its step DT grows.

For each clock, one exact run and one sampled run per DT (same seed, same start, same horizon)
of the paper preset; for each run it prints

* the mean and standard deviation of the switching offsets (degrees C): T_i - T_u at the
  openings, T_l - T_i at the closings (exact ``distance`` clock: uniform on [-eps, eps], mean 0,
  sd eps / sqrt(3));
* the mean period (s): time between consecutive openings of the same case (deterministic
  synchronized orbit: 269.46 s);
* ``sync<1s``, ``sync<15s``: the share of case 1's openings with an opening of case 2 less than
  1 s (``--window``) or 15 s (``--window2``) away; at eps = 0.1 the opening offsets alone put
  synchronized openings up to 2 eps / (b - a T_u) = 13.4 s apart, so 1 s is strict;
* ``peak>12.5``: the share of pressure peaks (P when the last open valve closes) above 12.5 bar,
  the paper's reading of its Fig. 4 (peaks near 15.2 bar: synchronized; near 10 bar: taking
  turns);
* the kernel time (s).

Usage (the table in docs/noise.md)::

    python benchmarks/sampled_drift.py --clock all --n 8 --t-end 2e5 --threads 1

Runs the start of the paper's Fig. 4, (T_1, T_2, P) = (0, 0, 15.23), eps = 0.1.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import refsync
from refsync import CLOCKS, NoiseSpec

DTS = (0.01, 0.1, 1.0, 5.0, 10.0)


def summarize(plant, run, window: float, window2: float) -> dict:
    """Offsets, period, synchronization shares of one run (N = 2)."""
    ev = run.events
    c = plant.cases
    case = ev["case"].to_numpy()
    valve = ev["valve"].to_numpy()
    Ti = np.where(case == 1, ev["T_1"].to_numpy(), ev["T_2"].to_numpy())
    Tu = np.where(case == 1, c[0].T_u, c[1].T_u)
    Tl = np.where(case == 1, c[0].T_l, c[1].T_l)
    opening = valve == 1
    off_open = Ti[opening] - Tu[opening]
    off_close = Tl[~opening] - Ti[~opening]
    periods, sync, sync2, peaks = [], [], [], []
    for r, e in ev.groupby("trajectory", sort=True):
        t = e["t"].to_numpy()
        cs = e["case"].to_numpy()
        vs = e["valve"].to_numpy()
        for q in (1, 2):
            t_open = t[(cs == q) & (vs == 1)]
            periods.append(np.diff(t_open))
        t1 = t[(cs == 1) & (vs == 1)]
        t2 = t[(cs == 2) & (vs == 1)]
        if len(t1) and len(t2):
            k = np.searchsorted(t2, t1)
            near = np.full(len(t1), np.inf)
            near = np.minimum(near, np.abs(t2[np.clip(k, 0, len(t2) - 1)] - t1))
            near = np.minimum(near, np.abs(t2[np.clip(k - 1, 0, len(t2) - 1)] - t1))
            sync.append(near < window)
            sync2.append(near < window2)
        # valves after each event, to find the closings that leave every valve closed
        state = run.init_valves[r].astype(int).copy()
        P = e["P"].to_numpy()
        for n_, (q, v_) in enumerate(zip(cs, vs)):
            state[q - 1] = v_
            if v_ == 0 and not state.any():
                peaks.append(P[n_])
    periods = np.concatenate(periods) if periods else np.array([])
    sync = np.concatenate(sync) if sync else np.array([])
    sync2 = np.concatenate(sync2) if sync2 else np.array([])
    peaks = np.asarray(peaks)
    return {
        "events": int(len(ev)),
        "open_mean": float(off_open.mean()), "open_sd": float(off_open.std()),
        "close_mean": float(off_close.mean()), "close_sd": float(off_close.std()),
        "period_mean": float(periods.mean()) if periods.size else float("nan"),
        "sync": float(sync.mean()) if sync.size else float("nan"),
        "sync2": float(sync2.mean()) if sync2.size else float("nan"),
        "peak_high": float(np.mean(peaks > 12.5)) if peaks.size else float("nan"),
        "kernel_seconds": float(run.kernel_seconds),
    }


def measure(clock: str, eps: float, n: int, t_end: float, dts, threads, seed: int,
            window: float, window2: float) -> list[dict]:
    plant = refsync.preset("paper")
    start = [0.0, 0.0, 15.23]
    rows = []
    for dt in (None, *dts):
        noise = (NoiseSpec(eps, clock=clock) if dt is None else
                 NoiseSpec(eps, clock=clock, method="sampled", dt=dt))
        run = refsync.simulate(plant, t_end, start, noise=noise, n=n, seed=seed, threads=threads,
                               progress=False)
        row = {"clock": clock, "method": "exact" if dt is None else "sampled", "dt": dt}
        row.update(summarize(plant, run, window, window2))
        rows.append(row)
    return rows


def table(rows) -> str:
    head = (f"{'clock':<9} {'method':<7} {'DT (s)':>6} {'events':>7} {'open mean':>9} "
            f"{'open sd':>8} {'close mean':>10} {'close sd':>8} {'period (s)':>10} {'sync<1s':>7} "
            f"{'sync<15s':>8} "
            f"{'peak>12.5':>9} {'kernel s':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        dt = "-" if r["dt"] is None else f"{r['dt']:g}"
        lines.append(
            f"{r['clock']:<9} {r['method']:<7} {dt:>6} {r['events']:>7} {r['open_mean']:>9.4f} "
            f"{r['open_sd']:>8.4f} {r['close_mean']:>10.4f} {r['close_sd']:>8.4f} "
            f"{r['period_mean']:>10.2f} {r['sync']:>7.3f} {r['sync2']:>8.3f} "
            f"{r['peak_high']:>9.3f} {r['kernel_seconds']:>8.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clock", default="distance", choices=(*CLOCKS, "all"))
    ap.add_argument("--epsilon", type=float, default=0.1, help="degrees C")
    ap.add_argument("--n", type=int, default=8, help="trajectories per run")
    ap.add_argument("--t-end", type=float, default=2e5, help="horizon, s")
    ap.add_argument("--dt", default=",".join(f"{d:g}" for d in DTS),
                    help="comma-separated sampling steps DT, s")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=float, default=1.0,
                    help="s, openings this close count as synchronized")
    ap.add_argument("--window2", type=float, default=15.0, help="s, a second, looser window")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON instead")
    args = ap.parse_args(argv)
    dts = [float(x) for x in args.dt.split(",") if x.strip()]
    clocks = CLOCKS if args.clock == "all" else (args.clock,)
    rows = []
    for clock in clocks:
        rows += measure(clock, args.epsilon, args.n, args.t_end, dts, args.threads, args.seed,
                        args.window, args.window2)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
    else:
        print(f"paper preset, eps = {args.epsilon:g} degrees C, n = {args.n}, "
              f"t_end = {args.t_end:g} s, start (0, 0, 15.23), seed {args.seed}, "
              f"sync windows {args.window:g} s and {args.window2:g} s, "
              f"refsync {refsync.__version__}")
        print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
