#!/usr/bin/env python3
"""Run the refsync command on a list of bad inputs and write the table of outcomes that
``docs/errors.md`` includes (exit code and the one-line message, as actually printed).

    python scripts/error_table.py > docs/errors_table.md
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

TMP = Path(tempfile.mkdtemp(prefix="refsync-errors-"))
(TMP / "bad.toml").write_text("preset = \"paper\"\n[case\nT_u = 5\n")
(TMP / "unknown.toml").write_text("preset = \"paper\"\n[case]\nT_top = 5.0\n")
(TMP / "band.toml").write_text("[case]\nT_l = 5.0\nT_u = 5.0\n")
(TMP / "nan.toml").write_text("[manifold]\nalpha = nan\n")
(TMP / "sweep-unknown.toml").write_text("epsilon = [0.0, 0.1]\nn = 2\nt_end = 1e4\ncolour = 1\n")
RO = TMP / "readonly"
RO.mkdir()
(RO / "file").write_text("x")
EXISTING = TMP / "existing"
EXISTING.mkdir()
(EXISTING / "events.parquet").write_text("not parquet")

CASES = [
    ("orbit", ["orbit", "--preset", "nope"], "unknown preset"),
    ("orbit", ["orbit", "--config", str(TMP / "missing.toml")], "missing config file"),
    ("orbit", ["orbit", "--config", str(TMP / "bad.toml")], "malformed TOML"),
    ("orbit", ["orbit", "--config", str(TMP / "unknown.toml")], "unknown config key"),
    ("orbit", ["orbit", "--config", str(TMP / "band.toml")], "T_l >= T_u"),
    ("orbit", ["orbit", "--config", str(TMP / "nan.toml")], "NaN in a config"),
    ("orbit", ["orbit", "--preset", "paper", "--config", str(TMP / "band.toml")], "--preset and --config"),
    ("orbit", ["orbit", "--cases", "0"], "zero cases"),
    ("orbit", ["orbit", "--frobnicate"], "unknown flag"),
    ("simulate", ["simulate", "--t-end", "5000", "--init", "0,nan,0.068", "--out", str(TMP / "o")], "NaN in --init"),
    ("simulate", ["simulate", "--t-end", "5000", "--init", "0,7,0.068", "--out", str(TMP / "o")], "--init outside the band"),
    ("simulate", ["simulate", "--t-end", "5000", "--init", "0,2.5", "--out", str(TMP / "o")], "--init of the wrong length"),
    ("simulate", ["simulate", "--t-end", "5000", "--init", "0,2.5,-1", "--out", str(TMP / "o")], "negative pressure"),
    ("simulate", ["simulate", "--t-end", "0", "--out", str(TMP / "o")], "zero horizon"),
    ("simulate", ["simulate", "--t-end", "inf", "--out", str(TMP / "o")], "infinite horizon"),
    ("simulate", ["simulate", "--t-end", "100", "--epsilon", "-0.1", "--out", str(TMP / "o")], "eps < 0"),
    ("simulate", ["simulate", "--t-end", "100", "--epsilon", "2.5", "--out", str(TMP / "o")], "eps >= half the band"),
    ("simulate", ["simulate", "--t-end", "100", "--clock", "sundial", "--out", str(TMP / "o")], "unknown clock"),
    ("simulate", ["simulate", "--t-end", "100", "--method", "rk4", "--out", str(TMP / "o")], "unknown method"),
    ("simulate", ["simulate", "--t-end", "100", "--method", "sampled", "--out", str(TMP / "o")], "sampled without --dt"),
    ("simulate", ["simulate", "--t-end", "100", "--method", "sampled", "--dt", "0", "--out", str(TMP / "o")], "dt <= 0"),
    ("simulate", ["simulate", "--t-end", "100", "--n", "0", "--out", str(TMP / "o")], "n < 1"),
    ("simulate", ["simulate", "--t-end", "100", "--n", "2.5", "--out", str(TMP / "o")], "n not an integer"),
    ("simulate", ["simulate", "--t-end", "100", "--seed", "abc", "--out", str(TMP / "o")], "seed not an integer"),
    ("simulate", ["simulate", "--t-end", "100", "--threads", "999", "--out", str(TMP / "o")], "too many threads"),
    ("simulate", ["simulate", "--t-end", "100", "--sample-dt", "-1", "--out", str(TMP / "o")], "sample-dt <= 0"),
    ("simulate", ["simulate", "--t-end", "100", "--out", str(RO / "file")], "--out is a file"),
    ("simulate", ["simulate", "--t-end", "100", "--out", "/proc/refsync"], "unwritable --out"),
    ("simulate", ["simulate", "--t-end", "100", "--out", str(EXISTING)], "existing output without --overwrite"),
    ("simulate", ["simulate", "--t-end", "100", "--valves", "0,2", "--out", str(TMP / "o")], "bad --valves"),
    ("bench", ["bench", "--n", "0", "--json"], "n < 1"),
    ("bench", ["bench", "--t-end", "nan"], "NaN horizon"),
    ("bench", ["bench", "--epsilon", "0.1", "--clock", "x"], "unknown clock"),
    ("basin", ["basin", "--grid", "1", "--out", str(TMP / "b")], "grid with fewer than 2 points"),
    ("basin", ["basin", "--pressure", "-1", "--out", str(TMP / "b")], "negative pressure"),
    ("basin", ["basin", "--cases", "1", "--out", str(TMP / "b")], "one case"),
    ("prevalence", ["prevalence", "--epsilon", "", "--json"], "empty eps list"),
    ("prevalence", ["prevalence", "--epsilon", "0.1,0", "--json"], "unsorted eps list"),
    ("prevalence", ["prevalence", "--epsilon", "0,3", "--json"], "eps out of range"),
    ("prevalence", ["prevalence", "--metric", "vibes", "--json"], "unknown metric"),
    ("prevalence", ["prevalence", "--t-end", "1e4", "--burn-in", "2e4", "--json"], "burn-in >= t_end"),
    ("reproduce", ["reproduce", "--out", str(RO / "file")], "--out is a file"),
    ("sweep", ["sweep", "--epsilon", "0,5", "--n", "2", "--t-end", "1e4", "--store", str(TMP / "s")], "eps out of range"),
    ("sweep", ["sweep", "--config", str(TMP / "sweep-unknown.toml"), "--store", str(TMP / "s2")], "unknown sweep key"),
    ("sweep", ["sweep", "--epsilon", "0", "--n", "2", "--t-end", "1e4", "--store", str(TMP / "s3"),
               "--scheduler", "tcp://127.0.0.1:9"], "scheduler that does not answer"),
    ("sweep-plot", ["sweep-plot", "--store", str(TMP / "nostore"), "--out", str(TMP / "p.png")], "missing store"),
]


def main():
    print("| command | bad input | exit code | message (stderr, as printed) |")
    print("|---|---|---|---|")
    for cmd, args, what in CASES:
        p = subprocess.run([sys.executable, "-m", "refsync.cli.main", *args], capture_output=True,
                           text=True, timeout=300)
        lines = [x for x in p.stderr.splitlines() if x.strip()]
        msg = lines[-1] if lines else "(none)"
        note = "" if len(lines) <= 1 else f" ({len(lines)} lines)"
        msg = msg.replace(str(TMP), "$TMP").replace("|", "\\|")
        print(f"| {cmd} | {what} | {p.returncode} | `{msg}`{note} |")


if __name__ == "__main__":
    main()
