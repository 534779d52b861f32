#!/usr/bin/env bash
# Table III's block-world column under the default reward, policy and observation (ordered, 64-64,
# h+proprio), 3 PPO seeds a row, ours first: scripts/lanes/blockworld-table3.sh WT MAIN
#
# The budget is 1e5 PPO steps, not the paper's 5e4: the ladder's env-reward ceiling on ours' h+proprio is
# 0.50 at 5e4 on this machine, under the paper's 0.52 for imitation itself, and 0.74 at 1e5. The table goes
# to its own folder (results/blockworld/t3-1e5): a table JSON holds one budget, and the 5e4 one keeps its
# paper and progress rows. Ours is the ladder's representation (Table III's recipe: 1000 steps, camera
# jitter 4, seed 0, fp32), copied in; the TCNs are trained there by the same recipe.
set -u
wt=$1; main=$2
out=results/blockworld/t3-1e5
mkdir -p "$wt/$out/reps/ours-1000"
[ -f "$wt/$out/reps/ours-1000/model.safetensors" ] || cp -r "$wt"/results/blockworld/reps/ours-1000/* "$wt/$out/reps/ours-1000/"
runs="ours-tpv-ordered-hp-w64:0 tcn-multi-tpv-ordered-hp-w64:0 ours-fpv-ordered-hp-w64:0 tcn-single-fpv-ordered-hp-w64:0"
runs="$runs ours-tpv-ordered-hp-w64:1 tcn-multi-tpv-ordered-hp-w64:1 ours-fpv-ordered-hp-w64:1"
runs="$runs tcn-single-fpv-ordered-hp-w64:1 ours-tpv-ordered-hp-w64:2 tcn-multi-tpv-ordered-hp-w64:2"
runs="$runs ours-fpv-ordered-hp-w64:2 tcn-single-fpv-ordered-hp-w64:2 random:0"
bash "$main/scripts/lane_table.sh" "$wt" "$main" 3 "$runs" --env blockworld --data data/blockworld.h5 \
  --steps 1000 --set shift=4 --set threads=1 --policy-width 64 --ppo-steps 100000 --out "$out"
