"""Run under XLA_FLAGS=--xla_force_host_platform_device_count=4 by test_sharding.py:
trains 4 runs sharded over 4 CPU devices and on one device; prints JSON."""

import json
import sys

import jax
import numpy as np

import envs
from rcjax.config import local_devices, resolve
from rcjax.defaults import flat_defaults
from rcjax.trainer import Runner


def main():
    exp = resolve(flat_defaults(
        env="probe-two-step", hidden=[16, 16], batch_size=16, buffer_capacity=1000,
        chunk_steps=100, prefill_steps=100, total_steps=400, seeds=2, w_target=[0.2, 0.6]))
    env = envs.make(exp.env_name)
    out = {"devices": len(jax.devices())}
    states = {}
    for name, devices in (("one", local_devices(1)), ("all", local_devices("all"))):
        runner = Runner(exp.train, env, devices=devices)
        ts = runner.init(exp.hparams, exp.keys())
        for c in range(4):
            ts, _ = runner.step(exp.hparams, ts, c)
        states[name] = ts
        leaf = jax.tree.leaves(ts.agent)[0]
        out[f"{name}_shards"] = len(leaf.sharding.device_set)
    def as_f64(x):  # bool and integer leaves too (the buffer's `terminated` is bool)
        return np.asarray(x).astype(np.float64)

    diffs = [float(np.max(np.abs(as_f64(a) - as_f64(b)))) if a.size else 0.0
             for a, b in zip(jax.tree.leaves(states["one"]), jax.tree.leaves(states["all"]))]
    out["max_abs_diff"] = max(diffs)
    out["identical"] = all(d == 0.0 for d in diffs)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
