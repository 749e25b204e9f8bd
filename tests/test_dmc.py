"""MJX ports of dm_control tasks (envs/dmc) against dm_control itself (CPU).

One test per task family (``test_port[<names>]``) runs every per-task check
as a subtest (``<name>: <check>``). Compilation dominates the cost of this
file, so it is kept to a minimum:

* each task compiles its vmapped reset and vmapped step once and reuses them
  for every check (plus ``state_from_physics`` and the cheap vmapped
  ``observe``/``rewards``);
* variants of one task (walker run/walk, reacher easy/hard, finger turn
  easy/hard: the same code, differing only in ``env.variant_params()``, i.e.
  model arrays and ``DMCEnv.variant_attrs``) share that reset and step, which
  take the parameters as an argument and are called with each variant's own;
  every check still runs per variant against that variant in dm_control;
* keeping a family's checks in one test keeps its compilations on one
  ``pytest -n`` worker (with separate tests, xdist spreads them over both
  workers and each compiles everything again);
* resets, and the steps of tasks whose step runs fast, are compiled at XLA
  backend optimisation level 0 (``FAST_COMPILE``: half the compile time, a
  few times the run time; ``Task.fast_compile``), the others at XLA's default
  level (``FULL_COMPILE``: the rest of the suite compiles at level 0, see
  ``conftest.py``).

The compiled functions are AOT executables (``lower().compile()``): a call
with other shapes or dtypes fails instead of silently compiling again.
Adding a ported task is one entry in ``TASKS`` and one in ``FAMILIES``.

Checks (per task):

* static attributes against the dm_control environment;
* parity: ``observe``/``rewards`` on dm_control's own states (its reset, then
  ``T`` uniform random actions, ``B`` seeds) equal its observation and
  reward (``PARITY_ATOL``), and on hand-made states on both sides of each
  sparse reward's boundary (``_probe_*``);
* dynamics: from dm_control's reset states under the same actions, the MJX
  rollout's qpos stays within ``Task.qpos`` of dm_control's over ``T`` steps;
* resets: statistics of ``Task.n_resets`` vmapped resets (qpos, qvel, task
  parameters) against ``N_RESETS_DM`` dm_control resets (KS, mean, std,
  support), our first observation equals dm_control's on the same state,
  task-specific checks (contact-free resets in MuJoCo C where dm_control
  rejects penetrating states; cheetah's settling against MuJoCo C);
* a long random rollout (``LONG`` jit + vmap steps from dm_control's reset
  states and from ours, the latter started late in their episode) stays
  finite with rewards in range, and truncates exactly at step 1000.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import types
from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy import stats

pytest.importorskip("dm_control")
from dm_control import suite  # noqa: E402
from dm_control.suite.utils import randomizers  # noqa: E402
from dm_control.utils import rewards as dm_rewards  # noqa: E402

import envs  # noqa: E402
from envs.dmc.base import tolerance  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Task:
    domain: str  # suite.load(domain, task)
    task: str
    # Largest |qpos_mjx - qpos_dm_control| allowed over the first `steps`
    # control steps, for B episodes from dm_control resets under the same
    # uniform random actions (MJX float32, MuJoCo C float64). Measured values
    # are in docs/dmc.md; bounds are ~10x the measurement.
    qpos: float
    steps: int = 40  # T: the horizon of the dynamics check
    n_resets: int = 256  # vmapped MJX resets for the distribution checks
    contact_free_resets: bool = False  # dm_control rejects penetrating states
    min_reward_spread: float = 0.05  # dense rewards: ptp over the parity states
    bounded_resets: bool = True  # dm_control's initial states are bounded draws (not cheetah's)
    # Compiled at XLA backend optimisation level 0 (FAST_COMPILE): about half
    # the compile time, 2-6x the run time; chosen per task where the sum drops.
    fast_compile: tuple[str, ...] = ("reset", "step")


TASKS = {
    "pendulum-swingup": Task("pendulum", "swingup", qpos=1e-5),
    "walker-run": Task("walker", "run", qpos=5e-3, fast_compile=("reset",)),
    "walker-walk": Task("walker", "walk", qpos=5e-3, fast_compile=("reset",)),
    "cheetah-run": Task("cheetah", "run", qpos=1e-5, n_resets=64, bounded_resets=False),
    "reacher-easy": Task("reacher", "easy", qpos=1e-5),
    "reacher-hard": Task("reacher", "hard", qpos=1e-5),
    "finger-spin": Task(
        "finger", "spin", qpos=1e-4, contact_free_resets=True, fast_compile=("reset",)
    ),
    "finger-turn-easy": Task(
        "finger", "turn_easy", qpos=1e-4, contact_free_resets=True, fast_compile=("reset",)
    ),
    "finger-turn-hard": Task(
        "finger", "turn_hard", qpos=1e-4, contact_free_resets=True, fast_compile=("reset",)
    ),
    "ball_in_cup-catch": Task(
        "ball_in_cup", "catch", qpos=2e-4, contact_free_resets=True, fast_compile=("reset",)
    ),
    "fish-upright": Task("fish", "upright", qpos=1e-5),
    "fish-swim": Task("fish", "swim", qpos=1e-5),
}

# Variants of one task (the same code on other variant_params(): model arrays
# and DMCEnv.variant_attrs) share one test and one compiled reset and step,
# called with each variant's own parameters; heaviest first (xdist balance).
FAMILIES = [
    ("finger-turn-easy", "finger-turn-hard"),
    ("finger-spin",),
    ("walker-run", "walker-walk"),
    ("cheetah-run",),
    ("fish-swim",),
    ("fish-upright",),
    ("reacher-easy", "reacher-hard"),
    ("ball_in_cup-catch",),
    ("pendulum-swingup",),
]

B = 4  # dm_control episodes (seeds 0..B-1); the rollout batch is 2B (plus B fresh resets)
PARITY_ATOL = 1e-4
N_RESETS_DM = 400
LONG = 300  # steps of the long random rollout
FAST_COMPILE = {"xla_backend_optimization_level": 0}
FULL_COMPILE = {"xla_backend_optimization_level": 3}  # XLA's default (conftest sets 0)
# The fusion emitter that conftest.py turns off where it can, back on: the
# line-search test's tolerance was measured with it.
NEW_EMITTER = (
    {"xla_cpu_use_fusion_emitters": True}
    if "--xla_cpu_use_fusion_emitters=false" in os.environ.get("XLA_FLAGS", "")
    else {}
)


def _flat(obs) -> np.ndarray:
    return np.concatenate([np.ravel(np.asarray(v, np.float64)) for v in obs.values()])


def _stack(states):
    return jax.tree.map(lambda *x: jnp.asarray(np.stack(x)), *states)


def _take(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _concat(a, b):
    return jax.tree.map(lambda x, y: jnp.concatenate([x, y]), a, b)


def _disable_actuation_forward(physics):
    with physics.model.disable("actuation"):
        physics.forward()


# --------------------------------------------------------------------- the kit


_TRACE = ("qpos", "obs", "r_base", "r_aux", "truncated", "terminated", "t")


def _trace(state) -> dict:
    out = {f: getattr(state, f) for f in _TRACE if f != "qpos"}
    out["qpos"] = state.data.physics.qpos
    return out


def _code_class(cls):
    """The class that holds a task's code (variant subclasses only set data)."""
    for c in cls.__mro__:
        own = [v for n, v in vars(c).items() if not n.startswith("__")]
        if any(callable(v) or isinstance(v, (property, functools.cached_property)) for v in own):
            return c
    raise AssertionError(cls)


def build_kit(name: str, shared: dict) -> types.SimpleNamespace:
    """The env, its compiled functions and the dm_control rollouts to compare with.

    ``shared`` holds the compiled reset and step of the task's family: both take
    ``env.variant_params()`` as their first argument.
    """
    spec = TASKS[name]
    env = envs.make(name)
    k = types.SimpleNamespace(name=name, spec=spec, env=env, T=spec.steps)
    k.load = lambda seed: suite.load(spec.domain, spec.task, task_kwargs={"random": seed})
    code = shared.setdefault("code", _code_class(type(env)))
    assert _code_class(type(env)) is code, (name, code)
    # The compiled functions take the parameters as flat leaves: flattening an
    # mjx.Model on every call costs tens of milliseconds.
    params, p_def = jax.tree.flatten(env.variant_params())
    assert p_def == shared.setdefault("p_def", p_def), name
    keys = jax.random.split(jax.random.PRNGKey(0), spec.n_resets)
    if "reset" not in shared:

        def reset(p, keys):
            env_p = env.with_variant_params(jax.tree.unflatten(p_def, p))
            return jax.vmap(env_p.reset)(keys)

        opts = FAST_COMPILE if "reset" in spec.fast_compile else FULL_COMPILE
        shared["reset"] = jax.jit(reset).lower(params, keys).compile(opts)
    k.resets = shared["reset"](params, keys)
    k.observe = jax.jit(jax.vmap(env.observe))
    k.rewards = jax.jit(jax.vmap(env.rewards))

    # dm_control rollouts: B seeds, reset then T uniform random actions.
    rng = np.random.default_rng(0)
    k.actions = rng.uniform(-1, 1, (k.T, B, env.action_size))
    k.dm_states, k.dm_obs, k.dm_rewards, k.dm_qpos = [], [], [], []
    for seed in range(B):
        dm = k.load(seed)
        ts = dm.reset()
        states, obs = [env.state_from_physics(dm.physics)], [_flat(ts.observation)]
        rew, qpos = [], []
        for t in range(k.T):
            ts = dm.step(k.actions[t, seed])
            states.append(env.state_from_physics(dm.physics))
            obs.append(_flat(ts.observation))
            rew.append(ts.reward)
            qpos.append(dm.physics.data.qpos.copy())
        k.dm_states.append(states)
        k.dm_obs.append(obs)
        k.dm_rewards.append(rew)
        k.dm_qpos.append(qpos)
    k.dm_obs = np.asarray(k.dm_obs)  # (B, T + 1, obs)
    k.dm_rewards = np.asarray(k.dm_rewards)  # (B, T)
    k.dm_qpos = np.asarray(k.dm_qpos)  # (B, T, nq)

    # One batch of 2B: dm_control's B reset states and B of our resets, the
    # latter starting late in their episode so that the long rollout crosses
    # the time limit. The first T steps of the dm_control half use its actions.
    start = _concat(_stack([s[0] for s in k.dm_states]), _take(k.resets, slice(0, B)))
    k.t0 = np.concatenate([np.zeros(B), env.episode_length - LONG + np.arange(B)])
    start = start.replace(t=jnp.asarray(k.t0, jnp.int32))
    s_leaves, s_def = jax.tree.flatten(start)
    assert s_def == shared.setdefault("s_def", s_def), name
    if "step" not in shared:

        def step(p, s, a):
            env_p = env.with_variant_params(jax.tree.unflatten(p_def, p))
            s = jax.vmap(env_p.step)(jax.tree.unflatten(s_def, s), a)
            return jax.tree.leaves(s), _trace(s)

        a0 = jnp.zeros((2 * B, env.action_size))
        opts = FAST_COMPILE if "step" in spec.fast_compile else FULL_COMPILE
        shared["step"] = jax.jit(step).lower(params, s_leaves, a0).compile(opts)
    actions = rng.uniform(-1, 1, (LONG, 2 * B, env.action_size)).astype(np.float32)
    actions[: k.T, :B] = k.actions
    traces = []
    for a in actions:
        s_leaves, trace = shared["step"](params, s_leaves, jnp.asarray(a))
        traces.append(trace)
    k.trace = {f: np.stack([np.asarray(t[f]) for t in traces]) for f in _TRACE}  # (LONG, 2B, ...)
    state = jax.tree.unflatten(s_def, s_leaves)
    k.final = state
    return k


# ---------------------------------------------------------------- the checks


def check_static_attributes(k):
    env, dm = k.env, k.load(0)
    ts = dm.reset()
    assert env.name == k.name
    assert env.observation_size == _flat(ts.observation).size
    assert env.action_size == dm.action_spec().shape[0]
    assert env.episode_length == 1000 == dm._step_limit
    assert env.n_sub_steps == dm._n_sub_steps
    assert env.n_sub_steps * env.mj_model.opt.timestep == pytest.approx(dm.control_timestep())
    np.testing.assert_array_equal(dm.action_spec().minimum, -1.0)
    np.testing.assert_array_equal(dm.action_spec().maximum, 1.0)


def check_parity(k):
    """observe/rewards on dm_control's own states equal its observation and reward."""
    env = k.env
    flat_states = _stack([s for states in k.dm_states for s in states])
    obs = np.asarray(k.observe(flat_states)).reshape(k.dm_obs.shape)
    chex.assert_shape(obs, (B, k.T + 1, env.observation_size))
    np.testing.assert_allclose(obs, k.dm_obs, rtol=0, atol=PARITY_ATOL)
    # The observation stored in the state is the same one.
    stored = np.asarray(flat_states.obs).reshape(k.dm_obs.shape)
    np.testing.assert_allclose(stored, obs, rtol=0, atol=1e-6)

    after = _stack([s for states in k.dm_states for s in states[1:]])
    actions = jnp.asarray(np.swapaxes(k.actions, 0, 1).reshape(-1, env.action_size))
    r_base, r_aux = k.rewards(after, actions)
    np.testing.assert_allclose(
        np.asarray(r_base).reshape(k.dm_rewards.shape), k.dm_rewards, rtol=0, atol=PARITY_ATOL
    )
    np.testing.assert_allclose(
        np.asarray(r_aux), -np.abs(np.asarray(actions)).sum(-1), rtol=0, atol=1e-5
    )
    # r_aux is taken on the applied (clipped) action.
    _, r_aux_big = k.rewards(after, jnp.full(actions.shape, 3.0))
    np.testing.assert_allclose(np.asarray(r_aux_big), -env.action_size, rtol=0, atol=1e-6)


# Hand-made dm_control states on both sides of a reward boundary: each probe
# sets up `physics` (after a reset) and returns; its states must give reward 0
# and reward 1 at least once each and match dm_control's observation/reward.


def _probe_pendulum(physics):
    for angle in (0.0, 0.1, 0.139, 0.141, 0.2, 3.0, -0.139, -0.141):
        physics.named.data.qpos["hinge"] = angle
        yield


def _probe_cheetah(physics):  # the whole body moving at vx: speed = vx
    for vx in (0.0, 5.0, 9.9, 10.1, 15.0, -3.0):
        physics.named.data.qvel["rootx"] = vx
        yield


def _probe_reacher(physics):
    radii = physics.named.model.geom_size[["target", "finger"], 0].sum()
    for f in (0.0, 0.5, 0.98, 1.02, 2.0, 5.0):
        _disable_actuation_forward(physics)
        finger = physics.named.data.geom_xpos["finger", :2].copy()
        offset = f * radii * np.array([0.6, 0.8])
        physics.named.model.geom_pos["target", ["x", "y"]] = finger + offset
        yield


def _probe_finger_spin(physics):
    for w in (-30.0, -15.1, -14.9, 0.0, 20.0):
        physics.named.data.qvel["hinge"] = w
        yield


def _probe_finger_turn(physics):
    radius = physics.named.model.site_size["target", 0]
    for f in (0.0, 0.5, 0.98, 1.02, 2.0):
        _disable_actuation_forward(physics)
        tip = physics.named.data.site_xpos["tip", ["x", "z"]].copy()
        physics.named.model.site_pos["target", ["x", "z"]] = tip + f * radius * np.array([0.8, 0.6])
        yield


def _probe_ball_in_cup(physics):
    # Ball body at (0, 0.2) + (ball_x, ball_z); target site at (0, 0.6 - 0.05) +
    # (cup_x, cup_z); in target when both offsets are below 0.05 - 0.025.
    for cup_x, dx, dz in [(0.0, 0.0, 0.0), (0.1, 0.02, -0.02), (0.0, 0.026, 0.0), (0.0, 0.0, 0.03)]:
        physics.named.data.qpos["cup_x"] = cup_x
        physics.named.data.qpos["ball_x"] = cup_x + dx
        physics.named.data.qpos["ball_z"] = 0.35 + dz
        yield


PROBES: dict[str, Callable] = {
    "pendulum-swingup": _probe_pendulum,
    "cheetah-run": _probe_cheetah,
    "reacher-easy": _probe_reacher,
    "reacher-hard": _probe_reacher,
    "finger-spin": _probe_finger_spin,
    "finger-turn-easy": _probe_finger_turn,
    "finger-turn-hard": _probe_finger_turn,
    "ball_in_cup-catch": _probe_ball_in_cup,
}


def check_reward_on_both_sides(k):
    """The reward is exercised: sparse rewards on both sides of their boundary."""
    if k.name not in PROBES:  # dense rewards that vary over the parity states
        assert np.ptp(k.dm_rewards) > k.spec.min_reward_spread, k.dm_rewards
        return
    env, dm = k.env, k.load(0)
    dm.reset()
    states, want_obs, want_r = [], [], []
    for _ in PROBES[k.name](dm.physics):
        _disable_actuation_forward(dm.physics)
        states.append(env.state_from_physics(dm.physics))
        want_obs.append(_flat(dm.task.get_observation(dm.physics)))
        want_r.append(dm.task.get_reward(dm.physics))
    batch = _stack(states)
    r_base, _ = jax.vmap(env.rewards)(batch, jnp.zeros((len(states), env.action_size)))
    np.testing.assert_allclose(np.asarray(r_base), want_r, rtol=0, atol=PARITY_ATOL)
    np.testing.assert_allclose(np.asarray(batch.obs), want_obs, rtol=0, atol=PARITY_ATOL)
    assert min(want_r) == 0 and max(want_r) == 1, want_r


def check_dynamics(k):
    """From dm_control's reset states, the MJX rollout tracks dm_control's (bound: Task.qpos)."""
    qpos = np.swapaxes(k.trace["qpos"][: k.T, :B], 0, 1)  # (B, T, nq)
    err = np.abs(qpos - k.dm_qpos).max(axis=(0, 2))
    print(f"{k.name}: max |qpos err| at steps 1, 11, 21, ...: {err[::10]} (final {err[-1]:.2e})")
    assert err.max() <= k.spec.qpos, err
    # Over the first steps, before any divergence, observation and reward match too.
    obs = np.swapaxes(k.trace["obs"][:5, :B], 0, 1)
    np.testing.assert_allclose(obs, k.dm_obs[:, 1:6], rtol=0, atol=1e-3)
    r = np.swapaxes(k.trace["r_base"][:5, :B], 0, 1)
    np.testing.assert_allclose(r, k.dm_rewards[:, :5], rtol=0, atol=1e-3)


def _dm_resets(k):
    dm = k.load(123)
    qpos, qvel, task = [], [], []
    for _ in range(N_RESETS_DM):
        dm.reset()
        qpos.append(dm.physics.data.qpos.copy())
        qvel.append(dm.physics.data.qvel.copy())
        params = k.env.task_params_from_physics(dm.physics)
        task.append({n: np.asarray(v) for n, v in params.items()})
    return np.asarray(qpos), np.asarray(qvel), jax.tree.map(lambda *x: np.stack(x), *task)


def _compare_samples(ours, theirs, what, bounded=True):
    ours = np.asarray(ours, np.float64).reshape(ours.shape[0], -1)
    theirs = np.asarray(theirs, np.float64).reshape(theirs.shape[0], -1)
    for j in range(theirs.shape[1]):
        o, t = ours[:, j], theirs[:, j]
        if np.ptp(t) == 0:  # not randomised by dm_control
            np.testing.assert_allclose(o, t[0], atol=1e-6, err_msg=f"{what}[{j}]")
            continue
        if bounded:  # uniform draws: dm_control's samples nearly span the support
            lo, hi = t.min(), t.max()
            width = hi - lo
            assert o.min() >= lo - 0.05 * width and o.max() <= hi + 0.05 * width, f"{what}[{j}]"
        p = stats.ks_2samp(o, t).pvalue
        assert p > 1e-4, f"{what}[{j}]: KS p={p:.2g}"
        se = np.hypot(t.std() / np.sqrt(t.size), o.std() / np.sqrt(o.size))
        assert abs(o.mean() - t.mean()) < 4.5 * se, f"{what}[{j}] mean"
        assert o.std() == pytest.approx(t.std(), rel=0.2), f"{what}[{j}] std"


def check_reset_distribution(k):
    """qpos, qvel and task-parameter statistics over vmapped resets match dm_control's."""
    env = k.env
    dm_qpos, dm_qvel, dm_task = _dm_resets(k)
    res = k.resets.data
    chex.assert_shape(res.physics.qpos, (k.spec.n_resets, env.mj_model.nq))
    _compare_samples(res.physics.qpos, dm_qpos, "qpos", k.spec.bounded_resets)
    _compare_samples(res.physics.qvel, dm_qvel, "qvel", k.spec.bounded_resets)
    assert set(res.task) == set(dm_task)
    for n in dm_task:
        _compare_samples(res.task[n], dm_task[n], f"task[{n!r}]")
    # Fresh keys give fresh states.
    assert np.unique(np.asarray(res.physics.qpos).round(6), axis=0).shape[0] == k.spec.n_resets


def check_reset_observation(k):
    """Our reset's first observation equals dm_control's on the same initial state."""
    env = k.env
    dm = k.load(0)
    dm.reset()
    for i in range(8):
        state = _take(k.resets, i)
        with dm.physics.reset_context():
            dm.physics.data.qpos[:] = np.asarray(state.data.physics.qpos, np.float64)
            dm.physics.data.qvel[:] = np.asarray(state.data.physics.qvel, np.float64)
            env.task_params_to_physics(dm.physics, state.data.task)
        np.testing.assert_allclose(
            np.asarray(state.obs), _flat(dm.task.get_observation(dm.physics)), atol=PARITY_ATOL
        )
    for f in ("r_base", "r_aux", "r_outcome", "terminated", "truncated", "t"):
        np.testing.assert_array_equal(np.asarray(getattr(k.resets, f)), 0)
    assert k.resets.info == {}
    chex.assert_shape(k.resets.obs, (k.spec.n_resets, env.observation_size))
    assert k.resets.obs.dtype == jnp.float32


def _ncon(m, qpos):
    d = mujoco.MjData(m)
    out = []
    for q in np.asarray(qpos, np.float64):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        out.append(d.ncon)
    return np.asarray(out)


def check_contact_free_resets(k):
    """Where dm_control rejects penetrating draws, every reset is contact-free in MuJoCo C,
    and the rejection matters: a good share of raw draws penetrate."""
    env = k.env
    ncon = _ncon(env.mj_model, k.resets.data.physics.qpos[:64])
    assert np.all(ncon == 0), ncon
    # Raw draws from dm_control's own samplers, without the rejection loop.
    dm = k.load(7)
    dm.reset()
    rng, raw = np.random.RandomState(7), []
    for _ in range(200):
        if k.spec.domain == "ball_in_cup":
            dm.physics.named.data.qpos["ball_x"] = rng.uniform(-0.2, 0.2)
            dm.physics.named.data.qpos["ball_z"] = rng.uniform(0.2, 0.5)
        else:
            randomizers.randomize_limited_and_rotational_joints(dm.physics, rng)
        raw.append(dm.physics.data.qpos.copy())
    frac = np.mean(_ncon(env.mj_model, raw) > 0)
    print(f"{k.name}: {frac:.0%} of raw initial draws penetrate")
    assert frac > 0.05


def check_cheetah_settling(k):
    """The in-jit settling equals dm_control's (replayed in MuJoCo C) from the same draw.

    First the replay against dm_control itself (bitwise), then our reset
    against the replay from our own random joint angles.
    """
    env = k.env
    m = env.mj_model
    off = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)

    def replay(qpos):  # Physics.reset(); qpos = ...; physics.step(200); time = 0; after_reset()
        d = mujoco.MjData(m)
        m.opt.disableflags |= off
        mujoco.mj_forward(m, d)
        m.opt.disableflags &= ~off
        d.qpos[:] = qpos
        mujoco.mj_step2(m, d)
        mujoco.mj_step(m, d, 199)
        mujoco.mj_step1(m, d)
        d.time = 0
        m.opt.disableflags |= off
        mujoco.mj_forward(m, d)
        m.opt.disableflags &= ~off
        return d

    limited = m.jnt_limited == 1
    for seed in range(2):
        dm = k.load(seed)
        dm.reset()
        q = m.qpos0.copy()
        q[limited] = np.random.RandomState(seed).uniform(*m.jnt_range[limited].T)
        d = replay(q)
        np.testing.assert_array_equal(d.qpos, dm.physics.data.qpos)
        np.testing.assert_array_equal(d.qvel, dm.physics.data.qvel)
    keys = jax.random.split(jax.random.PRNGKey(0), k.spec.n_resets)
    err = []
    for i in range(4):
        q = np.asarray(env.sample_joint_angles(keys[i], jnp.asarray(m.qpos0, jnp.float32)))
        d = replay(q.astype(np.float64))
        ours = _take(k.resets.data.physics, i)
        err.append(
            max(np.abs(ours.qpos - d.qpos).max(), np.abs(ours.qvel - d.qvel).max() * m.opt.timestep)
        )
    print(f"cheetah-run: settled state vs MuJoCo C: max |qpos err| {max(err):.1e}")
    assert max(err) < k.spec.qpos, err


def check_long_rollout(k):
    """jit + vmap over LONG random steps: finite, rewards in range, truncation at 1000."""
    env, tr = k.env, k.trace
    n = LONG
    for f in ("qpos", "obs", "r_base", "r_aux"):
        assert np.all(np.isfinite(tr[f])), f
    chex.assert_tree_all_finite((k.final.data.physics.qpos, k.final.data.physics.qvel))
    assert np.all((tr["r_base"] >= 0) & (tr["r_base"] <= 1))
    assert np.all((tr["r_aux"] <= 0) & (tr["r_aux"] >= -env.action_size))
    chex.assert_shape(tr["obs"], (n, 2 * B, env.observation_size))
    t = k.t0[None, :] + np.arange(1, n + 1)[:, None]
    np.testing.assert_array_equal(tr["t"], t)
    np.testing.assert_array_equal(tr["truncated"], (t >= env.episode_length).astype(np.float32))
    assert tr["truncated"][:, B:].any(axis=0).all() and not tr["truncated"][:, :B].any()
    np.testing.assert_array_equal(tr["terminated"], 0)
    assert k.final.info == {}


CHECKS = [
    check_static_attributes,
    check_parity,
    check_reward_on_both_sides,
    check_dynamics,
    check_reset_distribution,
    check_reset_observation,
    check_long_rollout,
]


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILIES, ids=",".join)
def test_port(family, subtests):
    shared = {}
    for name in family:
        k = build_kit(name, shared)
        checks = list(CHECKS)
        if k.spec.contact_free_resets:
            checks.append(check_contact_free_resets)
        if name == "cheetah-run":
            checks.append(check_cheetah_settling)
        for check in checks:
            with subtests.test(msg=f"{name}: {check.__name__}"):
                check(k)


def test_families_cover_the_tasks():
    assert sorted(n for f in FAMILIES for n in f) == sorted(TASKS)


# ------------------------------------------------------------ cheap checks


def test_registry_has_the_twelve_tasks():
    dmc = [n for n in envs.names() if envs.family(n) == "dmc"]
    assert sorted(dmc) == sorted(TASKS)


@pytest.mark.parametrize(
    "sigmoid",
    [
        "gaussian",
        "hyperbolic",
        "long_tail",
        "reciprocal",
        "cosine",
        "linear",
        "quadratic",
        "tanh_squared",
    ],
)
def test_tolerance_matches_dm_control(sigmoid):
    x = np.linspace(-5, 5, 1001)
    for bounds, margin, v in [
        ((0.0, 0.0), 1.0, 0.1),
        ((-1.0, 0.5), 2.0, 0.3),
        ((1.2, float("inf")), 0.6, 0.1),
        ((float("-inf"), 1.0), 0.5, 0.5),
        ((0.9, 1.0), 0.0, 0.1),
    ]:
        if sigmoid not in ("cosine", "linear", "quadratic") and v == 0:
            continue
        want = dm_rewards.tolerance(x, bounds, margin, sigmoid, v)
        got = np.asarray(tolerance(jnp.asarray(x, jnp.float32), bounds, margin, sigmoid, v))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
        assert np.all(np.isfinite(got))
    if sigmoid == "linear":  # cheetah: value_at_margin=0
        want = dm_rewards.tolerance(x, (1.0, np.inf), 1.0, "linear", 0)
        got = np.asarray(tolerance(jnp.asarray(x, jnp.float32), (1.0, np.inf), 1.0, "linear", 0))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)


def _mj_episode(m, qpos0, actions, n_sub):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos0
    mujoco.mj_forward(m, d)
    out = []
    for a in actions:
        d.ctrl[:] = a
        mujoco.mj_step(m, d, n_sub)
        out.append(np.concatenate([d.qpos, d.qvel, d.sensordata, [d.ncon]]))
    return np.asarray(out)


def test_pendulum_energy_flag_changes_nothing():
    """The port clears pendulum's `energy` flag (MJX lacks it): same MuJoCo trajectory."""
    env = envs.make("pendulum-swingup")
    assert not env.mj_model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_ENERGY
    xml, assets = suite.pendulum.get_model_and_assets()
    with_flag = mujoco.MjModel.from_xml_string(xml, assets)
    assert with_flag.opt.enableflags & mujoco.mjtEnableBit.mjENBL_ENERGY
    actions = np.random.default_rng(1).uniform(-1, 1, (200, 1))
    a = _mj_episode(with_flag, [2.5], actions, 1)
    b = _mj_episode(env.mj_model, [2.5], actions, 1)
    np.testing.assert_array_equal(a, b)


def test_fish_collision_removal_changes_nothing():
    """fish.xml disables constraints, so MuJoCo never makes a contact: removing every
    collision pair (what makes the model load in MJX) leaves random-policy episodes
    bitwise equal in MuJoCo C (states and sensors, hence observations and
    rewards), even with the fish starting inside the ground."""
    from envs.dmc.fish import remove_collisions

    xml, assets = suite.fish.get_model_and_assets()
    original = mujoco.MjModel.from_xml_string(xml, assets)
    edited = remove_collisions(mujoco.MjModel.from_xml_string(xml, assets))
    assert original.geom_contype.any() and not edited.geom_contype.any()
    for seed, z in [(0, 0.1), (1, 0.0)]:  # z = 0: the torso inside the ground plane
        dm = suite.load("fish", "swim", task_kwargs={"random": seed})
        dm.reset()
        q0 = dm.physics.data.qpos.copy()
        q0[2] = z
        actions = np.random.default_rng(seed).uniform(-1, 1, (250, original.nu))
        a = _mj_episode(original, q0, actions, 10)
        b = _mj_episode(edited, q0, actions, 10)
        np.testing.assert_array_equal(a, b)
        assert a[:, -1].max() == 0  # ncon


# ------------------------------------------------- physics=fast (issue 3)

# The tasks whose constraint solver runs (joint limits or contacts: nefc > 0
# under random actions); for the others (pendulum, reacher, fish) MJX skips
# the solver and the setting changes nothing.
SOLVER_TASKS = ["walker-run", "cheetah-run", "finger-spin", "ball_in_cup-catch"]


@pytest.mark.slow
@pytest.mark.parametrize("name", SOLVER_TASKS)
def test_fast_physics_tracks_dm_control(name):
    """``physics=fast`` caps only the line search, and its rollouts from
    dm_control's resets stay within the faithful port's dynamics bound."""
    spec = TASKS[name]
    faithful, fast = envs.make(name), envs.make(name, physics="fast")
    assert fast.mj_model.opt.ls_iterations < faithful.mj_model.opt.ls_iterations
    assert fast.mj_model.opt.iterations == faithful.mj_model.opt.iterations
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (spec.steps, B, fast.action_size))
    dms = [suite.load(spec.domain, spec.task, task_kwargs={"random": s}) for s in range(B)]
    start = _stack([(dm.reset(), fast.state_from_physics(dm.physics))[1] for dm in dms])
    want = np.asarray([[(dm.step(actions[t, i]), dm.physics.data.qpos.copy())[1]
                        for t in range(spec.steps)] for i, dm in enumerate(dms)])

    def rollout(s, a):
        return jax.lax.scan(lambda s, a: (jax.vmap(fast.step)(s, a),) * 2, s, a)[1]

    got = jax.jit(rollout).lower(start, actions.astype(np.float32)).compile(FAST_COMPILE)(
        start, jnp.asarray(actions, jnp.float32))
    err = np.abs(np.swapaxes(np.asarray(got.data.physics.qpos), 0, 1) - want).max()
    assert err <= spec.qpos, err


def test_physics_setting_is_checked():
    with pytest.raises(ValueError, match="physics='quick' is not allowed; choose one of: "
                                         "faithful, fast"):
        envs.make("walker-run", physics="quick")


@pytest.mark.parametrize("name", ["walker-run", "cheetah-run"])
def test_early_exit_line_search_steps_as_the_scan_does(name):
    """The early-exit line search runs the same iterates as MJX's scan: with
    dm_control's settings, one step from the same states agrees to float32
    rounding (5e-5 of each quantity's largest magnitude), at every state of a
    20-step vmapped rollout."""
    scan, early = (envs.make(name, line_search=loop) for loop in ("scan", "early_exit"))
    assert envs.make(name).line_search == "early_exit"  # faithful's default
    assert envs.make(name, physics="fast").line_search == "scan"
    rng = np.random.default_rng(1)
    actions = jnp.asarray(rng.uniform(-1, 1, (20, 3, scan.action_size)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    # Walker's rounding is the larger with the older fusion emitter that
    # conftest.py selects; cheetah compiles faster with it and stays well inside.
    opts = {**FAST_COMPILE, **(NEW_EMITTER if name == "walker-run" else {})}
    start = jax.jit(jax.vmap(early.reset)).lower(keys).compile(opts)(keys)

    def rollout(s, actions):
        return jax.lax.scan(lambda s, a: (jax.vmap(scan.step)(s, a),) * 2, s, actions)[1]

    want = jax.jit(rollout).lower(start, actions).compile(opts)(start, actions)
    # Each step from the state the scan rollout was in: compared one step at
    # a time, so rounding (which XLA's two loop bodies, and the CPU it runs
    # on, may do differently) is not amplified by the walker's chaotic
    # contacts over the rollout.
    before = jax.tree.map(lambda s0, w: jnp.concatenate([s0[None], w[:-1]]), start, want)
    flat = jax.tree.map(lambda x: x.reshape((x.shape[0] * x.shape[1], *x.shape[2:])),
                        (before, actions))
    step = jax.jit(jax.vmap(early.step)).lower(*flat).compile(opts)
    got = jax.tree.map(lambda x: x.reshape((*actions.shape[:2], *x.shape[1:])), step(*flat))
    for got_x, want_x, what in ((got.data.physics.qpos, want.data.physics.qpos, "qpos"),
                                (got.data.physics.qvel, want.data.physics.qvel, "qvel"),
                                (got.obs, want.obs, "obs"), (got.r_base, want.r_base, "r_base")):
        want_x = np.asarray(want_x)
        err = np.abs(np.asarray(got_x) - want_x).max()
        # XLA compiles for the host's vector units, so the rounding of one
        # contact-solver step varies by CPU: walker's qvel differed by 1.3e-5
        # of its largest |qvel| on an AVX-512 AMD EPYC.
        assert err <= 5e-5 * (1.0 + np.abs(want_x).max()), (what, err)


def test_early_exit_line_search_is_scoped_to_the_block():
    """Only code traced inside ``line_search.use("early_exit")`` (in that
    thread) gets the while loop; MJX's own scan everywhere else."""
    import threading

    from mujoco.mjx._src import solver

    from envs.dmc import line_search

    def loop_kinds():
        jaxpr = str(jax.make_jaxpr(lambda x: solver._while_loop_scan(
            lambda v: v < 3.0, lambda v: v + 1.0, x, 5))(0.0))
        return ("while" in jaxpr, "scan" in jaxpr)

    with line_search.use("early_exit"):
        assert loop_kinds() == (True, False)
        other = []
        t = threading.Thread(target=lambda: other.append(loop_kinds()))
        t.start()
        t.join()
        assert other == [(False, True)]
    assert loop_kinds() == (False, True)
    # The early exit stops where the scan's no-ops begin: 0 -> 3, not 5.
    with line_search.use("early_exit"):
        assert float(jax.jit(lambda x: solver._while_loop_scan(
            lambda v: v < 3.0, lambda v: v + 1.0, x, 5))(0.0)) == 3.0
    assert float(solver._while_loop_scan(lambda v: v < 3.0, lambda v: v + 1.0, 0.0, 5)) == 3.0


def test_line_search_setting_is_checked():
    with pytest.raises(ValueError, match="line_search='fastest' is not allowed; choose one "
                                         "of: scan, early_exit"):
        envs.make("walker-run", line_search="fastest")
