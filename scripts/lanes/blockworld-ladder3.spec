# The block world's learnability ladder, third pass (issue 41): does a representation trained on 30
# trajectories (data/blockworld-30.h5, 24 train / 6 test; the same recipe as ours-1000) raise the env-reward
# ceiling that ours-1000 (8 trajectories) levels off at (0.77 at 2e5)? PPO seeds 0-2 on it, then on ours-1000.
# Run by: scripts/lanes/blockworld-bw30.sh WT MAIN
# OUT                                          REP                                 FLAGS
results/blockworld/ladder3/bw30-hp-1e5-s0    results/blockworld/reps/ours-bw30-1000 --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
results/blockworld/ladder3/bw30-hp-1e5-s1    results/blockworld/reps/ours-bw30-1000 --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 1
results/blockworld/ladder3/hp-1e5-s1         results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 1
results/blockworld/ladder3/bw30-hp-1e5-s2    results/blockworld/reps/ours-bw30-1000 --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 2
results/blockworld/ladder3/hp-1e5-s2         results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 2
