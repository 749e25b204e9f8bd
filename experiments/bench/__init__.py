"""Benchmarks: env steps/s, agent-steps/s against Brax SAC, the compute floor,
and how their results are recorded (``records``)."""
