#!/usr/bin/env bash
# A lane of `tpil imitate` runs listed in a spec file, run from a git worktree so that its code does not
# change under it:
#   scripts/lane_imitate.sh WORKTREE MAIN SPEC
# SPEC has one run a line, `OUT REP FLAGS...` (OUT and REP relative to the repository root; `#` starts a
# comment). For each line whose OUT/imitate.json MAIN does not hold yet, it runs
# `tpil imitate REP --out OUT FLAGS... --overwrite --quiet` with the worktree's code, copies the run's
# imitate.json into MAIN and commits it there (only that path). Lanes given disjoint OUTs never collide.
set -u
wt=$1; main=$2; spec=$3
cd "$wt"
grep -v '^\s*\(#\|$\)' "$spec" | while read -r out rep flags; do
  rel="$out/imitate.json"
  [ -f "$main/$rel" ] && continue
  # shellcheck disable=SC2086  # FLAGS is a list of words
  PYTHONPATH="$wt/src" "$main/.venv/bin/python" -m tpil.cli imitate "$rep" --out "$out" $flags \
    --overwrite --quiet < /dev/null || continue
  mkdir -p "$main/$out" && cp "$rel" "$main/$rel"
  (cd "$main" && for _ in 1 2 3 4 5; do
     git add -f "$rel" && git commit -q -m "lane: $out" -- "$rel" && break
     sleep 7
   done)
done
