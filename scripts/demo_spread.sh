#!/usr/bin/env bash
# The demo's PPO step (`tpil demo`: the kept representation shipped with the package, the first test
# demonstration of the 30 trajectories it collects, 80k steps, evaluations of 20 episodes every 20k, 40 at
# the end) for PPO seeds SEEDS, each into results/demo-spread/seed-N, its imitate.json committed in MAIN:
#   scripts/demo_spread.sh WORKTREE MAIN "0 1 2"
set -u
wt=$1; main=$2; seeds=$3
cd "$wt"
for s in $seeds; do
  rel="results/demo-spread/seed-$s/imitate.json"
  [ -f "$main/$rel" ] && continue
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli imitate src/tpil/assets/ours-panda-1500 --demo tpv \
    --data data/panda.h5 --seed "$s" --steps 80000 --eval-every 20000 --eval-episodes 20 --final-episodes 40 \
    --check-episodes 6 --advance furthest --out "results/demo-spread/seed-$s" --overwrite --quiet || continue
  mkdir -p "$main/$(dirname "$rel")" && cp "$rel" "$main/$rel"
  (cd "$main" && for _ in 1 2 3 4 5; do
     git add -f "$rel" && git commit -q -m "demo spread: PPO seed $s" -- "$rel" && break
     sleep 7
   done)
done
