#!/usr/bin/env bash
# `tpil demo` itself (its defaults, from its own collected data) for PPO seeds SEEDS, run from a git worktree
# so that its code does not change under it; each seed's imitate.json and demo.json (headline numbers and
# wall time phase by phase) go into MAIN's results/demo-spread/seed-N and are committed there:
#   scripts/demo_spread.sh WORKTREE MAIN "0 1 2 3 4"
set -u
wt=$1; main=$2; seeds=$3
cd "$wt"
for s in $seeds; do
  dir="results/demo-spread/seed-$s"
  [ -f "$main/$dir/imitate.json" ] && continue
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli demo --seed "$s" --out "data/demo-spread-s$s.h5" \
    --runs "runs/demo-spread/seed-$s" --kept "$wt/src/tpil/assets/ours-panda-1500" < /dev/null || continue
  rm -f "data/demo-spread-s$s.h5"
  mkdir -p "$main/$dir"
  cp "runs/demo-spread/seed-$s/imitate-tpv/imitate.json" "runs/demo-spread/seed-$s/demo.json" "$main/$dir/"
  (cd "$main" && for _ in 1 2 3 4 5; do
     git add -f "$dir" && git commit -q -m "demo spread: PPO seed $s" -- "$dir" && break
     sleep 7
   done)
done
