- from_chunk: 0
  started_utc: '2026-12-25T15:08:36+00:00'
  python: 3.11.7
  packages:
    jax: 0.10.2
    jaxlib: 0.10.2
    flax: 0.12.8
    optax: 0.2.9
    orbax-checkpoint: 0.12.13
    numpy: 2.4.6
    mujoco: 4.0.1
    mujoco-mjx: 3.17.0
    dm_control: 1.0.52
    mani_skill: 3.0.1
    sapien: 3.0.3
    torch: 2.13.0+cpu
  devices:
  - 'cpu: cpu'
  host:
    machine: x86_64
    cpu: AMD EPYC (family 25, model 1; avx2)
    cpu_count: 2
    cpus_usable: 2
    system: linux
