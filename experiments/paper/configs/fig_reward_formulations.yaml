# Paper appendix Fig. "reward formulations" (MobileRobot): the sparse outcome
# reward outside the curriculum (rcjax's default) against inside r_base;
# 3 seeds, curves smoothed with window 200.
title: "Appendix fig.: MobileRobot's reward formulations, SAC and RC-SAC"
envs: [mobile-robot]
common: [seeds=3, algo=sac]
jobs:
  RC-SAC outcome_outside: [curriculum=rc, reward_formulation=outcome_outside]
  RC-SAC outcome_in_base: [curriculum=rc, reward_formulation=outcome_in_base]
  SAC outcome_outside: [curriculum=none, reward_formulation=outcome_outside]
  SAC outcome_in_base: [curriculum=none, reward_formulation=outcome_in_base]
metrics: [success_rate, r_w_target]
smooth: 200
