"""RC-TD3 (paper appendix "RL Algorithms", RC-TD3) against hand-computed numpy values."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from np_oracle import check_vmapped_update, np64, np_huber, np_mlp, np_twin, perturb

from rcjax import td3
from rcjax.types import Batch

OBS, ACT, B = 3, 2, 6
CFG = td3.TD3Config(hidden=(8,))
update = jax.jit(td3.update, static_argnums=3)  # one compile serves every test


# ---------------------------------------------------------------- numpy oracle
def np_actor(params, obs):
    return np.tanh(np_mlp(params["params"]["MLP_0"], obs))


def make_state(hp=None, seed=0, cfg=CFG):
    hp = td3.TD3Params() if hp is None else hp
    k = jax.random.split(jax.random.key(seed), 5)
    s = td3.init(k[0], OBS, ACT, cfg, hp)
    return s.replace(actor_params=perturb(s.actor_params, k[1]),
                     target_actor_params=perturb(s.target_actor_params, k[2]),
                     critic_params=perturb(s.critic_params, k[3]),
                     target_critic_params=perturb(s.target_critic_params, k[4]))


def make_batch(seed=1, shape=(B,), terminated=None):
    k = jax.random.split(jax.random.key(seed), 5)
    n = int(np.prod(shape))
    term = (jnp.arange(n).reshape(shape) % 2).astype(jnp.float32)
    return Batch(obs=jax.random.normal(k[0], (*shape, OBS)),
                 action=jax.random.uniform(k[1], (*shape, ACT), minval=-1, maxval=1),
                 reward=3.0 * jax.random.normal(k[2], shape),  # errors on both Huber branches
                 next_obs=jax.random.normal(k[3], (*shape, OBS)),
                 terminated=term if terminated is None else terminated)


def adam_count(opt_state):
    return int(opt_state[0].count)


# ---------------------------------------------------------------------- tests
def test_init_targets_equal_online():
    s = td3.init(jax.random.key(0), OBS, ACT, CFG, td3.TD3Params())
    chex.assert_trees_all_equal(s.target_actor_params, s.actor_params)
    chex.assert_trees_all_equal(s.target_critic_params, s.critic_params)
    assert td3.steps_per_update(CFG) == 2
    assert td3.steps_per_update(td3.TD3Config(policy_delay=3)) == 3


def test_exploration_sigma_anneal():
    const = td3.TD3Params()
    for t in (0, 10, 10**6):
        np.testing.assert_allclose(td3.exploration_sigma(const, t), 0.1, rtol=1e-6)
    hp = td3.TD3Params(expl_noise_start=0.9, expl_noise_end=0.1, expl_noise_steps=250_000.0)
    sig = jax.jit(td3.exploration_sigma)(hp, jnp.array([0, 125_000, 250_000, 10**6]))
    np.testing.assert_allclose(sig, [0.9, 0.5, 0.1, 0.1], rtol=1e-5)


def test_act_noise_and_clipping():
    s = make_state()
    obs = jax.random.normal(jax.random.key(0), (4, 5, OBS))
    hp = td3.TD3Params()
    pi = np_actor(s.actor_params, np64(obs))
    det = td3.act(s, obs, jax.random.key(1), CFG, hp, step=0, deterministic=True)
    assert det.shape == (4, 5, ACT)
    np.testing.assert_allclose(det, pi, atol=1e-5)
    key = jax.random.key(2)
    a = td3.act(s, obs, key, CFG, hp, step=0)
    eps = np64(jax.random.normal(key, pi.shape))
    np.testing.assert_allclose(a, np.clip(pi + 0.1 * eps, -1, 1), atol=1e-5)
    loud = td3.TD3Params(expl_noise_start=5.0, expl_noise_end=0.0, expl_noise_steps=100.0)
    a = td3.act(s, obs, key, CFG, loud, step=50)  # sigma(50) = 2.5
    np.testing.assert_allclose(a, np.clip(pi + 2.5 * eps, -1, 1), atol=1e-5)
    assert jnp.all(jnp.abs(a) <= 1.0) and jnp.any(jnp.abs(a) == 1.0)


def test_target_noise_is_clipped():
    s = make_state()
    obs = jax.random.normal(jax.random.key(0), (256, OBS))
    key = jax.random.key(3)
    last = s.target_actor_params["params"]["MLP_0"]["Dense_1"]

    def with_last(kernel, bias):
        p = jax.tree.map(lambda x: x, s.target_actor_params)  # fresh containers
        p["params"]["MLP_0"]["Dense_1"] = {"kernel": kernel, "bias": bias}
        return p

    # zero last layer -> pi_targ(s') = tanh(0) = 0, so a' is the clipped noise itself
    zero = with_last(jnp.zeros_like(last["kernel"]), jnp.zeros_like(last["bias"]))
    hp = td3.TD3Params(target_noise=1e6, noise_clip=0.3)
    a = td3.target_action(zero, obs, key, CFG, hp, ACT)
    np.testing.assert_allclose(jnp.abs(a), 0.3, rtol=1e-6)
    # saturated policy: pi + noise is clipped back into [-1, 1]
    sat = with_last(jnp.zeros_like(last["kernel"]), jnp.full_like(last["bias"], 20.0))
    a = td3.target_action(sat, obs, key, CFG, td3.TD3Params(), ACT)
    assert jnp.all(a <= 1.0) and jnp.any(a == 1.0) and jnp.all(a >= 0.5 - 1e-6)
    # general case against numpy
    hp = td3.TD3Params(target_noise=0.4, noise_clip=0.5)
    a = td3.target_action(s.target_actor_params, obs, key, CFG, hp, ACT)
    pi = np_actor(s.target_actor_params, np64(obs))
    eps = np64(jax.random.normal(key, pi.shape))
    assert np.any(np.abs(0.4 * eps) > 0.5)  # the noise clip is exercised
    ref = np.clip(pi + np.clip(0.4 * eps, -0.5, 0.5), -1, 1)
    np.testing.assert_allclose(a, ref, atol=1e-5)


def test_critic_loss_matches_numpy():
    hp = td3.TD3Params(gamma=0.9, target_noise=0.3, noise_clip=0.4)
    s, batch, key = make_state(hp), make_batch(), jax.random.key(7)
    loss, aux = td3.critic_loss(s.critic_params, s.target_critic_params, s.target_actor_params,
                                batch, key, CFG, hp, ACT)
    pi = np_actor(s.target_actor_params, np64(batch.next_obs))
    eps = np64(jax.random.normal(key, pi.shape))
    a2 = np.clip(pi + np.clip(0.3 * eps, -0.4, 0.4), -1, 1)
    q_next = np_twin(s.target_critic_params, np64(batch.next_obs), a2).min(-1)
    y = np64(batch.reward) + 0.9 * (1 - np64(batch.terminated)) * q_next
    q = np_twin(s.critic_params, np64(batch.obs), np64(batch.action))
    err = q - y[:, None]
    assert np.any(np.abs(err) > 1) and np.any(np.abs(err) < 1)
    np.testing.assert_allclose(loss, np_huber(err).mean(0).sum(), atol=1e-5)
    np.testing.assert_allclose(aux["q_mean"], q.mean(), atol=1e-5)
    y_impl = td3.critic_target(s.target_critic_params, s.target_actor_params, batch, key, CFG,
                               hp, ACT)
    np.testing.assert_allclose(y_impl, y, atol=1e-5)


def test_critic_target_terminated_vs_not():
    hp = td3.TD3Params()
    s, key = make_state(hp), jax.random.key(2)
    done = make_batch(terminated=jnp.ones(B))
    y = td3.critic_target(s.target_critic_params, s.target_actor_params, done, key, CFG, hp, ACT)
    np.testing.assert_array_equal(y, done.reward)  # exactly r
    live = done.replace(terminated=jnp.zeros(B))
    y = td3.critic_target(s.target_critic_params, s.target_actor_params, live, key, CFG, hp, ACT)
    pi = np_actor(s.target_actor_params, np64(live.next_obs))
    eps = np64(jax.random.normal(key, pi.shape))
    a2 = np.clip(pi + np.clip(0.2 * eps, -0.5, 0.5), -1, 1)
    boot = np_twin(s.target_critic_params, np64(live.next_obs), a2).min(-1)
    assert np.all(np.abs(boot) > 1e-3)
    np.testing.assert_allclose(y, np64(live.reward) + 0.99 * boot, atol=1e-5)


def test_actor_loss_is_minus_q1():
    s, batch = make_state(), make_batch()
    loss = td3.actor_loss(s.actor_params, s.critic_params, batch, CFG, ACT)
    q = np_twin(s.critic_params, np64(batch.obs), np_actor(s.actor_params, np64(batch.obs)))
    np.testing.assert_allclose(loss, -q[:, 0].mean(), atol=1e-5)
    assert not np.allclose(q[:, 0], q.min(-1))  # Q1, not min Q


def _manual_cycle(s, batch, key, hp):
    """policy_delay critic steps (targets fixed), one actor step on the last sub-batch, Polyak."""
    opt_c, opt_a = optax.adam(hp.lr_critic), optax.adam(hp.lr_actor)
    critic, oc = s.critic_params, s.critic_opt_state
    losses = []
    for i, k in enumerate(jax.random.split(key, CFG.policy_delay)):
        sub = jax.tree.map(lambda x, i=i: x[i], batch)
        loss, g = jax.value_and_grad(lambda c, sub=sub, k=k: td3.critic_loss(
            c, s.target_critic_params, s.target_actor_params, sub, k, CFG, hp, ACT)[0])(critic)
        u, oc = opt_c.update(g, oc)
        critic = optax.apply_updates(critic, u)
        losses.append(loss)
    last = jax.tree.map(lambda x: x[-1], batch)
    a_loss, g = jax.value_and_grad(td3.actor_loss)(s.actor_params, critic, last, CFG, ACT)
    u, oa = opt_a.update(g, s.actor_opt_state)
    actor = optax.apply_updates(s.actor_params, u)
    return s.replace(actor_params=actor, critic_params=critic, actor_opt_state=oa,
                     critic_opt_state=oc), jnp.mean(jnp.stack(losses)), a_loss


def test_update_delay_cycle_and_polyak():
    hp = td3.TD3Params(tau=0.9, lr_actor=1e-2, lr_critic=2e-2)
    s, key = make_state(hp), jax.random.key(5)
    batch = make_batch(shape=(CFG.policy_delay, B))
    new, m = update(s, batch, key, CFG, hp)
    ref, c_loss, a_loss = jax.jit(_manual_cycle)(s, batch, key, hp)
    for name in ("actor_params", "critic_params", "actor_opt_state", "critic_opt_state"):
        chex.assert_trees_all_close(getattr(new, name), getattr(ref, name), atol=1e-6)
    # actor stepped once, critic policy_delay times
    assert adam_count(new.actor_opt_state) == 1
    assert adam_count(new.critic_opt_state) == CFG.policy_delay
    # Polyak of both targets, once per call, from the final online networks
    for t, o in (("target_actor_params", "actor_params"),
                 ("target_critic_params", "critic_params")):
        expect = jax.tree.map(lambda a, b: 0.9 * np64(a) + 0.1 * np64(b), getattr(s, t),
                              getattr(new, o))
        chex.assert_trees_all_close(getattr(new, t), expect, atol=1e-7)
    np.testing.assert_allclose(m["critic_loss"], c_loss, atol=1e-6)
    np.testing.assert_allclose(m["actor_loss"], a_loss, atol=1e-6)
    np.testing.assert_allclose(m["actor_fit_loss"], a_loss, atol=1e-6)
    assert set(m) == {"critic_loss", "actor_loss", "actor_fit_loss", "q_mean"}
    assert all(v.shape == () and v.dtype == jnp.float32 for v in m.values())


def test_update_counts_over_calls_and_other_delay():
    cfg = td3.TD3Config(hidden=(8,), policy_delay=3)
    hp = td3.TD3Params()
    s = td3.init(jax.random.key(0), OBS, ACT, cfg, hp)
    step = jax.jit(td3.update, static_argnums=3)
    for i in range(2):
        s, _ = step(s, make_batch(seed=i, shape=(3, B)), jax.random.key(i), cfg, hp)
    assert adam_count(s.actor_opt_state) == 2 and adam_count(s.critic_opt_state) == 6
    with pytest.raises(ValueError):
        td3.update(s, make_batch(shape=(2, B)), jax.random.key(0), cfg, hp)


def test_jit_vmap_over_state_and_hp():
    n = 3
    lrs = jnp.array([1e-4, 1e-3, 1e-2])
    base = td3.TD3Params()
    hp = jax.tree.map(lambda x: jnp.full((n,), x, jnp.float32), base)
    hp = hp.replace(lr_actor=lrs, lr_critic=lrs)
    keys = jnp.stack([jax.random.key(0)] * n)
    states = jax.jit(jax.vmap(lambda k, h: td3.init(k, OBS, ACT, CFG, h)))(keys, hp)
    batch = jax.tree.map(lambda x: jnp.stack([x] * n), make_batch(shape=(2, B)))

    check_vmapped_update(td3.update, update, CFG, states, batch, hp, run=2)
