#!/usr/bin/env bash
# The Fig. 5 lane of issue 41 under the default reward (ordered, 64-64): for N = 8, 16, 24, 40 training
# trajectories of data/panda-fig5.h5, ours 8-d v trained on the first N (1500 steps, seed 0, fp32), then
# PPO seed 0 from each of the test split's first 3 demonstrations, one run per call so that each run's
# JSON is committed as it lands.  scripts/lanes/fig5.sh WT MAIN
#
# N = 40 is the demonstration sweep's own experiment: its representation (results/demos/reps/
# ours-panda-fig5-1500) is ours trained by the same recipe on all 40 training trajectories, and its runs
# (results/demos-advance=furthest/ours-tpv-panda-fig5-traj_*-s0, the default recipe, PPO seed 0, 1e5 steps)
# are the same (representation, demonstration, seed); they are copied, not run twice.
#
# COUNTS (default "8 16 24 40") lets two lanes share the figure: each call first copies into its worktree
# the runs MAIN already holds, so the fig5.json it writes has every lane's points (a lane never trains
# another lane's count: give them disjoint COUNTS).  scripts/lanes/fig5.sh WT MAIN [COUNTS]
set -u
wt=$1; main=$2; counts=${3:-8 16 24 40}
py="$main/.venv/bin/python"
cd "$wt"
tag=ordered-w64
n40="results/fig5/reps/ours-n40-1500"
mkdir -p "$n40"
[ -f "$n40/model.safetensors" ] || cp -r "$main"/results/demos/reps/ours-panda-fig5-1500/. "$n40/"
for t in traj_0001 traj_0005 traj_0012; do
  d="results/fig5/ours-tpv-n40-$tag-$t-s0"
  mkdir -p "$d"
  [ -f "$d/imitate.json" ] || cp "$main/results/demos-advance=furthest/ours-tpv-panda-fig5-$t-s0/imitate.json" "$d/"
done
for n in $counts; do
  for k in 1 2 3; do
    for f in "$main"/results/fig5/ours-tpv-n*-$tag-traj_*-s0/imitate.json; do
      rel=${f#"$main"/}; [ -f "$rel" ] || { mkdir -p "$(dirname "$rel")"; cp "$f" "$rel"; }
    done
    PYTHONPATH="$wt/src" $py -m tpil.cli reproduce --table fig5 --data data/panda-fig5.h5 --steps 1500 \
      --policy-width 64 --fig5-trajectories "$n" --fig5-demos "$k" --seeds 0 --set threads=1 < /dev/null || continue
    (cd "$main" && mkdir -p results/fig5 && for _ in 1 2 3 4 5; do
       for f in "$wt"/results/fig5/ours-tpv-n$n-$tag-traj_*-s0/imitate.json \
                "$wt"/results/fig5/reps/ours-n$n-1500/{model.safetensors,config.json,train_summary.json,fingerprint.json,.tpil-output}; do
         rel=${f#"$wt"/}; mkdir -p "$(dirname "$rel")"; cp "$f" "$rel"; git add -f "$rel"
       done
       cp "$wt/results/fig5.json" results/fig5.json && git add -f results/fig5.json &&
         git commit -q -m "lane: Fig. 5, $n training trajectories, $k demonstration(s)" -- results/fig5.json results/fig5 &&
         break
       sleep 7
     done)
  done
done
