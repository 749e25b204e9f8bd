# Paper Fig. switch (section "Switching phases"): RC-SAC with each switch of
# section "autoswitch" against fixed switches at 250k, 500k and 1M steps and
# the SAC baseline; linear annealing to w_target 0.5 over 100k steps.
title: "Fig. switch: RC-SAC's switches on the DM Control tasks"
envs: [pendulum-swingup, walker-run, walker-walk, cheetah-run, reacher-easy, reacher-hard,
       finger-spin, finger-turn-easy, finger-turn-hard, ball_in_cup-catch, fish-upright,
       fish-swim]
common: [seeds=3, algo=sac, w_target=0.5, anneal=linear, anneal_steps=100000]
# DM Control's r_aux on the scale of the paper's table (docs/dmc.md, "The action term").
per_family:
  dmc: [aux_formulation=normalized]
jobs:
  convergence: [switch=convergence]
  actor_fit: [switch=actor_fit]
  base_reward: [switch=base_reward]
  fixed-250k: [switch=fixed, t_fixed=250000]
  fixed-500k: [switch=fixed, t_fixed=500000]
  fixed-1000k: [switch=fixed, t_fixed=1000000]
  SAC: [curriculum=none]
metrics: [r_base, r_w_target]
