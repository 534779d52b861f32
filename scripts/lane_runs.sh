#!/usr/bin/env bash
# A PPO lane of named demonstrations, run from a git worktree so that its code does not change under it:
#   scripts/lane_runs.sh WORKTREE MAIN FOLDER "DATASET:TRAJ ..." [tpil imitate flags ...]
# runs, for each DATASET:TRAJ whose run MAIN's results/FOLDER does not hold yet, the `tpil imitate` call that
# `tpil reproduce --table demos` makes (ours, third-person, PPO seed $SEED (default 0), 1e5 steps, 8 envs, evaluations of 40
# episodes every 10k steps, 100 at the end, the kept representation results/demos/reps/ours-STEM-1500) into
# results/FOLDER/ours-tpv-STEM-TRAJ-sSEED, where the table finds it; after each run it copies the run's
# imitate.json into MAIN and commits it there (only that path). Two lanes given disjoint lists never collide.
set -u
wt=$1; main=$2; dir=$3; runs=$4; shift 4; seed=${SEED:-0}
cd "$wt"
for item in $runs; do
  data=${item%%:*}; traj=${item#*:}; stem=$(basename "$data" .h5)
  name="ours-tpv-$stem-$traj-s$seed"; rel="results/$dir/$name/imitate.json"
  [ -f "$main/$rel" ] && continue
  rep="results/demos/reps/ours-$stem-1500"
  # MAIN's kept representation, always: a worktree's checkout may hold a stale file of the same name
  cmp -s "$main/$rep/model.safetensors" "$rep/model.safetensors" || { mkdir -p "$rep" && cp "$main/$rep"/* "$rep"/; }
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli imitate "$rep" --demo tpv --demo-traj "$traj" \
    --data "$data" --seed "$seed" --steps 100000 --n-envs 8 --eval-every 10000 --eval-episodes 40 \
    --final-episodes 100 --out "results/$dir/$name" --overwrite --quiet "$@" || continue
  mkdir -p "$main/results/$dir/$name" && cp "$rel" "$main/$rel"
  (cd "$main" && for _ in 1 2 3 4 5; do
     paths=("$rel")  # the README's results come from results/: rebuilt with the run when nobody is editing it
     if git diff --quiet -- README.md BENCHMARKS.md && .venv/bin/python scripts/readme_results.py &&
        .venv/bin/python scripts/fill_benchmarks.py >/dev/null; then
       paths+=(README.md BENCHMARKS.md)
     fi
     git add -f "${paths[@]}" && git commit -q -m "lane: $dir, $stem $traj, PPO seed $seed" -- "${paths[@]}" && break
     sleep 7
   done)
done
