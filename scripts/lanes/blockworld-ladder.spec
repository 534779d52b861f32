# The block world's learnability ladder, second pass (issue 41): PPO on the env's own dense reward from ours'
# h (results/blockworld/reps/ours-1000: ours 8-d v, 1000 steps, camera jitter 4), one lever at a time, PPO
# seed 0 first; the paper's budget is 5e4 env steps. Run by: scripts/lane_imitate.sh WT MAIN THIS_FILE
# OUT                                                 REP                              FLAGS
results/blockworld/ladder2/hp-fs4-s0       results/blockworld/reps/ours-1000 --reward env --obs h+proprio --frame-stack 4 --policy-width 64 --steps 50000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/hp-s0           results/blockworld/reps/ours-1000 --reward env --obs h+proprio --policy-width 64 --steps 50000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/h-fs4-s0        results/blockworld/reps/ours-1000 --reward env --obs h --frame-stack 4 --policy-width 64 --steps 50000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/hp-fs4-1e5-s0   results/blockworld/reps/ours-1000 --reward env --obs h+proprio --frame-stack 4 --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/hp-1e5-s0       results/blockworld/reps/ours-1000 --reward env --obs h+proprio --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/hp-lr1e3-s0     results/blockworld/reps/ours-1000 --reward env --obs h+proprio --policy-width 64 --steps 50000 --learning-rate 0.001 --eval-episodes 40 --seed 0
results/blockworld/ladder2/h-s0            results/blockworld/reps/ours-1000 --reward env --obs h --policy-width 64 --steps 50000 --eval-episodes 40 --seed 0
results/blockworld/ladder2/hp-2e5-s0         results/blockworld/reps/ours-1000 --reward env --obs h+proprio --policy-width 64 --steps 200000 --eval-episodes 40 --seed 0
