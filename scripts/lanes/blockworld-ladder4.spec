# The block world's learnability ladder, fourth pass (issue 41): ours from 30 trajectories did not raise the
# ceiling (third pass), so the learner's levers on ours-1000's h+proprio at 1e5 steps, one at a time, PPO
# seed 0 first, then the base setting's seeds 1 and 2. Run by: scripts/lane_imitate.sh WT MAIN THIS_FILE
# OUT                                          REP                                 FLAGS
results/blockworld/ladder3/hp-ep150-1e5-s0   results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --episode-length 150 --seed 0
results/blockworld/ladder3/hp-1e5-s1         results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 1
results/blockworld/ladder3/hp-ns512-1e5-s0   results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --n-steps 512 --seed 0
results/blockworld/ladder3/hp-1e5-s2         results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 2
results/blockworld/ladder3/hp-ent01-1e5-s0   results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --ent-coef 0.01 --seed 0
