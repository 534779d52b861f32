#!/usr/bin/env bash
# Issue 43's lane: for each task, its dataset and ours 8-d v (made once: 30 trajectories, 1500 steps, fp32),
# then that task's lines of metaworld-ladder.spec whose OUT matches RUNGS (a grep pattern; default: all).
#   scripts/lanes/metaworld-ladder.sh WT MAIN [RUNGS] [TASK...]
# (default tasks: drawer-open-v3 button-press-topdown-v3); the PPO rungs of one task: RUNGS ppo-ar3
set -u
wt=$1; main=$2; rungs=${3:-.}
shift $(($# < 3 ? $# : 3))
py="$main/.venv/bin/python"
cd "$wt"
tasks=("$@")
[ ${#tasks[@]} -eq 0 ] && tasks=(drawer-open-v3 button-press-topdown-v3)
for task in "${tasks[@]}"; do
  d=data/metaworld/$task.h5
  [ -f "$d" ] || PYTHONPATH="$wt/src" $py -m tpil.cli collect "metaworld/$task" --trajectories 30 --out "$d" \
    --workers 1 --quiet
  rep=results/metaworld/$task/reps/ours-1500
  [ -f "$rep/model.safetensors" ] || PYTHONPATH="$wt/src" $py -m tpil.cli train --data "$d" --model dual-ae \
    --v-dim 8 --steps 1500 --seed 0 --eval-every 1500 --precision fp32 --channels-last off --threads 1 \
    --out "$rep" --overwrite --quiet
  grep "^results/metaworld/$task/ladder/" "$main/scripts/lanes/metaworld-ladder.spec" \
    | grep -e "^[^ ]*$rungs" > "/tmp/metaworld-ladder-$task.spec"
  bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "/tmp/metaworld-ladder-$task.spec"
done
