"""MJX ports of dm_control tasks (envs/dmc) against dm_control itself (CPU).

Every test is parameterised over ``TASKS``: adding a ported task is one entry
there (plus its dynamics bound in ``DYNAMICS``). Compiled functions are shared
per task through the module-scoped ``kit`` fixture; all batched calls use the
batch size ``B`` so that the vmapped step compiles once per task.
"""

from __future__ import annotations

import types

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from scipy import stats

pytest.importorskip("dm_control")
from dm_control import suite  # noqa: E402
from dm_control.utils import rewards as dm_rewards  # noqa: E402

import envs  # noqa: E402
from envs.dmc.base import tolerance  # noqa: E402

# name -> (dm_control domain, task)
TASKS = {
    "pendulum-swingup": ("pendulum", "swingup"),
    "walker-run": ("walker", "run"),
}

# Largest |qpos_mjx - qpos_dm_control| allowed over the whole horizon, for B
# episodes from dm_control resets under the same uniform random actions.
# MJX runs in float32, MuJoCo C in float64. Measured (mujoco 4.0.1 /
# mujoco-mjx 3.17.0, CPU): pendulum 1e-6 after 50 steps (no contacts);
# walker 1e-4 after 20 steps and 1.4e-3 after 50 steps (the walker falls from
# its random pose and its contacts make float32/float64 trajectories part
# ways slowly). Bounds are ~10x the measurement.
DYNAMICS = {
    "pendulum-swingup": dict(steps=40, qpos=1e-5),
    "walker-run": dict(steps=40, qpos=1e-2),
}

B = 4  # batch of the vmapped step (dm_control seeds 0..B-1 in parity/dynamics)
PARITY_ATOL = 1e-4
N_RESETS_MJX, N_RESETS_DM = 500, 200


def _flat(obs) -> np.ndarray:
    return np.concatenate([np.ravel(np.asarray(v, np.float64)) for v in obs.values()])


def _stack(states):
    return jax.tree.map(lambda *x: np.stack(x), *states)


def _take(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


@pytest.fixture(scope="module", params=list(TASKS))
def kit(request):
    """The env, its jitted batched functions and dm_control rollouts to compare with."""
    name = request.param
    domain, task = TASKS[name]
    env = envs.make(name)
    k = types.SimpleNamespace(name=name, domain=domain, task=task, env=env)
    k.reset = jax.jit(jax.vmap(env.reset))
    k.step = jax.jit(jax.vmap(env.step))
    k.observe = jax.jit(jax.vmap(env.observe))
    k.rewards = jax.jit(jax.vmap(env.rewards))
    k.load = lambda seed: suite.load(domain, task, task_kwargs={"random": seed})

    # dm_control rollouts: B seeds, reset then `steps` uniform random actions.
    steps = DYNAMICS[name]["steps"]
    rng = np.random.default_rng(0)
    k.actions = rng.uniform(-1, 1, (steps, B, env.action_size))
    k.dm_states, k.dm_obs, k.dm_rewards, k.dm_qpos = [], [], [], []
    for seed in range(B):
        dm = k.load(seed)
        ts = dm.reset()
        states, obs = [env.state_from_physics(dm.physics)], [_flat(ts.observation)]
        rew, qpos = [], []
        for t in range(steps):
            ts = dm.step(k.actions[t, seed])
            states.append(env.state_from_physics(dm.physics))
            obs.append(_flat(ts.observation))
            rew.append(ts.reward)
            qpos.append(dm.physics.data.qpos.copy())
        k.dm_states.append(states)
        k.dm_obs.append(obs)
        k.dm_rewards.append(rew)
        k.dm_qpos.append(qpos)
    k.dm_obs = np.asarray(k.dm_obs)  # (B, steps + 1, obs)
    k.dm_rewards = np.asarray(k.dm_rewards)  # (B, steps)
    k.dm_qpos = np.asarray(k.dm_qpos)  # (B, steps, nq)
    k.resets = k.reset(jax.random.split(jax.random.PRNGKey(0), N_RESETS_MJX))
    return k


def test_static_attributes(kit):
    env, dm = kit.env, kit.load(0)
    ts = dm.reset()
    assert env.name == kit.name
    assert env.observation_size == _flat(ts.observation).size
    assert env.action_size == dm.action_spec().shape[0]
    assert env.episode_length == 1000 == dm._step_limit
    assert env.n_sub_steps == dm._n_sub_steps
    assert env.n_sub_steps * env.mj_model.opt.timestep == pytest.approx(dm.control_timestep())
    np.testing.assert_array_equal(dm.action_spec().minimum, -1.0)
    np.testing.assert_array_equal(dm.action_spec().maximum, 1.0)


# --------------------------------------------------------------------- parity


def test_observation_and_reward_parity(kit):
    """observe/rewards on dm_control's own states equal its observation and reward."""
    env = kit.env
    flat_states = [s for states in kit.dm_states for s in states]
    obs = np.asarray(kit.observe(_stack(flat_states))).reshape(kit.dm_obs.shape)
    chex.assert_shape(obs, (B, DYNAMICS[kit.name]["steps"] + 1, env.observation_size))
    np.testing.assert_allclose(obs, kit.dm_obs, rtol=0, atol=PARITY_ATOL)
    # The observation stored in the state is the same one.
    stored = np.asarray(_stack(flat_states).obs).reshape(kit.dm_obs.shape)
    np.testing.assert_allclose(stored, obs, rtol=0, atol=1e-6)

    after = _stack([s for states in kit.dm_states for s in states[1:]])
    actions = jnp.asarray(np.swapaxes(kit.actions, 0, 1).reshape(-1, env.action_size))
    r_base, r_aux = kit.rewards(after, actions)
    np.testing.assert_allclose(
        np.asarray(r_base).reshape(kit.dm_rewards.shape), kit.dm_rewards, rtol=0, atol=PARITY_ATOL
    )
    np.testing.assert_allclose(
        np.asarray(r_aux), -np.abs(np.asarray(actions)).sum(-1), rtol=0, atol=1e-5
    )
    # r_aux is taken on the applied (clipped) action.
    _, r_aux_big = kit.rewards(_take(after, slice(0, B)), jnp.full((B, env.action_size), 3.0))
    np.testing.assert_allclose(np.asarray(r_aux_big), -env.action_size, rtol=0, atol=1e-6)


def test_reward_varies_in_parity_states(kit):
    """The parity states exercise the reward (not only its zero region)."""
    if kit.name == "pendulum-swingup":
        # Margin 0: the reward is 1 within 8 degrees of upright. Check both
        # sides of the bound on hand-made dm_control states.
        dm = kit.load(0)
        dm.reset()
        env = kit.env
        for angle in (0.0, 0.1, 0.139, 0.141, 0.2, 3.0, -0.139, -0.141):
            with dm.physics.reset_context():
                dm.physics.named.data.qpos["hinge"] = angle
            r_base, _ = env.rewards(env.state_from_physics(dm.physics), jnp.zeros(1))
            assert float(r_base) == dm.task.get_reward(dm.physics), angle
            np.testing.assert_allclose(
                np.asarray(env.observe(env.state_from_physics(dm.physics))),
                _flat(dm.task.get_observation(dm.physics)),
                atol=PARITY_ATOL,
            )
    else:
        assert np.ptp(kit.dm_rewards) > 0.05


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
        want = dm_rewards.tolerance(x, bounds, margin, sigmoid, v)
        got = np.asarray(tolerance(jnp.asarray(x, jnp.float32), bounds, margin, sigmoid, v))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
        assert np.all(np.isfinite(got))


def test_pendulum_energy_flag_changes_nothing():
    """The port clears pendulum's `energy` flag (MJX lacks it): same MuJoCo trajectory."""
    env = envs.make("pendulum-swingup")
    assert not env.mj_model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_ENERGY
    xml, assets = suite.pendulum.get_model_and_assets()
    with_flag = mujoco.MjModel.from_xml_string(xml, assets)
    assert with_flag.opt.enableflags & mujoco.mjtEnableBit.mjENBL_ENERGY
    rng = np.random.default_rng(1)
    datas = [mujoco.MjData(m) for m in (with_flag, env.mj_model)]
    for d in datas:
        d.qpos[:] = 2.5
    for _ in range(200):
        u = rng.uniform(-1, 1, 1)
        for m, d in zip((with_flag, env.mj_model), datas, strict=True):
            d.ctrl[:] = u
            mujoco.mj_step(m, d)
    for f in ("qpos", "qvel", "xmat", "qacc"):
        np.testing.assert_array_equal(getattr(datas[0], f), getattr(datas[1], f))


# ------------------------------------------------------------------- dynamics


def test_dynamics_close_to_dm_control(kit):
    """From dm_control's reset states, the MJX rollout tracks dm_control's (bound: DYNAMICS)."""
    bound = DYNAMICS[kit.name]
    state = _stack([states[0] for states in kit.dm_states])
    qpos, obs, r_base = [], [], []
    for t in range(bound["steps"]):
        state = kit.step(state, jnp.asarray(kit.actions[t]))
        qpos.append(np.asarray(state.data.physics.qpos))
        obs.append(np.asarray(state.obs))
        r_base.append(np.asarray(state.r_base))
    qpos = np.swapaxes(np.asarray(qpos), 0, 1)  # (B, steps, nq)
    err = np.abs(qpos - kit.dm_qpos).max(axis=(0, 2))
    print(f"{kit.name}: max |qpos err| at steps 1,10,20,...: {err[::10]} (final {err[-1]:.2e})")
    assert err.max() <= bound["qpos"], err
    # Over the first steps, before any divergence, observation and reward match too.
    obs = np.swapaxes(np.asarray(obs), 0, 1)
    np.testing.assert_allclose(obs[:, :5], kit.dm_obs[:, 1:6], rtol=0, atol=1e-3)
    np.testing.assert_allclose(
        np.swapaxes(np.asarray(r_base), 0, 1)[:, :5], kit.dm_rewards[:, :5], rtol=0, atol=1e-3
    )
    chex.assert_trees_all_equal(state.t, jnp.full((B,), bound["steps"], jnp.int32))


# ----------------------------------------------------------------------- reset


def test_reset_distribution(kit):
    """qpos statistics over vmapped resets match dm_control's initialize_episode."""
    env = kit.env
    dm = kit.load(123)
    dm_qpos = np.asarray([(dm.reset(), dm.physics.data.qpos.copy())[1] for _ in range(N_RESETS_DM)])
    dm_qvel = np.asarray(dm.physics.data.qvel)
    qpos = np.asarray(kit.resets.data.physics.qpos, np.float64)
    chex.assert_shape(qpos, (N_RESETS_MJX, env.mj_model.nq))
    np.testing.assert_array_equal(np.asarray(kit.resets.data.physics.qvel), 0.0)
    np.testing.assert_array_equal(dm_qvel, 0.0)
    for j in range(env.mj_model.nq):
        if np.ptp(dm_qpos[:, j]) == 0:  # not randomised by dm_control
            np.testing.assert_allclose(qpos[:, j], dm_qpos[0, j], atol=1e-7, err_msg=f"qpos[{j}]")
            continue
        lo, hi = dm_qpos[:, j].min(), dm_qpos[:, j].max()
        width = hi - lo
        assert qpos[:, j].min() >= lo - 0.05 * width and qpos[:, j].max() <= hi + 0.05 * width
        p = stats.ks_2samp(qpos[:, j], dm_qpos[:, j]).pvalue
        assert p > 1e-3, f"qpos[{j}]: KS p={p:.2g}"
        # Uniform draws: mean and std within a few standard errors.
        se = dm_qpos[:, j].std() / np.sqrt(N_RESETS_DM)
        assert abs(qpos[:, j].mean() - dm_qpos[:, j].mean()) < 4 * se, f"qpos[{j}] mean"
        assert qpos[:, j].std() == pytest.approx(dm_qpos[:, j].std(), rel=0.15), f"qpos[{j}] std"
    # Fresh keys give fresh states.
    assert np.unique(qpos.round(6), axis=0).shape[0] == N_RESETS_MJX


def test_reset_observation_matches_dm_control(kit):
    """Our reset's first observation equals dm_control's on the same initial qpos."""
    env = kit.env
    dm = kit.load(0)
    dm.reset()
    for i in range(8):
        state = _take(kit.resets, i)
        with dm.physics.reset_context():
            dm.physics.data.qpos[:] = np.asarray(state.data.physics.qpos, np.float64)
        np.testing.assert_allclose(
            np.asarray(state.obs), _flat(dm.task.get_observation(dm.physics)), atol=PARITY_ATOL
        )
    for f in ("r_base", "r_aux", "r_outcome", "terminated", "truncated", "t"):
        np.testing.assert_array_equal(np.asarray(getattr(kit.resets, f)), 0)
    assert kit.resets.info == {}
    chex.assert_shape(kit.resets.obs, (N_RESETS_MJX, env.observation_size))
    assert kit.resets.obs.dtype == jnp.float32


# -------------------------------------------------------------- jit, vmap, NaN


def test_long_random_rollout_is_finite(kit):
    env = kit.env
    state = _take(kit.resets, slice(0, B))
    key = jax.random.PRNGKey(1)
    n = 300
    for _ in range(n):
        key, sub = jax.random.split(key)
        state = kit.step(state, jax.random.uniform(sub, (B, env.action_size), minval=-1, maxval=1))
        chex.assert_tree_all_finite((state.data.physics.qpos, state.data.physics.qvel, state.obs))
        chex.assert_tree_all_finite((state.r_base, state.r_aux))
        r_base, r_aux = np.asarray(state.r_base), np.asarray(state.r_aux)
        assert np.all((r_base >= 0) & (r_base <= 1))
        assert np.all((r_aux <= 0) & (r_aux >= -env.action_size))
    chex.assert_shape(state.obs, (B, env.observation_size))
    chex.assert_trees_all_equal(state.t, jnp.full((B,), n, jnp.int32))
    np.testing.assert_array_equal(np.asarray(state.truncated), 0)
    np.testing.assert_array_equal(np.asarray(state.terminated), 0)
    assert state.info == {}


def test_truncation_at_episode_length(kit):
    env = kit.env
    state = _take(kit.resets, slice(0, B))
    t = jnp.asarray([env.episode_length - 1, env.episode_length - 2, 0, 500], jnp.int32)
    nxt = kit.step(state.replace(t=t), jnp.zeros((B, env.action_size)))
    np.testing.assert_array_equal(np.asarray(nxt.t), np.asarray(t) + 1)
    np.testing.assert_array_equal(np.asarray(nxt.truncated), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(nxt.terminated), 0.0)


# ------------------------------------------------------------ base helpers


def test_sample_until_no_contact():
    """The jit rejection loop (finger, ball_in_cup) accepts only contact-free states."""
    env = envs.make("walker-run")
    z = env.qpos_adr("rootz")

    def sample(key, physics):  # torso height 1.3 + rootz; the legs reach ~1.3 below it
        ka, kb = jax.random.split(key)
        qpos = env.randomize_limited_and_rotational_joints(ka, physics.qpos)
        return physics.replace(qpos=qpos.at[z].set(jax.random.uniform(kb, (), minval=-1.0)))

    def reset(key):
        physics = mjx.make_data(env.model)
        physics = env.sample_until_no_contact(key, physics, sample, max_tries=100)
        return physics.qpos, env.penetrating(physics)

    qpos, pen = jax.jit(jax.vmap(reset))(jax.random.split(jax.random.PRNGKey(0), 16))
    assert not np.any(np.asarray(pen))
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    ncon = []
    for q in np.asarray(qpos, np.float64):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        ncon.append(d.ncon)
    assert ncon == [0] * len(ncon)
    # Without rejection about half the draws penetrate the floor.
    raw = jax.jit(
        jax.vmap(lambda k: env.penetrating(env.after_reset(sample(k, mjx.make_data(env.model)))))
    )(jax.random.split(jax.random.PRNGKey(1), 16))
    assert 0 < np.asarray(raw).sum() < 16
