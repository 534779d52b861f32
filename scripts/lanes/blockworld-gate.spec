# The block world's gate (issue 41): ordered's pointer raced to the demonstration's end at the calibrated
# gate (xi_r 0.041 at quantile 0.2, every window frame passes; Table III's ours-tpv seed 0: 0.00, learned
# return above the expert's). docs/imitation.md's advice for a gate below 0.5 is a stricter quantile or
# --xi-quantile auto; both are tried here on a demonstration Table III does not use (data/blockworld-30.h5's
# test trajectory traj_0010, a trajectory ours-1000 never saw), ours-1000, h+proprio (the env's default),
# 64-64, 1e5 steps, seed 0.  Run by: scripts/lane_imitate.sh WT MAIN scripts/lanes/blockworld-gate.spec
# OUT                                          REP                              FLAGS
results/blockworld/gate41/ordered-q05-traj_0010-s0  results/blockworld/reps/ours-1000  --data data/blockworld-30.h5 --demo-traj traj_0010 --reward ordered --xi-quantile 0.5 --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
# stopped after its first attempt this session, for Fig. 5: results/blockworld/gate41/ordered-auto-traj_0010-s0 results/blockworld/reps/ours-1000  --data data/blockworld-30.h5 --demo-traj traj_0010 --reward ordered --xi-quantile auto --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
# the paper's h-only observation at 1e5 (both exploited too: 0.02, 0.01)
results/blockworld/gate41/ordered-h-traj_0010-s0     results/blockworld/reps/ours-1000  --data data/blockworld-30.h5 --demo-traj traj_0010 --reward ordered --obs h --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
results/blockworld/gate41/progress-h-traj_0010-s0    results/blockworld/reps/ours-1000  --data data/blockworld-30.h5 --demo-traj traj_0010 --reward progress --obs h --policy-width 64 --steps 100000 --eval-episodes 40 --seed 0
