#!/usr/bin/env bash
# The block-world lane of issue 41, fifth pass: ours trained for 3000 steps instead of 1000 (data, recipe
# and seed otherwise ours-1000's), then blockworld-ladder5.spec.  scripts/lanes/blockworld-rep3000.sh WT MAIN
set -u
wt=$1; main=$2
py="$main/.venv/bin/python"
cd "$wt"
rep=results/blockworld/reps/ours-3000
[ -f $rep/model.safetensors ] || PYTHONPATH="$wt/src" $py -m tpil.cli train --data data/blockworld.h5 \
  --model dual-ae --v-dim 8 --steps 3000 --seed 0 --eval-every 3000 --precision fp32 --channels-last off \
  --shift 4 --threads 1 --out $rep --overwrite --quiet
bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "$main/scripts/lanes/blockworld-ladder5.spec"
