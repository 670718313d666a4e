#!/usr/bin/env bash
# Issue 12 targets side by side (docs/performance.md, "Issue 12: where the targets stand").
#   bash benchmarks/issue12_targets.sh OLD_CHECKOUT   (e.g. git worktree add --detach /tmp/old de91513)
# Runs from /tmp; the new code is the refsync on the path (pip install -e .).
OLD=${1:?usage: issue12_targets.sh OLD_CHECKOUT}
OUT=$(mktemp -d)
cd /tmp
uptime
W="--preset paper --epsilon 0.1 --n 100 --t-end 1e6 --threads 1 --json"
for i in 1 2; do
  PYTHONPATH=$OLD/src python -m refsync.cli.main bench $W | python -c "import json,sys;d=json.load(sys.stdin);print('OLD bench',d['events'],d['seconds'],d['events_per_second'],d['kernel'])"
  python -m refsync.cli.main bench $W | python -c "import json,sys;d=json.load(sys.stdin);print('NEW bench',d['events'],d['seconds'],d['events_per_second'],d['kernel'])"
done
for c in distance time arclength; do
  python -m refsync.cli.main bench --preset paper --epsilon 0.1 --n 100 --t-end 1e6 --threads 1 --clock $c --json | python -c "import json,sys;d=json.load(sys.stdin);print('CLOCK',d['clock'],d['events'],d['seconds'],d['events_per_second'],d['kernel'])"
done
uptime
python -m refsync.cli.main bench --preset paper --epsilon 0.15 --n 3000 --t-end 1e6 --threads 2 --json | python -c "import json,sys;d=json.load(sys.stdin);print('SWEEPBENCH',d['events'],d['seconds'])"
rm -rf $OUT/sw; /usr/bin/time -f "SWEEPWALL %e s %M KB" python -m refsync.cli.main sweep --preset paper --epsilon 0.15 --n 3000 --t-end 1e6 --chunk 100 --store $OUT/sw
python -m refsync.cli.main bench --preset paper --epsilon 0.15 --n 3000 --t-end 1e6 --threads 2 --json | python -c "import json,sys;d=json.load(sys.stdin);print('SWEEPBENCH',d['events'],d['seconds'])"
rm -rf $OUT/sw; /usr/bin/time -f "SWEEPWALL %e s %M KB" python -m refsync.cli.main sweep --preset paper --epsilon 0.15 --n 3000 --t-end 1e6 --chunk 100 --store $OUT/sw
uptime
D=$(mktemp -d); rm -rf $OUT/r1 $OUT/r2
NUMBA_CACHE_DIR=$D /usr/bin/time -f "COLD %e s wall %U+%S CPU" python -m refsync.cli.main reproduce --out $OUT/r1 > /dev/null
NUMBA_CACHE_DIR=$D /usr/bin/time -f "WARM %e s wall %U+%S CPU" python -m refsync.cli.main reproduce --out $OUT/r2 > /dev/null
uptime
