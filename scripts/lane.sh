#!/usr/bin/env bash
# One PPO lane of the demonstration sweep, run from a git worktree so that its code does not change under it:
#   scripts/lane.sh WORKTREE MAIN DATA "SHARDS" [--imitate-set KEY=VALUE ...]
# runs `tpil reproduce --table demos` on DATA for each shard i/n of SHARDS in turn (one demonstration each
# when n is the number of demonstrations), and after each run copies its imitate.json and the table's JSON
# into MAIN's results/ and commits them there (only those paths).
set -u
wt=$1; main=$2; data=$3; shards=$4; shift 4
cd "$wt"
tag=$(printf '%s\n' "$@" | grep -v '^--imitate-set$' | paste -sd, -)
dir="demos${tag:+-$tag}"
for s in $shards; do
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli reproduce --table demos --data "$data" --rows ours-tpv \
    --demos 5 --imitation-steps 1500 --seeds 0 --shard "$s" "$@"
  mkdir -p "$main/results/$dir"
  for f in results/"$dir"/*/imitate.json; do
    [ -f "$f" ] || continue
    mkdir -p "$main/$(dirname "$f")" && cp "$f" "$main/$f"
  done
  [ -f "results/$dir.json" ] && cp "results/$dir.json" "$main/results/$dir.json"
  (cd "$main" && for i in 1 2 3 4 5; do
     git add -f results/"$dir"/*/imitate.json "results/$dir.json"
     git commit -q -m "lane: $dir on $(basename "$data") shard $s" -- "results/$dir" "results/$dir.json" && break
     sleep 7
   done)
done
