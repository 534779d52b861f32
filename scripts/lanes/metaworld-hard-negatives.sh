#!/usr/bin/env bash
# Issue 43's next rung: a representation whose FPV code must tell where the hand is against the handle.
# The task's dataset with 2 off-path siblings a train trajectory (`tpil collect --off-path 2`), ours 8-d v
# trained on it with `--hard-negatives` (1500 steps, fp32, as ours-1500), committed with its probe
# (scripts/metaworld_probe.py on the expert test frames), then the spec lines of metaworld-ladder.spec whose
# REP is that representation.
#   scripts/lanes/metaworld-hard-negatives.sh WT MAIN [TASK] [THREADS]
set -u
wt=$1; main=$2; task=${3:-drawer-open-v3}; threads=${4:-2}
py="$main/.venv/bin/python"
cd "$wt"
d=data/metaworld/$task-off2.h5
[ -f "$d" ] || PYTHONPATH="$wt/src" $py -m tpil.cli collect "metaworld/$task" --trajectories 30 --off-path 2 \
  --out "$d" --workers "$threads" --quiet || exit 1
rep=results/metaworld/$task/reps/ours-hn-1500
if [ ! -f "$main/$rep/model.safetensors" ]; then
  PYTHONPATH="$wt/src" $py -m tpil.cli train --data "$d" --model dual-ae --v-dim 8 --steps 1500 --seed 0 \
    --eval-every 1500 --precision fp32 --channels-last off --threads "$threads" --hard-negatives \
    --out "$rep" --overwrite --quiet || exit 1
  probe=results/metaworld/$task/probe/handle_probe_hn.json
  PYTHONPATH="$wt/src" $py scripts/metaworld_probe.py --data "data/metaworld/$task.h5" "$rep" \
    "results/metaworld/$task/reps/ours-1500" --out "$probe"
  mkdir -p "$main/$rep" "$main/$(dirname "$probe")"
  cp "$rep"/config.json "$rep"/model.safetensors "$rep"/train_summary.json "$main/$rep/"
  cp "$probe" "$main/$probe"
  (cd "$main" && git add -f "$rep"/config.json "$rep"/model.safetensors "$rep"/train_summary.json "$probe" \
    && git commit -q -m "lane: $rep (hard negatives on --off-path 2) and its handle probe" -- "$rep" "$probe")
fi
[ -d "$rep" ] || cp -r "$main/$rep" "$rep"
grep " $rep " "$main/scripts/lanes/metaworld-ladder.spec" > "/tmp/metaworld-hn-$task.spec"
bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "/tmp/metaworld-hn-$task.spec"
