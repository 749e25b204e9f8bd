"""``physics="mujoco"`` (envs/dmc/native.py) against dm_control itself (CPU).

For every task: from dm_control's reset with the seed our key gives, both
step the same action sequence (uniform random, then bang-bang, then out of
the control range), late in an episode so that it crosses the time limit,
then both reset with a second key and go on. MuJoCo's whole state (time,
qpos, qvel, act, warm start) must equal dm_control's bit for bit at every
step, the observation and reward to float32 precision, and the time limit
must truncate exactly where dm_control's does. The comparison hooks
(``state_from_physics``, ``observe``, ``rewards``) are checked on dm_control's
states. Then: vmapped == one by one, the thread count changes nothing, keys
give their own starts, and bad values fail with one line.
"""

from __future__ import annotations

import csv
import functools
import os
import signal
import subprocess
import sys
import tempfile
import time

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

pytest.importorskip("dm_control")
from cli_run import cli, stop_midway  # noqa: E402
from dm_control import suite  # noqa: E402

import envs  # noqa: E402
from envs.dmc.native import STATE_SPEC, HostSim, from_words, reset_seed  # noqa: E402
from envs.host import HostEnvError  # noqa: E402

TASKS = [n for n in envs.names() if envs.family(n) == "dmc"]
LEG = 150  # steps before and after the episode boundary
START_T = 1000 - LEG  # both start this late in their episode
OBS_TOL = dict(rtol=2e-6, atol=2e-6)  # float32 copies of dm_control's float64 values
REWARD_TOL = dict(rtol=1e-5, atol=1e-6)  # dm_control's reward formulas, in float32


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _flat(obs) -> np.ndarray:
    return np.concatenate([np.ravel(np.asarray(v, np.float64)) for v in obs.values()])


def _dm_state(physics) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(physics.model.ptr, STATE_SPEC))
    mujoco.mj_getState(physics.model.ptr, physics.data.ptr, out, STATE_SPEC)
    return out


def _actions(rng, n: int, size: int) -> np.ndarray:
    """Uniform random, then bang-bang (+-1, switching every few steps), then
    beyond the control range (MuJoCo clamps it, as for dm_control)."""
    third = n // 3
    uniform = rng.uniform(-1, 1, (third, size))
    t = np.arange(third)[:, None]
    bang = np.sign(np.sin(t / 4.0 + np.arange(size)[None])) + 0.0
    wide = rng.uniform(-2, 2, (n - 2 * third, size))
    return np.concatenate([uniform, bang, wide]).astype(np.float32)


@functools.cache
def _compiled(name: str, workers: int | None = None):
    env = envs.make(name, physics="mujoco", workers=workers)

    def rollout(state, actions):
        def body(s, a):
            s = env.step(s, a)
            return s, (s.data.physics.state, s.obs, s.r_base, s.r_aux, s.truncated, s.t)

        return jax.lax.scan(body, state, actions)

    return env, jax.jit(env.reset), jax.jit(rollout)


@pytest.mark.parametrize("name", TASKS)
def test_steps_as_dm_control_across_an_episode_boundary(name):
    env, reset, rollout = _compiled(name)
    keys = jax.random.split(jax.random.PRNGKey(11), 2)
    seeds = [int(reset_seed(k)) for k in keys]
    dm = suite.load(env.domain, env.task, task_kwargs={"random": seeds[0]})
    rng = np.random.default_rng(0)
    actions = _actions(rng, 2 * LEG, env.action_size)

    state = reset(keys[0]).replace(t=jnp.asarray(START_T, jnp.int32))
    ts = dm.reset()
    dm._step_count = START_T
    err = {"state": 0.0, "obs": 0.0, "reward": 0.0}
    for leg in range(2):
        # The reset: bit for bit dm_control's for that seed.
        np.testing.assert_array_equal(env.mujoco_state(state), _dm_state(dm.physics))
        np.testing.assert_allclose(np.asarray(state.obs), _flat(ts.observation), **OBS_TOL)
        acts = actions[leg * LEG:(leg + 1) * LEG]
        state, (words, obs, r_base, r_aux, truncated, t) = rollout(state, jnp.asarray(acts))
        words = from_words(np.asarray(words))  # [LEG, nstate] float64
        obs, r_base, r_aux = (np.asarray(x, np.float64) for x in (obs, r_base, r_aux))
        for i, a in enumerate(acts):
            ts = dm.step(a.astype(np.float64))
            want = _dm_state(dm.physics)
            err["state"] = max(err["state"], np.abs(words[i] - want).max())
            np.testing.assert_array_equal(words[i], want, err_msg=f"{name}: step {i}")
            np.testing.assert_allclose(obs[i], _flat(ts.observation), **OBS_TOL,
                                       err_msg=f"{name}: step {i}")
            np.testing.assert_allclose(r_base[i], ts.reward, **REWARD_TOL)
            err["obs"] = max(err["obs"], np.abs(obs[i] - _flat(ts.observation)).max())
            err["reward"] = max(err["reward"], abs(float(r_base[i]) - ts.reward))
            if i == 5:  # the hooks on dm_control's own state
                hooked = env.state_from_physics(dm.physics)
                np.testing.assert_array_equal(env.mujoco_state(hooked), want)
                np.testing.assert_allclose(env.observe(hooked), _flat(ts.observation),
                                           **OBS_TOL)
                rb, ra = env.rewards(hooked, jnp.asarray(a))
                np.testing.assert_allclose(rb, ts.reward, **REWARD_TOL)
                assert int(hooked.t) == i + 1  # from the physics time
            # Truncation where dm_control's episode ends (discount 1: a time limit).
            assert bool(truncated[i]) == ts.last(), (name, i)
            assert not ts.last() or ts.discount == 1.0
        np.testing.assert_allclose(r_aux, -np.minimum(np.abs(acts), 1).sum(-1), rtol=1e-6)
        if leg == 0:
            assert bool(truncated[-1]) and int(t[-1]) == 1000
            state = reset(keys[1])
            dm.task._random = np.random.RandomState(seeds[1])
            ts = dm.reset()
    print(f"{name}: max |state - dm_control| {err['state']:.1e}, |obs| {err['obs']:.1e}, "
          f"|reward| {err['reward']:.1e} over {2 * LEG} steps")


def test_resets_are_dm_controls_for_fresh_seeds_and_keys_give_their_own():
    env, _, _ = _compiled("finger-turn-hard")  # rejection sampling and a target per episode
    keys = jax.random.split(jax.random.PRNGKey(5), 4)
    states = jax.jit(jax.vmap(env.reset))(keys)
    chex.assert_shape(states.obs, (4, env.observation_size))
    for i, k in enumerate(keys):
        dm = suite.load(env.domain, env.task, task_kwargs={"random": int(reset_seed(k))})
        ts = dm.reset()
        np.testing.assert_array_equal(env.mujoco_state(states)[i], _dm_state(dm.physics))
        np.testing.assert_allclose(states.data.task["target"][i],
                                   dm.physics.named.model.site_pos["target", ["x", "z"]],
                                   rtol=1e-6)
        np.testing.assert_allclose(states.obs[i], _flat(ts.observation), **OBS_TOL)
    assert len({tuple(q) for q in env.qpos(states).round(9)}) == 4
    again = jax.jit(env.reset)(keys[2])
    np.testing.assert_array_equal(env.mujoco_state(again), env.mujoco_state(states)[2])


@pytest.mark.parametrize("name", ["walker-run", "reacher-hard"])
def test_vmapped_equals_one_by_one_whatever_the_worker_count(name):
    keys = jax.random.split(jax.random.PRNGKey(2), 6)
    actions = jnp.asarray(_actions(np.random.default_rng(1), 12, envs.make(
        name, physics="mujoco", workers=1).action_size))
    results = {}
    for workers in (1, 3):
        env, reset, rollout = _compiled(name, workers)
        batched = jax.jit(jax.vmap(rollout, in_axes=(0, None)))
        final, trace = batched(jax.vmap(reset)(keys), actions)
        results[workers] = (env.mujoco_state(final), np.asarray(trace[1]))
    env, reset, rollout = _compiled(name, 1)
    for i, k in enumerate(keys):
        final, trace = rollout(reset(k), actions)
        np.testing.assert_array_equal(env.mujoco_state(final), results[1][0][i])
        np.testing.assert_array_equal(np.asarray(trace[1]), results[1][1][i])
    for a, b in zip(results[1], results[3]):
        np.testing.assert_array_equal(a, b)


def test_bad_values_fail_with_one_line():
    with pytest.raises(ValueError, match=r"physics_workers=0 must be an integer >= 1"):
        envs.make("walker-run", physics="mujoco", workers=0)
    env = envs.make("walker-run", physics="mujoco", workers=1)
    state = env.reset(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match=r"action has shape \(5,\), expected \(6,\)"):
        env.step(state, jnp.zeros(5))


# ------------------------------------------------------------------ the trainer

TINY = ["env=walker-run", "physics=mujoco", "seeds=2", "hidden=[16]", "batch_size=16",
        "buffer_capacity=2000", "chunk_steps=100", "prefill_steps=200", "progress=false",
        "compile_cache=null", "tensorboard=false"]


def test_trains_and_resumes_exactly_whatever_the_worker_count(tmp_path):
    whole = cli(*TINY, "total_steps=500", "physics_workers=1", f"run_dir={tmp_path / 'a'}")
    assert whole.returncode == 0, whole.stderr
    first = cli(*TINY, "total_steps=300", "physics_workers=2", f"run_dir={tmp_path / 'b'}")
    assert first.returncode == 0, first.stderr
    rest = cli(f"resume={tmp_path / 'b'}", "total_steps=500", "physics_workers=1")
    assert rest.returncode == 0, rest.stderr
    a, b = (read_csv(tmp_path / d / "metrics.csv") for d in "ab")
    assert len(a) == 5 * 2 and [r["step"] for r in a] == [r["step"] for r in b]
    assert a == b
    assert {r["seed"] for r in a} == {"0", "1"}
    by_seed = {s: [r["r_base"] for r in a if r["seed"] == s] for s in "01"}
    assert by_seed["0"] != by_seed["1"]  # each seed its own episodes
    assert all(r["r_base"] != "nan" for r in a)


@pytest.mark.parametrize("args, message", [
    (["physics_workers=0"], "physics_workers=0 must be an integer >= 1"),
    (["physics=fast", "physics_workers=2"], "physics_workers=2 applies to physics=mujoco only"),
    (["devices=2"], "devices=2 is not supported with physics=mujoco"),
])
def test_bad_settings_fail_with_one_line(tmp_path, args, message):
    two_cpus = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    out = cli(*TINY, *args, "total_steps=300", f"run_dir={tmp_path / 'x'}", XLA_FLAGS=two_cpus)
    assert out.returncode == 2
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_a_dead_worker_is_one_clear_error():
    env = envs.make("cheetah-run", physics="mujoco", workers=2)
    sim = env.sim
    sim._start(2)
    victim = sim._procs[1].proc
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    with pytest.raises(HostEnvError, match=r"physics=mujoco worker 1 \(cheetah-run, pid \d+\) "
                                           r"died \(exit code -9\)"):
        sim._call(sim._procs, [("step", (0, 0))] * 2)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_workers_outlive_a_stop_signal(signum):
    # A terminal's Ctrl-C and a scheduler's SIGTERM reach the whole process
    # group; the trainer's first one means "finish the chunk and checkpoint".
    env = envs.make("cheetah-run", physics="mujoco", workers=2)
    # Its own workers: the cached ones are other tests' (one kills a worker).
    sim = HostSim(env.domain, env.task, env.fields, env.port.task_param_shapes,
                  env.port.task_param_sources, 2)
    try:
        sim._start(2)
        for w in sim._procs:
            os.kill(w.proc.pid, signum)
        time.sleep(0.5)
        sim._call(sim._procs, [("step", (0, 0))] * 2)  # a dead worker raises HostEnvError
        assert all(w.proc.poll() is None for w in sim._procs)
    finally:
        sim.close()


def test_a_run_with_workers_stopped_by_ctrl_c_checkpoints_and_resumes(tmp_path):
    run_dir = tmp_path / "run"
    code, err, ps = stop_midway(*TINY, "physics_workers=2", "total_steps=100000",
                                "checkpoint_every=1000", run_dir=run_dir,
                                signum=signal.SIGINT, after_rows=2 * 3)
    assert "native_host.py" in ps  # the workers were running when Ctrl-C came
    assert code == 130, err
    chunks = len(read_csv(run_dir / "metrics.csv")) // 2
    assert sorted(int(p) for p in os.listdir(run_dir / "checkpoints")) == [chunks]
    out = cli(f"resume={run_dir}", f"total_steps={(chunks + 1) * 100}", "physics_workers=1")
    assert out.returncode == 0, out.stderr
    assert len(read_csv(run_dir / "metrics.csv")) == 2 * (chunks + 1)


_HOLDS_A_BUFFER = """
import sys, envs
sim = envs.make("cheetah-run", physics="mujoco", workers=2).sim
sim._start(2)
sim._reserve(8)
sim._call(sim._procs, [("step", (0, 0))] * 2)
print("ready", flush=True)
sys.stdin.read()
"""


def _buffer_files() -> set[str]:
    dirs = [d for d in ("/dev/shm", tempfile.gettempdir()) if os.path.isdir(d)]
    return {os.path.join(d, f) for d in dirs for f in os.listdir(d) if f.startswith("rcjax-")}


def test_a_killed_host_leaves_no_shared_buffer_behind():
    """The rows the workers share are in an anonymous file, gone with its
    last process: a host killed with its workers attached leaves no file."""
    before = _buffer_files()
    proc = subprocess.Popen([sys.executable, "-c", _HOLDS_A_BUFFER], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env={**os.environ,
                                                                   "JAX_PLATFORMS": "cpu"})
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert _buffer_files() <= before
    finally:
        proc.kill()
        proc.wait()
    assert _buffer_files() <= before


# ------------------------------------------------------------ the action term

# Hand-computed: walker's six actuators, ctrlrange [-1, 1]; 2.0 and -3.0 are
# clamped to 1 and -1, so sum |a| = 0.5 + 1 + 1 + 0 + 0.25 + 1 = 3.75.
ACTION = [0.5, -1.0, 2.0, 0.0, -0.25, -3.0]
AUX = {"printed": -3.75, "normalized": 1 - 3.75 / 6}


@pytest.mark.parametrize("formulation", list(AUX))
def test_the_action_term_in_both_formulations(formulation):
    env = envs.make("walker-run", physics="mujoco", workers=1, aux_formulation=formulation)
    state = env.reset(jax.random.PRNGKey(0))
    _, r_aux = env.rewards(state, jnp.asarray(ACTION))
    np.testing.assert_allclose(r_aux, AUX[formulation], rtol=1e-6)
    stepped = jax.jit(env.step)(state, jnp.asarray(ACTION))
    np.testing.assert_allclose(stepped.r_aux, AUX[formulation], rtol=1e-6)
    # The MJX ports share the formula (envs.dmc.base.DMCEnv.aux_reward).
    mjx_env = envs.make("walker-run", physics="fast", aux_formulation=formulation)
    np.testing.assert_allclose(mjx_env.aux_reward(mjx_env.clip_action(jnp.asarray(ACTION))),
                               AUX[formulation], rtol=1e-6)
    with pytest.raises(ValueError, match="aux_formulation='x' is not allowed"):
        envs.make("walker-run", physics="fast", aux_formulation="x")
