#!/usr/bin/env python3
"""The numbers and the figure of docs/synchronization.md: the synchronization measures of the
paper's two-case plant, a heterogeneous 10-case store and a 1000-case store as eps grows, and
chi against eps for N = 2, 10, 100, 1000.

    PYTHONPATH=src python scripts/synchronization_measures.py

writes docs/figures/synchronization_chi.png and docs/figures/synchronization_measures.json and
prints the tables (markdown). Every value is refsync.analysis.prevalence.estimate_prevalence,
the function behind `refsync prevalence --metric NAME`, with the settings printed beside it.
About 5 minutes on 2 busy cores.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import refsync
from refsync.analysis.prevalence import estimate_prevalence
from refsync.model.config import load_config, plant_from_dict
from refsync.results.io import json_ready

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures" / "synchronization_chi.png"
OUT = ROOT / "docs" / "figures" / "synchronization_measures.json"
EPS = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
SEED = 1


def store(n_cases: int):
    """The docs/plants/store-10.toml family: the paper's case, T_u and b drawn per case."""
    if n_cases in (10, 1000):
        return load_config(ROOT / "docs" / "plants" / f"store-{n_cases}.toml")
    return plant_from_dict({"preset": "paper", "name": f"store-{n_cases}", "n_cases": n_cases,
                            "distribution": {"seed": 1, "T_u": {"uniform": [4.5, 5.5]},
                                             "b": {"uniform": [0.022, 0.027]}}})


def run(plant, eps, metric, n, t_end, burn_in):
    r = estimate_prevalence(plant, eps, n=n, t_end=t_end, burn_in=burn_in, metric=metric,
                            seed=SEED)
    return {"plant": plant.name, "n_cases": plant.n_cases, "epsilon": eps, "metric": metric,
            "f": r.f, "ci_low": r.ci_low, "ci_high": r.ci_high, "n": n, "n_valid": r.n_valid,
            "t_end": t_end, "burn_in": burn_in, "init_source": r.init_source,
            "n_peaks": r.n_peaks, "seconds": r.wall_seconds}


def fmt(x, digits=3):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def table(rows, metrics, title):
    print(f"\n{title}\n")
    print("| eps | " + " | ".join(metrics) + " |")
    print("|---|" + "---|" * len(metrics))
    for e in sorted({r["epsilon"] for r in rows}):
        cells = []
        for m in metrics:
            r = [x for x in rows if x["epsilon"] == e and x["metric"] == m]
            cells.append(fmt(r[0]["f"]) if r else "")
        print(f"| {e:g} | " + " | ".join(cells) + " |")
    sys.stdout.flush()


def main():
    started = time.perf_counter()
    out = {"tables": {}, "figure": []}
    # 1. The measures on three plants.
    settings = {
        "paper": (refsync.preset("paper"), dict(n=10, t_end=1e5, burn_in=1e4),
                  ["peak", "chi", "coincidence", "phase", "peak_mean", "peak_p99", "peak_max"]),
        "store-10": (store(10), dict(n=10, t_end=1e5, burn_in=1e4),
                     ["chi", "coincidence", "phase", "peak_mean", "peak_p99", "peak_max"]),
        "store-1000": (store(1000), dict(n=4, t_end=2e4, burn_in=5e3), ["chi", "coincidence"]),
    }
    for name, (plant, kw, metrics) in settings.items():
        rows = [run(plant, e, m, **kw) for m in metrics for e in EPS]
        out["tables"][name] = rows
        table(rows, metrics, f"{name} (N = {plant.n_cases}), n = {kw['n']}, window "
              f"[{kw['burn_in']:g}, {kw['t_end']:g}] s, seed {SEED}, start "
              f"{rows[0]['init_source']}")
    # The 1000-case store's episode peaks need the states at every switching (N + 1 values):
    # a shorter horizon.
    plant = store(1000)
    rows = [run(plant, e, m, n=2, t_end=5e3, burn_in=1e3) for m in ("peak_mean", "peak_max")
            for e in (0.0, 0.1, 1.0)]
    out["tables"]["store-1000-peaks"] = rows
    table(rows, ["peak_mean", "peak_max"], "store-1000 episode peaks, n = 2, window [1000, 5000] s")
    # 2. chi against eps for N = 2, 10, 100, 1000: identical cases (the paper's case, from the
    # synchronized orbit) and the heterogeneous stores (from the spread start).
    for N in (2, 10, 100, 1000):
        kw = dict(n=8, t_end=4e4, burn_in=1e4) if N < 1000 else dict(n=4, t_end=4e4, burn_in=1e4)
        for family, plant in (("identical", refsync.preset("paper", N)), ("store", store(N))):
            for e in EPS:
                r = run(plant, e, "chi", **kw)
                r["family"] = family
                out["figure"].append(r)
        print(f"figure: N = {N} done ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    plot(out["figure"])
    out["seconds"] = time.perf_counter() - started
    out["command"] = "PYTHONPATH=src python scripts/synchronization_measures.py"
    OUT.write_text(json.dumps(json_ready(out), indent=1, allow_nan=False) + "\n")
    rows = out["figure"]
    print("\nchi for the figure (identical / store):\n")
    print("| N | " + " | ".join(f"eps {e:g}" for e in EPS) + " |")
    print("|---|" + "---|" * len(EPS))
    for N in (2, 10, 100, 1000):
        cells = []
        for e in EPS:
            a = [r for r in rows if r["n_cases"] == N and r["epsilon"] == e]
            cells.append(" / ".join(fmt(r["f"], 2) for r in a))
        print(f"| {N} | " + " | ".join(cells) + " |")
    print(f"\n({out['seconds']:.0f} s)")


def plot(rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from refsync.plots.io import save_figure
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, family, title in ((axes[0], "identical", "identical cases (paper), orbit start"),
                              (axes[1], "store", "heterogeneous stores, spread start")):
        for N, color in zip((2, 10, 100, 1000), ("C0", "C1", "C2", "C3")):
            rs = sorted((r for r in rows if r["family"] == family and r["n_cases"] == N),
                        key=lambda r: r["epsilon"])
            x = [max(r["epsilon"], 3e-3) for r in rs]
            y = [r["f"] for r in rs]
            lo = [r["ci_low"] if r["ci_low"] == r["ci_low"] else r["f"] for r in rs]
            hi = [r["ci_high"] if r["ci_high"] == r["ci_high"] else r["f"] for r in rs]
            ax.plot(x, y, "o-", color=color, label=f"N = {N}")
            ax.fill_between(x, lo, hi, color=color, alpha=0.2)
            ax.axhline(1 / math.sqrt(N), color=color, ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("eps (degrees C; eps = 0 drawn at 0.003)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("chi (synchrony index)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle("chi against eps (dotted: 1/sqrt(N), independent cases); 95 % CI bands",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, FIG)


if __name__ == "__main__":
    main()
