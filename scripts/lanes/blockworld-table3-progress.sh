#!/usr/bin/env bash
# Table III's block-world column with the progress reward (h+proprio, 64-64, 1e5 PPO steps), 3 PPO seeds a
# row, ours first: scripts/lanes/blockworld-table3-progress.sh WT MAIN
#
# Why progress and not the default (ordered): on the block world every episode draws a new layout, the gate
# calibrates near zero (xi_r 0.041: a held-out expert's frames look little like the demonstration's), so
# ordered's pointer passes every frame of its window and races to the demonstration's end. Its reward check
# is not ordered (AUC 0.951; the 60%-noisy expert below random), and PPO seed 0 of ours (third-person)
# found that exploit: learned return -7.5 above the expert's -10.8, success 0.00. Progress is the one reward
# whose check orders the behaviours there (AUC 1.000, expert - 30% 12.4). Same folder and representations
# as blockworld-table3.sh (results/blockworld/t3-1e5).
set -u
wt=$1; main=$2
out=results/blockworld/t3-1e5
mkdir -p "$wt/$out/reps/ours-1000"
[ -f "$wt/$out/reps/ours-1000/model.safetensors" ] || cp -r "$wt"/results/blockworld/reps/ours-1000/* "$wt/$out/reps/ours-1000/"
b=progress-hp-w64
runs="ours-tpv-$b:0 tcn-multi-tpv-$b:0 ours-fpv-$b:0 tcn-single-fpv-$b:0 ours-tpv-$b:1 ours-fpv-$b:1"
runs="$runs tcn-multi-tpv-$b:1 tcn-single-fpv-$b:1 ours-tpv-$b:2 ours-fpv-$b:2 tcn-multi-tpv-$b:2"
runs="$runs tcn-single-fpv-$b:2 random:0"
bash "$main/scripts/lane_table.sh" "$wt" "$main" 3 "$runs" --env blockworld --data data/blockworld.h5 \
  --steps 1000 --set shift=4 --set threads=1 --policy-width 64 --ppo-steps 100000 --best-reward progress \
  --out "$out"
