# rcjax defaults. `null` means "the environment family's paper default"
# (SPEC section 1 table, envs/families.py). Any leaf
# hyper-parameter may be a list, e.g. w_target=[0.25,0.5,0.75]: each list is a
# sweep axis, and all runs (seeds x lists) train in one vmapped program.

env: walker-run            # see `envs.names()`
algo: sac                  # sac | td3
curriculum: rc             # rc (two-stage) | none (baseline: w = w_target from step 0) | [rc,none] (both, side by side in one program)
switch: convergence        # fixed | actor_fit | base_reward | convergence
anneal: linear             # step | linear | cosine
anneal_steps: 200000       # T_ann, env steps
w_target: null             # target weight of r_aux, in [0, 1); list = sweep
seeds: 1                   # how many seeds (vmapped)
seed: 0                    # first seed
total_steps: null          # env steps per run
physics: mujoco            # DM Control: mujoco (MuJoCo C on the host, dm_control's dynamics) | fast (MJX, line search capped) | faithful (MJX, dm_control's settings); docs/dmc.md
physics_workers: null      # physics=mujoco: host processes stepping the envs (null: one per core); never changes a result
aux_formulation: printed   # DM Control r_aux: printed (-sum |a_i|, the appendix) | normalized (1 - mean |a_i|, the scale of the paper's table); docs/dmc.md
reward_formulation: outcome_outside  # mobile-robot: outcome_outside (r_g outside the curriculum) | outcome_in_base (ablation)

# Switch criteria (SPEC section 1)
t_fixed: 500000
gamma_fit: -50.0
m_fit: 20
gamma_rbase: 0.5
eps_slope: 0.001
m_slope: 10
baseline_factor: 1.5
smooth_window: 20
slope_window: 75

# Ablations at the switch
reset_buffer: false
reset_networks: false

# Learner (paper appendix)
hidden: [256, 256]
matmul_dtype: float32      # float32 | bfloat16: the networks' compute dtype (params, losses and buffer stay float32)
batch_size: null
buffer_capacity: 1000000
replay_ratio: null         # gradient steps per env step
chunk_steps: 1000          # env steps per chunk (then chunk_steps * replay_ratio updates)
prefill_steps: 10000       # uniform-random steps before learning (the switch's baseline)
gamma: 0.99
tau: null                  # target <- tau * target + (1 - tau) * online
lr_actor: 3.0e-4
lr_critic: 3.0e-4
lr_alpha: 3.0e-4           # SAC
alpha_init: 1.0            # SAC
policy_delay: 2            # TD3
target_noise: 0.2          # TD3
noise_clip: 0.5            # TD3
expl_noise_start: null     # TD3 exploration sigma, annealed linearly ...
expl_noise_end: null       # ... to this value ...
expl_noise_steps: null     # ... over these env steps (0: constant)
reset_pool: null           # fresh initial states per refill of the pool (null: enough for reset_every chunks)
reset_every: null          # chunks between refills (null: the env family's; DM Control 10, others 1)

# Running
run_dir: runs/${env}/${now:%Y%m%d-%H%M%S}
resume: null               # a run_dir to continue from its last checkpoint
checkpoint_every: 50       # chunks; also written on Ctrl-C and at the end
chunks_per_call: 1         # chunks per compiled call (host sees only their boundaries)
devices: 1                 # 1, N or all: shard the runs over that many local devices
compile_cache: ~/.cache/rcjax/jax  # JAX's persistent compilation cache (null: none)
tensorboard: true
progress: true

hydra:
  run:
    dir: ${rcjax_run_dir:${resume},${run_dir}}
  sweep:
    dir: multirun/${now:%Y%m%d-%H%M%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  # A resume writes its own record beside the first run's instead of over it.
  output_subdir: ${rcjax_hydra_subdir:${resume},${now:%Y%m%d-%H%M%S}}
