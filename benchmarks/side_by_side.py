"""Run one benchmark command with two checkouts of refsync, alternated, and print the rates.

    python benchmarks/side_by_side.py OLD_SRC NEW_SRC --repeat 3 -- refsync bench --preset paper \\
        --epsilon 0.1 --n 100 --t-end 1e6 --threads 1 --json

Each repeat runs the command once with PYTHONPATH=OLD_SRC and once with PYTHONPATH=NEW_SRC
(old first, then new, then old, ...), after one untimed warm-up run of each (numba compiles
and caches). The command must print ``refsync bench --json`` output (events_per_second);
the table lists every run, so load on a shared machine shows as spread.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys


def run_once(src, cmd):
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        sys.exit("usage: side_by_side.py OLD_SRC NEW_SRC [--repeat K] -- COMMAND ...")
    cut = argv.index("--")
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv[:cut])
    cmd = argv[cut + 1:]
    for src in (args.old, args.new):
        run_once(src, cmd)
    rates = {"old": [], "new": []}
    print(f"# {' '.join(cmd)}")
    for k in range(args.repeat):
        for label, src in (("old", args.old), ("new", args.new)):
            r = run_once(src, cmd)
            rates[label].append(r["events_per_second"])
            print(f"{k + 1} {label}: {r['events']} events, {r['seconds']:.3f} s, "
                  f"{r['events_per_second']:.3g} events/s, kernel {r.get('kernel')}", flush=True)
    for label in ("old", "new"):
        x = rates[label]
        print(f"# {label}: events/s min {min(x):.3g}, max {max(x):.3g}")
    print(f"# new / old (best of each): {max(rates['new']) / max(rates['old']):.3f}")


if __name__ == "__main__":
    main()
