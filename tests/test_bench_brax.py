"""The Brax SAC peer benchmark (issue 6): the adapter, the JAX shim and a tiny
end-to-end measurement, on CPU."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments.bench import bench_brax_sac as bb


def test_device_put_replicated_shim_layout():
    tree = {"a": jnp.arange(3.0), "b": (jnp.float32(2.0), jnp.zeros((2, 2), jnp.int32))}
    out = bb._device_put_replicated(tree, jax.local_devices()[:1])
    assert out["a"].shape == (1, 3) and out["b"][0].shape == (1,) and out["b"][1].shape == (1, 2, 2)
    np.testing.assert_array_equal(out["a"][0], tree["a"])
    assert out["b"][1].dtype == jnp.int32
    # Brax's _unpmap reads the first addressable shard and squeezes the device axis.
    np.testing.assert_array_equal(out["a"].addressable_shards[0].data.squeeze(0), tree["a"])


def test_jax_compat_installs_only_when_missing_and_restores():
    had = hasattr(jax, "device_put_replicated")
    with bb.jax_compat() as shimmed:
        assert hasattr(jax, "device_put_replicated")
        assert ("jax.device_put_replicated" in shimmed) == (not had)
    assert hasattr(jax, "device_put_replicated") == had


def test_adapter_is_a_brax_env_and_matches_our_env():
    brax_envs, _, _ = bb._brax()
    ours = envs.make("pendulum-swingup")
    adapter = bb.make_adapter(ours)
    assert isinstance(adapter, brax_envs.Env)
    assert adapter.observation_size == ours.observation_size
    assert adapter.action_size == ours.action_size
    key = jax.random.PRNGKey(3)
    s, b = jax.jit(ours.reset)(key), jax.jit(adapter.reset)(key)
    assert isinstance(b, brax_envs.State)
    np.testing.assert_array_equal(s.obs, b.obs)
    assert float(b.reward) == 0.0 and float(b.done) == 0.0
    step_ours, step_adapter = jax.jit(ours.step), jax.jit(adapter.step)
    actions = jax.random.uniform(jax.random.PRNGKey(1), (3, ours.action_size), minval=-1, maxval=1)
    for a in actions:
        s, b = step_ours(s, a), step_adapter(b, a)
        np.testing.assert_array_equal(s.obs, b.obs)
        assert float(b.reward) == float(s.r_base + s.r_outcome)
        assert float(b.done) == float(s.terminated)
        assert int(b.pipeline_state.t) == int(s.t)


def test_adapter_under_brax_training_wrappers():
    """What sac.train does to the env: Vmap + Episode + AutoReset wrappers."""
    brax_envs, _, _ = bb._brax()
    # Truncation: 3-step episodes that never terminate; reward 1 per step.
    ours = envs.make("probe-constant", terminal=False, episode_length=3)
    env = brax_envs.training.wrap(bb.make_adapter(ours), episode_length=3, action_repeat=1)
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 1))
    for k in ("steps", "truncation", "first_pipeline_state", "first_obs"):
        assert k in state.info
    step = jax.jit(env.step)
    a = jnp.zeros((1, 1))
    dones, truncs = [], []
    for _ in range(4):
        state = step(state, a)
        dones.append(float(state.done[0]))
        truncs.append(float(state.info["truncation"][0]))
        assert float(state.reward[0]) == 1.0
    assert dones == [0.0, 0.0, 1.0, 0.0] and truncs == [0.0, 0.0, 1.0, 0.0]
    # After the time limit Brax's auto-reset restored the first state (t back to 1).
    assert int(state.pipeline_state.t[0]) == 1
    # Termination: done without truncation.
    env = brax_envs.training.wrap(bb.make_adapter(envs.make("probe-action")), episode_length=1,
                                  action_repeat=1)
    state = jax.jit(env.step)(jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 1)),
                              jnp.full((1, 1), 0.5))
    assert float(state.done[0]) == 1.0 and float(state.info["truncation"][0]) == 0.0
    assert float(state.reward[0]) == 0.5


def test_measure_brax_smoke():
    had = hasattr(jax, "device_put_replicated")
    r = bb.measure_brax("probe-action", 200, min_replay=128, epoch_steps=100)
    assert hasattr(jax, "device_put_replicated") == had
    assert r["runs"] == 1 and r["num_envs"] == 1 and r["batch_size"] == 128
    assert r["grad_updates_per_step"] == 1 and r["grad_steps_per_env_step"] == 1.0
    assert r["env_steps_per_epoch"] == 100 and r["timed_env_steps"] == 100
    for k in ("compile_s", "steady_s", "agent_steps_per_s", "agent_steps_per_s_incl_eval"):
        assert math.isfinite(r[k]) and r[k] > 0, (k, r[k])
    assert r["compile_s"] >= r["first_epoch_s"]  # epoch 1 (compile) is reported apart
    s = r["brax_settings"]
    assert (s["learning_rate"], s["discounting"], s["tau"], s["max_replay_size"]) == (
        3e-4, 0.99, 0.005, 1_000_000)
    assert s["num_timesteps"] == 128 + 2 * 100 and s["num_evals"] == 3
    assert r["device"]
