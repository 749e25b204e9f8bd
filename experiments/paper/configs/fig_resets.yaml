# Paper Fig. resets (section "Flexible replay buffer"): RC-SAC against SAC and
# against resetting the replay buffer or the networks at the switch; linear
# annealing over 200k steps, 2 seeds, curves smoothed with window 100.
title: "Fig. resets: RC-SAC, SAC, and resetting the buffer or the networks at the switch"
envs: [finger-spin, PullCubeToolMO-v1]
common: [seeds=2, algo=sac, anneal=linear, anneal_steps=200000]
# DM Control's r_aux on the scale of the paper's table (docs/dmc.md, "The action term").
per_family:
  dmc: [aux_formulation=normalized]
jobs:
  RC-SAC: [curriculum=rc]
  SAC: [curriculum=none]
  RC-SAC reset buffer: [curriculum=rc, reset_buffer=true]
  RC-SAC reset networks: [curriculum=rc, reset_networks=true]
metrics: [r_w_target, r_base]
smooth: 100
