#!/usr/bin/env bash
# The block-world lane of issue 41: the dataset and ours' representation (made once, as Table III's block
# world makes them), then the ladder's spec.  scripts/lanes/blockworld.sh WORKTREE MAIN
set -u
wt=$1; main=$2
py="$main/.venv/bin/python"
cd "$wt"
[ -f data/blockworld.h5 ] || PYTHONPATH="$wt/src" $py -m tpil.cli collect blockworld --trajectories 8 --views 8 \
  --size 64 --out data/blockworld.h5 --seed 0 --quiet
rep=results/blockworld/reps/ours-1000
[ -f $rep/model.safetensors ] || PYTHONPATH="$wt/src" $py -m tpil.cli train --data data/blockworld.h5 \
  --model dual-ae --v-dim 8 --steps 1000 --seed 0 --eval-every 1000 --precision fp32 --channels-last off \
  --shift 4 --threads 1 --out $rep
bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "$main/scripts/lanes/blockworld-ladder.spec"
