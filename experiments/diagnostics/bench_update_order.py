"""Where one rcjax run loses to Brax's SAC on a 2-core CPU (issue 6): the update, timed alone.

    python -m experiments.diagnostics.bench_update_order --obs 3 --act 1 --updates 1000 --repeats 5

rcjax's SAC update (``rcjax.sac.update``) trains the actor on the critic it
has just updated, as SB3 and CleanRL do; Brax's ``sgd_step`` trains the actor
(and alpha) on the critic from *before* the step, which leaves the critic's
and the actor's passes independent (the hypothesis tested here: that XLA's
CPU runtime overlaps them; measured, it does not pay, see BENCHMARKS.md).
This times 1000 scanned updates at batch
128 (2 x 256 MLPs) of ``sac.update`` against a diagnostic variant that differs
only in that the actor loss reads the old critic, and against Brax's own
``sgd_step`` (its networks and losses: MSE critic loss, an extra actor
forward for alpha). The variant is not offered as an option: it changes the
algorithm. Repeats alternate between the three in one process.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import optax

from rcjax import actor_critic as ac
from rcjax import sac
from rcjax.networks import polyak
from rcjax.types import Batch


def update_old_critic(state: sac.SACState, batch: Batch, key, cfg, hp):
    """``sac.update`` with the actor loss on the critic from before the step (Brax's order)."""
    batch = jax.tree.map(lambda x: x[0], batch)
    action_size = state.action_size
    k_critic, k_actor = jax.random.split(key)
    opt_a, opt_c = ac.optimisers(hp)
    (c_loss, _), critic_params, critic_opt_state = ac.gradient_step(
        sac.critic_loss, opt_c, state.critic_params, state.critic_opt_state,
        state.target_critic_params, state.actor_params, state.log_alpha, batch, k_critic,
        cfg, hp, action_size, has_aux=True)
    (a_loss, a_aux), actor_params, actor_opt_state = ac.gradient_step(
        sac.actor_loss, opt_a, state.actor_params, state.actor_opt_state,
        state.critic_params, state.log_alpha, batch, k_actor, cfg, action_size, has_aux=True)
    _, log_alpha, alpha_opt_state = ac.gradient_step(
        sac.alpha_loss, optax.adam(hp.lr_alpha), state.log_alpha, state.alpha_opt_state,
        a_aux["log_prob"], -float(action_size))
    new = state.replace(
        actor_params=actor_params, critic_params=critic_params,
        target_critic_params=polyak(state.target_critic_params, critic_params, hp.tau),
        log_alpha=log_alpha, actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state, alpha_opt_state=alpha_opt_state)
    return new, {"critic_loss": c_loss, "actor_loss": a_loss}


def brax_sgd_step(obs_size: int, action_size: int, batch: Batch, updates: int):
    """Brax 0.14.2's SAC ``sgd_step`` (its own networks, losses and update
    wrappers, as ``brax.training.agents.sac.train`` builds them), scanned."""
    from brax.training import gradients
    from brax.training.agents.sac import losses, networks
    from brax.training.types import Transition

    net = networks.make_sac_networks(obs_size, action_size)
    alpha_loss, critic_loss, actor_loss = losses.make_losses(net, 1.0, 0.99, action_size)
    opt = optax.adam(3e-4)
    alpha_update = gradients.gradient_update_fn(alpha_loss, opt, pmap_axis_name=None)
    critic_update = gradients.gradient_update_fn(critic_loss, opt, pmap_axis_name=None)
    actor_update = gradients.gradient_update_fn(actor_loss, opt, pmap_axis_name=None)
    kp, kq = jax.random.split(jax.random.PRNGKey(0))
    norm = None  # identity observation preprocessor: the normaliser is unused
    state = {"policy": net.policy_network.init(kp), "q": net.q_network.init(kq),
             "alpha": jnp.asarray(0.0)}
    state["target_q"] = state["q"]
    state.update(opt_p=opt.init(state["policy"]), opt_q=opt.init(state["q"]),
                 opt_a=opt.init(state["alpha"]))
    b = jax.tree.map(lambda x: x[0], batch)
    tr = Transition(observation=b.obs, action=b.action, reward=b.reward,
                    discount=1.0 - b.terminated, next_observation=b.next_obs,
                    extras={"state_extras": {"truncation": jnp.zeros_like(b.reward)},
                            "policy_extras": {}})

    def step(s, key):
        k_a, k_c, k_p = jax.random.split(key, 3)
        a_loss, alpha, opt_a = alpha_update(s["alpha"], s["policy"], norm, tr, k_a,
                                            optimizer_state=s["opt_a"])
        c_loss, q, opt_q = critic_update(s["q"], s["policy"], norm, s["target_q"],
                                         jnp.exp(s["alpha"]), tr, k_c, optimizer_state=s["opt_q"])
        p_loss, policy, opt_p = actor_update(s["policy"], norm, s["q"], jnp.exp(s["alpha"]), tr,
                                             k_p, optimizer_state=s["opt_p"])
        target = jax.tree.map(lambda x, y: x * 0.995 + y * 0.005, s["target_q"], q)
        return dict(policy=policy, q=q, alpha=alpha, target_q=target, opt_p=opt_p,
                    opt_q=opt_q, opt_a=opt_a), c_loss

    run = jax.jit(lambda s, key: jax.lax.scan(step, s, jax.random.split(key, updates)))
    return lambda _state, _batch, key: run(state, key)


def scanned(update, cfg, hp, updates):
    def run(state, batch, key):
        def body(s, k):
            s, m = update(s, batch, k, cfg, hp)
            return s, m["critic_loss"]

        return jax.lax.scan(body, state, jax.random.split(key, updates))

    return jax.jit(run)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--obs", type=int, default=3)
    p.add_argument("--act", type=int, default=1)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--updates", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    cfg, hp = sac.SACConfig(hidden=(256, 256)), sac.SACParams()
    state = sac.init(jax.random.PRNGKey(0), args.obs, args.act, cfg, hp)
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    b = args.batch
    batch = Batch(obs=jax.random.normal(k[0], (1, b, args.obs)),
                  action=jax.random.uniform(k[1], (1, b, args.act), minval=-1, maxval=1),
                  reward=jax.random.normal(k[2], (1, b)),
                  next_obs=jax.random.normal(k[3], (1, b, args.obs)),
                  terminated=jnp.zeros((1, b)))
    fns = {"rcjax (actor on new critic)": scanned(sac.update, cfg, hp, args.updates),
           "Brax order (actor on old critic)": scanned(update_old_critic, cfg, hp, args.updates),
           "Brax 0.14.2 sgd_step": brax_sgd_step(args.obs, args.act, batch, args.updates)}
    for f in fns.values():
        jax.block_until_ready(f(state, batch, jax.random.PRNGKey(2)))  # compile
    times = {name: [] for name in fns}
    for r in range(args.repeats):
        for name, f in fns.items():
            t = time.perf_counter()
            jax.block_until_ready(f(state, batch, jax.random.PRNGKey(3 + r)))
            times[name].append(time.perf_counter() - t)
    device = jax.devices()[0]
    print(f"{args.updates} updates, batch {b}, obs {args.obs}, act {args.act}, "
          f"{getattr(device, 'device_kind', device.platform)}")
    for name, ts in times.items():
        best = min(ts)
        print(f"{name:<34} {1e3 * best / args.updates:7.3f} ms/update (best of {args.repeats}), "
              f"median {1e3 * sorted(ts)[len(ts) // 2] / args.updates:7.3f}")


if __name__ == "__main__":
    main()
