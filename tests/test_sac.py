"""RC-SAC (paper appendix "RL Algorithms", RC-SAC) against hand-computed numpy values."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from np_oracle import check_vmapped_update, np64, np_huber, np_mlp, np_twin, perturb

from rcjax import sac
from rcjax.types import Batch

OBS, ACT, B = 3, 2, 6
CFG = sac.SACConfig(hidden=(8,))
LOG_2PI = math.log(2 * math.pi)
update = jax.jit(sac.update, static_argnums=3)  # one compile serves every test


# ---------------------------------------------------------------- numpy oracle
def np_actor(params, obs):
    out = np_mlp(params["params"]["MLP_0"], obs)
    mean, raw = out[..., :ACT], out[..., ACT:]
    return mean, -5.0 + 3.5 * (np.tanh(raw) + 1.0)


def np_sample(params, obs, key):
    """a = tanh(u), u = mean + std * eps, eps drawn as the implementation documents."""
    mean, log_std = np_actor(params, obs)
    eps = np.asarray(jax.random.normal(key, mean.shape), np.float64)
    u = mean + np.exp(log_std) * eps
    gauss = -0.5 * ((u - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * LOG_2PI
    return np.tanh(u), np.sum(gauss - np.log(1.0 - np.tanh(u) ** 2), -1)


# ------------------------------------------------------------------- fixtures
def make_state(hp=None, seed=0):
    hp = sac.SACParams() if hp is None else hp
    k0, k1, k2, k3 = jax.random.split(jax.random.key(seed), 4)
    s = sac.init(k0, OBS, ACT, CFG, hp)
    return s.replace(actor_params=perturb(s.actor_params, k1),
                     critic_params=perturb(s.critic_params, k2),
                     target_critic_params=perturb(s.target_critic_params, k3))


def make_batch(seed=1, n=B, terminated=None):
    k = jax.random.split(jax.random.key(seed), 5)
    term = (jnp.arange(n) % 2).astype(jnp.float32) if terminated is None else terminated
    return Batch(obs=jax.random.normal(k[0], (n, OBS)),
                 action=jax.random.uniform(k[1], (n, ACT), minval=-1, maxval=1),
                 reward=3.0 * jax.random.normal(k[2], (n,)),  # errors on both Huber branches
                 next_obs=jax.random.normal(k[3], (n, OBS)),
                 terminated=term)


def stack1(batch):
    return jax.tree.map(lambda x: x[None], batch)


# ---------------------------------------------------------------------- tests
def test_init_alpha_and_targets():
    hp = sac.SACParams(alpha_init=0.5)
    s = sac.init(jax.random.key(0), OBS, ACT, CFG, hp)
    assert s.log_alpha.dtype == jnp.float32 and s.log_alpha.shape == ()
    np.testing.assert_allclose(jnp.exp(s.log_alpha), 0.5, rtol=1e-6)
    chex.assert_trees_all_equal(s.target_critic_params, s.critic_params)
    assert sac.steps_per_update(CFG) == sac.STEPS_PER_UPDATE == 1
    _, m = update(s, stack1(make_batch()), jax.random.key(1), CFG, hp)
    np.testing.assert_allclose(m["alpha"], 0.5, rtol=1e-6)
    np.testing.assert_allclose(jnp.exp(sac.init(jax.random.key(0), OBS, ACT, CFG,
                                                sac.SACParams()).log_alpha), 1.0)


def test_critic_loss_matches_numpy():
    hp = sac.SACParams(gamma=0.9)
    s, batch, key = make_state(hp), make_batch(), jax.random.key(7)
    log_alpha = jnp.log(jnp.float32(0.3))
    loss, aux = sac.critic_loss(s.critic_params, s.target_critic_params, s.actor_params,
                                log_alpha, batch, key, CFG, hp, ACT)
    a2, lp2 = np_sample(s.actor_params, np64(batch.next_obs), key)
    q_next = np_twin(s.target_critic_params, np64(batch.next_obs), a2).min(-1)
    y = np64(batch.reward) + 0.9 * (1 - np64(batch.terminated)) * (q_next - 0.3 * lp2)
    q = np_twin(s.critic_params, np64(batch.obs), np64(batch.action))
    err = q - y[:, None]
    assert np.any(np.abs(err) > 1) and np.any(np.abs(err) < 1)
    ref = np_huber(err).mean(0).sum()
    np.testing.assert_allclose(loss, ref, atol=1e-5)
    np.testing.assert_allclose(aux["q_mean"], q.mean(), atol=1e-5)
    y_impl = sac.critic_target(s.target_critic_params, s.actor_params, log_alpha, batch, key,
                               CFG, hp, ACT)
    np.testing.assert_allclose(y_impl, y, atol=1e-5)


def test_critic_target_terminated_vs_not():
    hp = sac.SACParams(gamma=0.99)
    s, key = make_state(hp), jax.random.key(2)
    done = make_batch(terminated=jnp.ones(B))
    y = sac.critic_target(s.target_critic_params, s.actor_params, s.log_alpha, done, key,
                          CFG, hp, ACT)
    np.testing.assert_array_equal(y, done.reward)  # exactly r
    live = done.replace(terminated=jnp.zeros(B))
    y = sac.critic_target(s.target_critic_params, s.actor_params, s.log_alpha, live, key,
                          CFG, hp, ACT)
    a2, lp2 = np_sample(s.actor_params, np64(live.next_obs), key)
    boot = np_twin(s.target_critic_params, np64(live.next_obs), a2).min(-1) - lp2  # alpha = 1
    assert np.all(np.abs(boot) > 1e-3)
    np.testing.assert_allclose(y, np64(live.reward) + 0.99 * boot, atol=1e-5)


def test_critic_loss_gradient_does_not_reach_target():
    s, batch, key = make_state(), make_batch(), jax.random.key(0)
    g = jax.grad(lambda t: sac.critic_loss(s.critic_params, t, s.actor_params, s.log_alpha,
                                           batch, key, CFG, sac.SACParams(), ACT)[0])(
        s.target_critic_params)
    assert all(float(jnp.abs(x).max()) == 0.0 for x in jax.tree.leaves(g))


def test_actor_loss_matches_numpy():
    s, batch, key = make_state(), make_batch(), jax.random.key(11)
    log_alpha = jnp.log(jnp.float32(0.2))
    loss, aux = sac.actor_loss(s.actor_params, s.critic_params, log_alpha, batch, key, CFG, ACT)
    a, lp = np_sample(s.actor_params, np64(batch.obs), key)
    min_q = np_twin(s.critic_params, np64(batch.obs), a).min(-1)
    np.testing.assert_allclose(loss, np.mean(0.2 * lp - min_q), atol=1e-5)
    np.testing.assert_allclose(aux["fit"], np.mean(-min_q), atol=1e-5)
    np.testing.assert_allclose(aux["log_prob"], lp.mean(), atol=1e-5)


def test_alpha_loss_value_and_gradient_sign():
    target = -float(ACT)
    log_alpha = jnp.log(jnp.float32(0.5))
    log_prob = jnp.array([-1.0, 0.5, 3.0])
    ref = np.mean(-0.5 * (np64(log_prob) + target))
    np.testing.assert_allclose(sac.alpha_loss(log_alpha, log_prob, target), ref, atol=1e-6)
    g = jax.grad(sac.alpha_loss)(log_alpha, log_prob, target)
    np.testing.assert_allclose(g, ref, atol=1e-6)  # d/dlog_alpha of alpha * c is alpha * c
    # entropy (-log_prob) above target -> positive gradient -> alpha decreases; below -> rises
    assert jax.grad(sac.alpha_loss)(log_alpha, jnp.array([0.0]), target) > 0
    assert jax.grad(sac.alpha_loss)(log_alpha, jnp.array([5.0]), target) < 0


def test_alpha_decreases_when_entropy_above_target():
    hp = sac.SACParams(lr_alpha=1e-2)
    s = sac.init(jax.random.key(0), OBS, ACT, CFG, hp)
    s2, m = update(s, stack1(make_batch()), jax.random.key(1), CFG, hp)
    assert m["entropy"] > -ACT
    assert jnp.exp(s2.log_alpha) < 1.0
    np.testing.assert_allclose(s2.log_alpha, -1e-2, rtol=1e-3)  # Adam's first step is ~lr


def test_update_is_critic_actor_alpha_polyak():
    hp = sac.SACParams(tau=0.9, lr_actor=1e-2, lr_critic=2e-2, lr_alpha=3e-2)
    s, batch, key = make_state(hp), make_batch(), jax.random.key(5)
    new, m = update(s, stack1(batch), key, CFG, hp)
    manual = jax.jit(_manual_update)(s, batch, key, hp)
    chex.assert_trees_all_close(new, manual[0], atol=1e-6)
    for name, value in manual[1].items():
        np.testing.assert_allclose(m[name], value, atol=1e-6)
    # Polyak: target = tau * old_target + (1 - tau) * new_online
    expect = jax.tree.map(lambda t, o: 0.9 * np64(t) + 0.1 * np64(o),
                          s.target_critic_params, new.critic_params)
    chex.assert_trees_all_close(new.target_critic_params, expect, atol=1e-7)
    assert set(m) == {"critic_loss", "actor_loss", "actor_fit_loss", "q_mean", "alpha",
                      "entropy"}
    assert all(v.shape == () and v.dtype == jnp.float32 for v in m.values())


def _manual_update(s, batch, key, hp):
    """The documented order, spelled out: critic, actor on the new critic, alpha, Polyak."""
    k_c, k_a = jax.random.split(key)
    (c_loss, c_aux), gc = jax.value_and_grad(sac.critic_loss, has_aux=True)(
        s.critic_params, s.target_critic_params, s.actor_params, s.log_alpha, batch, k_c,
        CFG, hp, ACT)
    uc, oc = optax.adam(2e-2).update(gc, s.critic_opt_state)
    critic = optax.apply_updates(s.critic_params, uc)
    (a_loss, a_aux), ga = jax.value_and_grad(sac.actor_loss, has_aux=True)(
        s.actor_params, critic, s.log_alpha, batch, k_a, CFG, ACT)
    ua, oa = optax.adam(1e-2).update(ga, s.actor_opt_state)
    actor = optax.apply_updates(s.actor_params, ua)
    gt = jax.grad(sac.alpha_loss)(s.log_alpha, a_aux["log_prob"], -2.0)
    ut, ot = optax.adam(3e-2).update(gt, s.alpha_opt_state)

    new = s.replace(
        critic_params=critic, actor_params=actor, log_alpha=s.log_alpha + ut,
        target_critic_params=jax.tree.map(lambda t, o: 0.9 * t + 0.1 * o,
                                          s.target_critic_params, critic),
        critic_opt_state=oc, actor_opt_state=oa, alpha_opt_state=ot)
    metrics = {"critic_loss": c_loss, "actor_loss": a_loss, "actor_fit_loss": a_aux["fit"],
               "q_mean": c_aux["q_mean"], "alpha": jnp.exp(s.log_alpha),
               "entropy": -a_aux["log_prob"]}
    return new, metrics


def test_update_rejects_wrong_leading_axis():
    s = make_state()
    with pytest.raises(ValueError):
        sac.update(s, make_batch(), jax.random.key(0), CFG, sac.SACParams())


def test_act_shapes_and_modes():
    s = make_state()
    obs = jax.random.normal(jax.random.key(0), (4, 5, OBS))
    a = sac.act(s, obs, jax.random.key(1), CFG, sac.SACParams(), step=0)
    assert a.shape == (4, 5, ACT) and jnp.all(jnp.abs(a) <= 1)
    a_det = sac.act(s, obs, jax.random.key(1), CFG, sac.SACParams(), step=0, deterministic=True)
    mean, _ = np_actor(s.actor_params, np64(obs))
    np.testing.assert_allclose(a_det, np.tanh(mean), atol=1e-5)
    a_sto, _ = np_sample(s.actor_params, np64(obs), jax.random.key(1))
    np.testing.assert_allclose(a, a_sto, atol=1e-5)


def test_jit_vmap_over_state_and_hp():
    n = 3
    hp = sac.SACParams(lr_actor=jnp.array([1e-4, 1e-3, 1e-2]),
                       lr_critic=jnp.array([1e-4, 1e-3, 1e-2]),
                       lr_alpha=jnp.array([1e-4, 1e-3, 1e-2]),
                       gamma=jnp.full((n,), 0.99), tau=jnp.full((n,), 0.995),
                       alpha_init=jnp.array([1.0, 0.5, 0.1]))
    keys = jnp.stack([jax.random.key(0)] * n)
    states = jax.jit(jax.vmap(lambda k, h: sac.init(k, OBS, ACT, CFG, h)))(keys, hp)
    np.testing.assert_allclose(jnp.exp(states.log_alpha), [1.0, 0.5, 0.1], rtol=1e-6)
    batch = jax.tree.map(lambda x: jnp.stack([x] * n), stack1(make_batch()))

    check_vmapped_update(sac.update, update, CFG, states, batch, hp, run=1)
