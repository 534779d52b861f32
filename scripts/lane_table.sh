#!/usr/bin/env bash
# A lane of `tpil reproduce` (row, seed) runs, run from a git worktree so that its code does not change
# under it:
#   scripts/lane_table.sh WORKTREE MAIN TABLE "ROW:SEED ..." [tpil reproduce flags ...]
# runs `tpil reproduce --table TABLE --rows ROW --seeds SEED FLAGS...` with the worktree's code and its
# results/ (representations trained there once), then copies the run's imitate.json and the table's JSON
# (FLAGS' --out, default results/) into MAIN and commits both there (only those paths).
set -u
wt=$1; main=$2; table=$3; runs=$4; shift 4
out=results
for ((i = 1; i <= $#; i++)); do [ "${!i}" = "--out" ] && { j=$((i + 1)); out=${!j}; }; done
cd "$wt"
for item in $runs; do
  row=${item%%:*}; seed=${item#*:}
  rel="$out/table$table/$row-s$seed/imitate.json"
  [ "$row" = random ] && rel="$out/table$table/$row-s$seed/random.json"  # the random row has no PPO
  [ -f "$main/$rel" ] && continue
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli reproduce --table "$table" --rows "$row" \
    --seeds "$seed" "$@" < /dev/null || continue
  mkdir -p "$main/$(dirname "$rel")" && cp "$rel" "$main/$rel" && cp "$out/table$table.json" "$main/$out/table$table.json"
  (cd "$main" && for _ in 1 2 3 4 5; do
     git add -f "$rel" "$out/table$table.json" &&
       git commit -q -m "lane: table $table, $row, PPO seed $seed" -- "$rel" "$out/table$table.json" && break
     sleep 7
   done)
done
