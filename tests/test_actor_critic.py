"""The parts SAC and TD3 share: the gradient step against closed-form SGD and
Adam steps, the state's action size, and the algorithm protocol the trainer
relies on."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from rcjax import actor_critic as ac
from rcjax import sac, td3


def quadratic(params, target):
    """``sum (p - target)^2``; aux: the mean of ``p``."""
    return jnp.sum((params["w"] - target) ** 2), {"mean": jnp.mean(params["w"])}


def test_gradient_step_is_one_sgd_step_on_the_loss():
    params, target = {"w": jnp.array([1.0, -2.0])}, jnp.array([0.5, 0.5])
    opt = optax.sgd(0.1)
    (loss, aux), new, _ = ac.gradient_step(quadratic, opt, params, opt.init(params), target,
                                           has_aux=True)
    # loss 0.25 + 6.25; grad 2 (p - target) = [1, -5]; p - 0.1 grad
    np.testing.assert_allclose(loss, 6.5)
    np.testing.assert_allclose(aux["mean"], -0.5)
    np.testing.assert_allclose(new["w"], [0.9, -1.5], rtol=1e-6)


def test_gradient_step_without_aux_returns_the_loss_and_carries_the_optimiser_state():
    params, target = jnp.array([3.0]), jnp.array([0.0])
    opt = optax.adam(0.01)
    loss, new, state = ac.gradient_step(lambda p, t: jnp.sum((p - t) ** 2), opt, params,
                                        opt.init(params), target)
    np.testing.assert_allclose(loss, 9.0)
    np.testing.assert_allclose(new, [2.99], rtol=1e-6)  # Adam's first step is lr * sign(g)
    loss, new, _ = ac.gradient_step(lambda p, t: jnp.sum((p - t) ** 2), opt, new, state, target)
    np.testing.assert_allclose(loss, 2.99**2, rtol=1e-6)
    np.testing.assert_allclose(new, [2.98], rtol=1e-5)


@pytest.mark.parametrize("algo", [sac, td3])
def test_sac_and_td3_are_algorithms(algo):
    assert isinstance(algo, ac.Algorithm)


@pytest.mark.parametrize("algo, cfg, hp", [(sac, sac.SACConfig(hidden=(8,)), sac.SACParams()),
                                           (td3, td3.TD3Config(hidden=(8,)), td3.TD3Params())])
def test_the_state_knows_its_action_size(algo, cfg, hp):
    # A static field: vmapped init keeps it one int, not a leaf of shape [runs].
    states = jax.vmap(lambda k: algo.init(k, 3, 2, cfg, hp))(jax.random.split(jax.random.key(0)))
    assert states.action_size == 2
    state = jax.tree.map(lambda x: x[0], states)
    a = algo.act(state, jnp.zeros((5, 3)), jax.random.key(1), cfg, hp, step=0)
    assert a.shape == (5, 2)
