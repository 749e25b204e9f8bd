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
# The paper's Table average_rewards (r_w_target, mean ± std over 3 seeds, the
# last 50k of 2M steps; w_target 0.5 on DM Control, 0.25 on ManiSkill3, 0.75
# on MobileRobot), printed beside this report's cells.
paper:
  metric: r_w_target
  w_target: {mobile-robot: 0.75}
  values:
    finger-turn-easy: {TD3: 0.56 ± 0.05, RC-TD3: 0.49 ± 0.02, SAC: 0.71 ± 0.04, RC-SAC: 0.65 ± 0.05}
    reacher-hard: {TD3: 0.76 ± 0.13, RC-TD3: 0.82 ± 0.15, SAC: 0.90 ± 0.01, RC-SAC: 0.91 ± 0.01}
    reacher-easy: {TD3: 0.91 ± 0.02, RC-TD3: 0.92 ± 0.01, SAC: 0.92 ± 0.01, RC-SAC: 0.91 ± 0.02}
    pendulum-swingup: {TD3: 0.49 ± 0.01, RC-TD3: 0.53 ± 0.04, SAC: 0.49 ± 0.01, RC-SAC: 0.56 ± 0.06}
    fish-upright: {TD3: 0.76 ± 0.03, RC-TD3: 0.79 ± 0.07, SAC: 0.77 ± 0.03, RC-SAC: 0.77 ± 0.06}
    fish-swim: {TD3: 0.51 ± 0.01, RC-TD3: 0.38 ± 0.22, SAC: 0.47 ± 0.01, RC-SAC: 0.48 ± 0.02}
    finger-turn-hard: {TD3: 0.37 ± 0.20, RC-TD3: 0.35 ± 0.25, SAC: 0.54 ± 0.09, RC-SAC: 0.56 ± 0.04}
    walker-run: {TD3: 0.47 ± 0.00, RC-TD3: 0.62 ± 0.00, SAC: 0.45 ± 0.00, RC-SAC: 0.57 ± 0.04}
    walker-walk: {TD3: 0.85 ± 0.01, RC-TD3: 0.86 ± 0.01, SAC: 0.81 ± 0.04, RC-SAC: 0.84 ± 0.02}
    cheetah-run: {TD3: 0.46 ± 0.00, RC-TD3: 0.46 ± 0.00, SAC: 0.42 ± 0.00, RC-SAC: 0.62 ± 0.01}
    ball_in_cup-catch: {TD3: 0.83 ± 0.19, RC-TD3: 0.94 ± 0.00, SAC: 0.92 ± 0.00, RC-SAC: 0.92 ± 0.00}
    finger-spin: {TD3: 0.46 ± 0.00, RC-TD3: 0.77 ± 0.05, SAC: 0.44 ± 0.00, RC-SAC: 0.83 ± 0.00}
    mobile-robot: {TD3: 0.21 ± 0.01, RC-TD3: 0.15 ± 0.14, SAC: 0.12 ± 0.15, RC-SAC: 0.20 ± 0.00}
    PullCubeToolMO-v1: {TD3: -0.02 ± 0.00, RC-TD3: 0.23 ± 0.00, SAC: 0.00 ± 0.00, RC-SAC: 0.29 ± 0.01}
    PullCubeMO-v1: {TD3: 0.26 ± 0.01, RC-TD3: 0.21 ± 0.05, SAC: 0.41 ± 0.01, RC-SAC: 0.37 ± 0.04}
    PickCubeMO-v1: {TD3: 0.31 ± 0.00, RC-TD3: 0.29 ± 0.01, SAC: 0.33 ± 0.00, RC-SAC: 0.32 ± 0.00}
    LiftPegUprightMO-v1: {TD3: 0.36 ± 0.27, RC-TD3: 0.43 ± 0.26, SAC: 0.60 ± 0.22, RC-SAC: 0.65 ± 0.06}
