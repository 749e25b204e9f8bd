# Paper Fig. 1 (rc_improve) and appendix Table "average_rewards": the
# baselines SAC and TD3 (w = w_target from step 0) against RC-SAC and RC-TD3,
# with the defaults of the paper's appendix (convergence switch, linear
# annealing over 200k steps), 3 seeds, the mean over the last 50k steps.
# The appendix table is this report's SAC and RC-SAC columns (its
# MobileRobot row is w_target 0.75).
title: "Fig. 1 and Table average_rewards: SAC, RC-SAC, TD3, RC-TD3 on every task"
envs: [pendulum-swingup, walker-run, walker-walk, cheetah-run, reacher-easy, reacher-hard,
       finger-spin, finger-turn-easy, finger-turn-hard, ball_in_cup-catch, fish-upright,
       fish-swim, mobile-robot, PickCubeMO-v1, PullCubeMO-v1, PullCubeToolMO-v1,
       LiftPegUprightMO-v1]
common: [seeds=3]
per_env:
  mobile-robot: ["w_target=[0.25,0.5,0.75]"]
# DM Control's r_aux on the scale of the paper's table (docs/dmc.md, "The action term").
per_family:
  dmc: [aux_formulation=normalized]
jobs:
  SAC: [algo=sac, curriculum=none]
  RC-SAC: [algo=sac, curriculum=rc]
  TD3: [algo=td3, curriculum=none]
  RC-TD3: [algo=td3, curriculum=rc]
metrics: [r_base, success_rate, r_w_target]
