# Paper Fig. ms_weights: robustness to w_target in {0, 0.25, 0.5, 0.75} on
# ManiSkill3 (the four tasks) and MobileRobot, 3 seeds; the average reward
# is taken at w = 0.5 for every w_target, to make the runs comparable.
title: "Fig. ms_weights: success and average reward (at w = 0.5) against w_target"
envs: [PickCubeMO-v1, PullCubeMO-v1, PullCubeToolMO-v1, LiftPegUprightMO-v1, mobile-robot]
common: [seeds=3, "w_target=[0.0,0.25,0.5,0.75]"]
jobs:
  SAC: [algo=sac, curriculum=none]
  RC-SAC: [algo=sac, curriculum=rc]
  TD3: [algo=td3, curriculum=none]
  RC-TD3: [algo=td3, curriculum=rc]
metrics: [success_rate, r_w=0.5]
