# The block world's ladder, fifth pass (issue 41): ours trained 3x longer (3000 steps, the same recipe and
# data as ours-1000) against the learner's levers on ours-1000, h+proprio, 1e5 steps.
# Run by: scripts/lanes/blockworld-rep3000.sh WT MAIN
# OUT                                          REP                                 FLAGS
results/blockworld/ladder3/rep3000-hp-1e5-s0 results/blockworld/reps/ours-3000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
results/blockworld/ladder3/hp-1e5-s2         results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 2
results/blockworld/ladder3/hp-ns512-1e5-s0   results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --n-steps 512 --seed 0
results/blockworld/ladder3/rep3000-hp-1e5-s1 results/blockworld/reps/ours-3000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 1
results/blockworld/ladder3/hp-ent01-1e5-s0   results/blockworld/reps/ours-1000      --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --ent-coef 0.01 --seed 0
