#!/usr/bin/env bash
# Issue 43's PPO rungs on one task: its dataset and ours 8-d v where missing (as metaworld-ladder.sh), then
# the task's `ppo-ar3` lines of metaworld-ladder.spec.  scripts/lanes/metaworld-ppo-ladder.sh WT MAIN TASK
set -u
wt=$1; main=$2; task=$3
py="$main/.venv/bin/python"
cd "$wt"
d=data/metaworld/$task.h5
[ -f "$d" ] || PYTHONPATH="$wt/src" $py -m tpil.cli collect "metaworld/$task" --trajectories 30 --out "$d" \
  --workers 1 --quiet
rep=results/metaworld/$task/reps/ours-1500
[ -f "$rep/model.safetensors" ] || PYTHONPATH="$wt/src" $py -m tpil.cli train --data "$d" --model dual-ae \
  --v-dim 8 --steps 1500 --seed 0 --eval-every 1500 --precision fp32 --channels-last off --threads 1 \
  --out "$rep" --overwrite --quiet
grep "^results/metaworld/$task/ladder/.*ppo-ar3" "$main/scripts/lanes/metaworld-ladder.spec" > "/tmp/mw-ppo-$task.spec"
bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "/tmp/mw-ppo-$task.spec"
