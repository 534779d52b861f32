#!/usr/bin/env bash
# The block-world lane of issue 41, third pass: ours trained on 30 trajectories (Table III's block-world
# recipe otherwise), then the ladder's spec blockworld-ladder3.spec.  scripts/lanes/blockworld-bw30.sh WT MAIN
set -u
wt=$1; main=$2
py="$main/.venv/bin/python"
cd "$wt"
[ -f data/blockworld-30.h5 ] || PYTHONPATH="$wt/src" $py -m tpil.cli collect blockworld --trajectories 30 \
  --views 8 --size 64 --out data/blockworld-30.h5 --seed 0 --quiet
rep=results/blockworld/reps/ours-bw30-1000
[ -f $rep/model.safetensors ] || PYTHONPATH="$wt/src" $py -m tpil.cli train --data data/blockworld-30.h5 \
  --model dual-ae --v-dim 8 --steps 1000 --seed 0 --eval-every 1000 --precision fp32 --channels-last off \
  --shift 4 --threads 1 --out $rep --overwrite
bash "$main/scripts/lane_imitate.sh" "$wt" "$main" "$main/scripts/lanes/blockworld-ladder3.spec"
