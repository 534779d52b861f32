#!/usr/bin/env bash
# The Panda lane of issues 40 and 41: the demo's spread over PPO seeds 0-4, then Table III's rows under the
# default reward and policy (ordered, 64-64), 3 PPO seeds each, ours first.  scripts/lanes/panda.sh WT MAIN
set -u
wt=$1; main=$2
bash "$main/scripts/demo_spread.sh" "$wt" "$main" "0 1 2 3 4"
# Table III's ours is the representation the package ships (the same recipe: dual-ae 8-d v, 1500 steps, seed
# 0, fp32, on data/panda.h5; test alignment 0.0421, Table III's own); the TCNs are trained there once
mkdir -p "$wt/results/reps/ours-1500"
[ -f "$wt/results/reps/ours-1500/model.safetensors" ] || cp "$main"/src/tpil/assets/ours-panda-1500/* "$wt/results/reps/ours-1500/"
# third-person first (ours against multi-view TCN, whose representation exists), then first-person (the
# single-view TCN is trained on the way): a session that ends part way leaves one whole comparison
runs="ours-tpv-ordered-w64:0 tcn-multi-tpv-ordered-w64:0 ours-tpv-ordered-w64:1 tcn-multi-tpv-ordered-w64:1"
runs="$runs ours-tpv-ordered-w64:2 tcn-multi-tpv-ordered-w64:2"
runs="$runs ours-fpv-ordered-w64:0 tcn-single-fpv-ordered-w64:0 ours-fpv-ordered-w64:1"
runs="$runs tcn-single-fpv-ordered-w64:1 ours-fpv-ordered-w64:2 tcn-single-fpv-ordered-w64:2"
bash "$main/scripts/lane_table.sh" "$wt" "$main" 3 "$runs" --policy-width 64 --imitation-steps 1500
