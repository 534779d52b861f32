#!/usr/bin/env bash
# One PPO lane of the demonstration sweep, run from a git worktree so that its code does not change under it:
#   scripts/lane.sh WORKTREE MAIN DATA N [--imitate-set KEY=VALUE ...]
# runs N demonstrations of DATA still to run, one `tpil reproduce --table demos --shard 0/5` call each (the
# first demonstration not yet recorded), after taking into the worktree every run of the recipe that MAIN
# already has (another lane's), so that lanes side by side never repeat a run; after each run it copies
# the run's imitate.json into MAIN's results/ and commits it there (only those paths). The table itself
# is rebuilt in MAIN from all the runs (scripts/compare_recipes.py, or `tpil reproduce --table demos`).
set -u
wt=$1; main=$2; data=$3; n=$4; shift 4
cd "$wt"
tag=$(printf '%s\n' "$@" | grep -v '^--imitate-set$' | paste -sd, -)
dir="demos${tag:+-$tag}"
sync() {  # $1 -> $2: every finished run's imitate.json of the recipe
  for f in "$1"/results/"$dir"/*/imitate.json; do
    [ -f "$f" ] || continue
    rel=${f#"$1"/}
    [ -f "$2/$rel" ] || { mkdir -p "$2/$(dirname "$rel")" && cp "$f" "$2/$rel"; }
  done
}
for _ in $(seq "$n"); do
  sync "$main" "$wt"
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli reproduce --table demos --data "$data" --rows ours-tpv \
    --demos 5 --imitation-steps 1500 --seeds 0 --shard 0/5 "$@"
  sync "$wt" "$main"
  (cd "$main" && for _ in 1 2 3 4 5; do
     git add -f results/"$dir"/*/imitate.json
     git commit -q -m "lane: $dir on $(basename "$data")" -- "results/$dir" && break
     sleep 7
   done)
done
