- from_chunk: 0
  started_utc: '2026-12-25T02:22:49+00:00'
  python: 3.12.3
  packages:
    jax: 0.11.2
    jaxlib: 0.11.2
    jax-cuda13-plugin: 0.11.2
    flax: 0.12.10
    optax: 0.2.8
    orbax-checkpoint: 0.12.4
    numpy: 2.5.2
    mujoco: 4.0.1
    mujoco-mjx: 3.17.0
    dm_control: 1.0.52
    torch: 2.11.0
  devices:
  - 'gpu: NVIDIA H100 80GB HBM3'
  host:
    machine: x86_64
    cpu_count: 16
    cpus_usable: 16
    system: linux
