"""Output of a design: NetCDF of every row, design.json, figures and report.md (all atomic)."""
from __future__ import annotations

import math
from pathlib import Path

REPORT_NAME = "report.md"
FILES = ("design.nc", "design.json", "objectives.png", "tradeoff.png", REPORT_NAME)


def check_outputs(out, overwrite: bool, source: str = "--out") -> Path:
    """The output folder, created if needed; refuses (InputError) when it holds a design's
    files and ``overwrite`` is not set. Call before computing so a refusal costs nothing."""
    from ..results.io import check_overwrite, ensure_dir
    out = ensure_dir(out, source)
    for name in FILES:
        check_overwrite(out / name, overwrite, source)
    return out


def write_design(result, out, overwrite: bool = False, source: str = "--out") -> dict:
    """Write design.nc, design.json, objectives.png, tradeoff.png and report.md (last) into
    ``out``, each atomically. Returns {name: path}."""
    from ..plots.design import plot_objectives, plot_tradeoff
    from ..kernels.threads import release_pool
    from ..plots.io import save_figures
    from ..results.io import atomic_path, write_json_atomic
    out = check_outputs(out, overwrite, source)
    written = {}
    with atomic_path(out / "design.nc") as tmp:
        result.to_xarray().to_netcdf(tmp, engine="netcdf4")
    written["design.nc"] = out / "design.nc"
    write_json_atomic(out / "design.json", result.to_dict())
    written["design.json"] = out / "design.json"
    release_pool()  # no idle kernel threads: the figures may be shared with a forked child
    written.update(save_figures([("objectives.png", lambda: plot_objectives(result), 1.0),
                                 ("tradeoff.png", lambda: plot_tradeoff(result), 1.0)], out))
    with atomic_path(out / REPORT_NAME) as tmp:
        tmp.write_text(report_text(result))
    written[REPORT_NAME] = out / REPORT_NAME
    return written


def _fmt(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def _with_ci(row, name, digits=3):
    return (f"{_fmt(row[name], digits)} [{_fmt(row[f'{name}_ci_low'], digits)}, "
            f"{_fmt(row[f'{name}_ci_high'], digits)}]")


def report_text(result) -> str:
    """report.md in plain words: what to set, what it costs, what no remedy in the grid
    achieves."""
    from ..analysis.design import STRATEGIES
    p = result.provenance
    rows = result.rows
    lines = [f"# refsync design: {p['preset']} ({p['n_cases']} cases"
             + (", compressor rack)" if p["rack"] else ")"), ""]
    lines.append(f"{p['n']} trajectories per setting on [{p['burn_in']:g}, {p['t_end']:g}] s, "
                 f"seed {p['seed']} (the same random streams for every setting), start: "
                 f"{p['init_source']}. Synchronization measure f: {p['metric']}"
                 + (" (relative to the untreated plant's synchronized orbit)."
                    if p["metric"] in ("peak", "overlap") else ".")
                 + " Every number is a mean over trajectories with its 95 % Student-t "
                 "interval in brackets.")
    lines.append("")
    targets = ", ".join(str(t) for t in result.targets) or "none"
    lines.append(f"Targets: {targets}. Cost minimised among the settings that meet them: "
                 f"{result.cost}" + (", then temperature_mean_c." if result.cost ==
                                     "share_above_t_u" else "."))
    lines.append("")
    rec = result.recommendation
    lines.append("## What to set")
    lines.append("")
    if rec is None:
        lines.append("No setting in the grid meets every target. Widen the grid or relax a "
                     "target (see below for what each remedy reaches).")
    else:
        r = rows[(rows["strategy"] == rec["strategy"]) & (rows["level"] == rec["level"])].iloc[0]
        unit = STRATEGIES[rec["strategy"]].unit
        lines.append(f"Set **{rec['strategy']} = {rec['level']:g} {unit}** "
                     f"({STRATEGIES[rec['strategy']].description}).")
        lines.append("")
        for t in rec["targets_met"]:
            lines.append(f"- meets {t['target']}: estimate {_with_ci(r, t['objective'])}")
        lines.append(f"- costs {rec['cost']} = {_with_ci(r, rec['cost'])}")
        untreated = rows[rows["level"] == 0]
        if len(untreated):
            u = untreated.iloc[0]
            lines.append(f"- untreated ({u['strategy']} = 0): f = {_with_ci(u, 'f')}, "
                         f"{rec['cost']} = {_with_ci(u, rec['cost'])}")
    lines.append("")
    lines.append("## What each remedy reaches in the grid")
    lines.append("")
    for s in dict.fromkeys(rows["strategy"]):
        sub = rows[rows["strategy"] == s].sort_values("level")
        ok = [all(t.met(r[t.objective]) for t in result.targets)
              for _, r in sub.iterrows()]
        best = sub.loc[sub["f"].idxmin()] if sub["f"].notna().any() else None
        levels = f"{sub['level'].min():g} to {sub['level'].max():g} {STRATEGIES[s].unit}"
        if any(ok):
            first = sub[ok].iloc[0]
            lines.append(f"- {s} ({levels}): meets the targets from level {first['level']:g} "
                         f"on ({sum(ok)} of {len(sub)} levels); lowest f = "
                         + (_with_ci(best, 'f') + f" at {best['level']:g}" if best is not None
                            else "n/a") + ".")
        else:
            lines.append(f"- {s} ({levels}): **no level meets the targets**; lowest f = "
                         + (_with_ci(best, 'f') + f" at {best['level']:g}" if best is not None
                            else "n/a") + ".")
        for t in result.targets:
            met = [t.met(r[t.objective]) for _, r in sub.iterrows()]
            if not any(met):
                col = sub[t.objective]
                lines.append(f"  - {t} is never met: {t.objective} ranges over "
                             f"{_fmt(col.min())} to {_fmt(col.max())}.")
    lines.append("")
    lines.append("## All settings")
    lines.append("")
    cols = [k for k in result.objectives if k in rows.columns]
    lines.append("| strategy | level | " + " | ".join(cols) + " |")
    lines.append("|---|---|" + "---|" * len(cols))
    for _, r in rows.iterrows():
        lines.append(f"| {r['strategy']} | {r['level']:g} | "
                     + " | ".join(_with_ci(r, c) for c in cols) + " |")
    lines.append("")
    pending = [k for k, s in STRATEGIES.items() if not s.available]
    if pending:
        lines.append("Not available in this build: " + ", ".join(pending) + " (they change the "
                     "switching rule inside the compiled kernels; see docs/design.md).")
        lines.append("")
    lines.append("Figures: objectives.png (each objective against the level), tradeoff.png "
                 "(f against the cost). Data: design.nc, design.json.")
    lines.append("")
    return "\n".join(lines)
