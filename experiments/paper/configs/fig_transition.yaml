# Paper Fig. transition (section "Annealing"): instant switch against linear
# and cosine annealing of w to w_target 0.5 over 50k, 100k and 200k steps,
# for RC-SAC and RC-TD3 (convergence switch).
title: "Fig. transition: annealing schedules of w, RC-SAC and RC-TD3"
envs: [pendulum-swingup, walker-run, walker-walk, cheetah-run, reacher-easy, reacher-hard,
       finger-spin, finger-turn-easy, finger-turn-hard, ball_in_cup-catch, fish-upright,
       fish-swim]
common: [seeds=3, w_target=0.5, switch=convergence]
# DM Control's r_aux on the scale of the paper's table (docs/dmc.md, "The action term").
per_family:
  dmc: [aux_formulation=normalized]
jobs:
  RC-SAC step: [algo=sac, anneal=step]
  RC-SAC linear-50k: [algo=sac, anneal=linear, anneal_steps=50000]
  RC-SAC linear-100k: [algo=sac, anneal=linear, anneal_steps=100000]
  RC-SAC linear-200k: [algo=sac, anneal=linear, anneal_steps=200000]
  RC-SAC cosine-50k: [algo=sac, anneal=cosine, anneal_steps=50000]
  RC-SAC cosine-100k: [algo=sac, anneal=cosine, anneal_steps=100000]
  RC-SAC cosine-200k: [algo=sac, anneal=cosine, anneal_steps=200000]
  RC-TD3 step: [algo=td3, anneal=step]
  RC-TD3 linear-50k: [algo=td3, anneal=linear, anneal_steps=50000]
  RC-TD3 linear-100k: [algo=td3, anneal=linear, anneal_steps=100000]
  RC-TD3 linear-200k: [algo=td3, anneal=linear, anneal_steps=200000]
  RC-TD3 cosine-50k: [algo=td3, anneal=cosine, anneal_steps=50000]
  RC-TD3 cosine-100k: [algo=td3, anneal=cosine, anneal_steps=100000]
  RC-TD3 cosine-200k: [algo=td3, anneal=cosine, anneal_steps=200000]
metrics: [r_base, r_w_target]
