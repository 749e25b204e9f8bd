"""Draw a MobileRobot map, its reference path and a policy's trajectory to PNG.

    python -m envs.mobile_robot.render --out map.png [--seed N] [--family F]
    python -m envs.mobile_robot.render --out maps.png --all-families [--seed N]
    python -m envs.mobile_robot.render --out map.png --policy follow

The trajectory comes from a random policy (uniform actions) unless a
``policy_fn`` is passed to :func:`render` (``--policy follow``: a scripted,
obstacle-blind path follower); for a trained actor, e.g.::

    policy_fn = lambda obs, key: actor.apply(params, obs)   # deterministic
    render(env, jax.random.PRNGKey(0), policy_fn, out="eval.png")

``policy_fn(obs, key) -> action`` must be jittable (it runs in ``lax.scan``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs.mobile_robot import maps
from envs.mobile_robot.env import MobileRobot

PolicyFn = Callable[[jax.Array, jax.Array], jax.Array]


def random_policy(obs: jax.Array, key: jax.Array) -> jax.Array:
    del obs
    return jax.random.uniform(key, (2,), jnp.float32, -1.0, 1.0)


def follow_path_policy(obs: jax.Array, key: jax.Array) -> jax.Array:
    """A naive scripted baseline from the observation alone: turn towards the
    next path corner (``obs[169:171]``), drive at ``v_ref`` (slower while the
    corner is far off the heading). Blind to obstacles: it only shows that the
    reference path is drivable (docs/mobile_robot.md gives its success rate
    with the temporary and dynamic obstacles removed)."""
    del key
    err = jnp.arctan2(obs[170], obs[169])
    v = (obs[164] + 1.0) - 0.5  # undo 2 (v - v_min) / (v_max - v_min) - 1
    om = obs[165] * 0.5
    v_des = jnp.where(jnp.abs(err) > 0.6, 0.4, 1.2)
    om_des = jnp.clip(2.0 * err, -0.5, 0.5)
    return jnp.stack([jnp.clip((v_des - v) / 0.2, -1, 1), jnp.clip((om_des - om) / 0.6, -1, 1)])


POLICIES = {"random": random_policy, "follow": follow_path_policy}


def rollout(env: MobileRobot, key: jax.Array, policy_fn: PolicyFn | None = None,
            steps: int | None = None, state=None):
    """One episode from ``env.reset(key)`` (or ``state``): ``(initial state, dict of
    per-step arrays)`` with ``robot (T, 5)``, ``alive (T,)`` (step taken before
    the episode ended), ``r_base``, ``r_aux``, ``r_outcome`` and the info keys."""
    policy_fn = policy_fn or random_policy
    steps = steps or env.episode_length
    k_reset, k_act = jax.random.split(key)

    @jax.jit
    def run(k_reset, k_act, state):
        s0 = env.reset(k_reset) if state is None else state

        def body(carry, k):
            s, done = carry
            nxt = env.step(s, policy_fn(s.obs, k))
            out = dict(robot=nxt.data.robot, alive=~done, r_base=nxt.r_base, r_aux=nxt.r_aux,
                       r_outcome=nxt.r_outcome, **nxt.info)
            ended = done | (jnp.maximum(nxt.terminated, nxt.truncated) > 0)
            return (jax.tree.map(lambda a, b: jnp.where(done, a, b), s, nxt), ended), out

        _, traj = jax.lax.scan(body, (s0, jnp.array(False)), jax.random.split(k_act, steps))
        return s0, traj

    s0, traj = run(k_reset, k_act, state)
    return s0, jax.tree.map(np.asarray, traj)


def _rect(ax, box, **kw):
    from matplotlib.patches import Rectangle
    cx, cy, hx, hy = (float(v) for v in box)
    ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, **kw))


def draw(ax, env: MobileRobot, state, traj=None, title: str | None = None):
    """Draw the map of ``state`` (an initial state) and a trajectory on ``ax``."""
    from matplotlib.patches import Circle

    d = jax.tree.map(np.asarray, state.data)
    o = d.obstacles
    free = np.asarray(env.occupancy(state.data.obstacles))
    ax.imshow(~free.T, origin="lower", extent=(0, maps.WIDTH, 0, maps.HEIGHT), cmap="Greys",
              alpha=0.15, interpolation="nearest")
    swept = np.asarray(maps.swept_box(state.data.obstacles))
    for i in range(maps.N_OBSTACLES):
        if not o.valid[i]:
            continue
        kind = maps.KIND[i]
        if kind == maps.PERMANENT:
            _rect(ax, o.box[i], color="0.2")
        elif kind == maps.TEMPORARY:
            _rect(ax, o.box[i], color="tab:orange", alpha=0.9)
        else:
            _rect(ax, swept[i], fill=False, ls="--", ec="tab:purple", lw=0.8)
            start_box = np.asarray(maps.boxes_at(state.data.obstacles, jnp.float32(0)))[i]
            _rect(ax, start_box, color="tab:purple", alpha=0.8)
    p = d.path
    ax.plot(p.waypoints[:, 0], p.waypoints[:, 1], "-", color="tab:green", lw=1.5,
            label=f"reference path ({float(p.length):.1f} m)")
    n = int(p.n_corners)
    ax.plot(p.corners[1:n - 1, 0], p.corners[1:n - 1, 1], "o", color="tab:green", ms=4)
    ax.plot(*d.start, "o", color="tab:blue", ms=7, label="start")
    ax.add_patch(Circle(tuple(d.goal), env.goal_radius, color="tab:red", alpha=0.3))
    ax.plot(*d.goal, "*", color="tab:red", ms=12, label="goal")
    if traj is not None:
        alive = traj["alive"]
        xy = np.concatenate([d.robot[None, :2], traj["robot"][alive, :2]])
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue", lw=1.2, label="trajectory")
        last = np.nonzero(alive)[0][-1] if alive.any() else None
        if last is not None:
            outcome = ("success" if traj["success"][last] else "collision"
                       if traj["collision"][last] else "timeout" if traj["timeout"][last] else "")
            ax.add_patch(Circle(tuple(xy[-1]), 0.5, fill=False, ec="tab:blue"))
            ax.text(xy[-1, 0], xy[-1, 1] + 0.8, outcome, ha="center", fontsize=7)
    ax.set_xlim(-0.5, maps.WIDTH + 0.5)
    ax.set_ylim(-0.5, maps.HEIGHT + 0.5)
    ax.set_aspect("equal")
    ax.plot([0, maps.WIDTH, maps.WIDTH, 0, 0], [0, 0, maps.HEIGHT, maps.HEIGHT, 0], "k-", lw=1)
    fam = int(d.family)
    ax.set_title(title or (f"family {fam}: {maps.FAMILY_NAMES[fam]}" if fam >= 0 else "custom"),
                 fontsize=9)
    ax.tick_params(labelsize=7)


def render(env: MobileRobot, key: jax.Array, policy_fn: PolicyFn | None = None, *,
           out: str | None = None, ax=None, steps: int | None = None, title: str | None = None,
           state=None):
    """Roll out ``policy_fn`` (random by default) for one episode from
    ``env.reset(key)`` (or from ``state``) and draw it; saves a PNG to ``out``
    when given. Returns ``(figure, initial state, trajectory dict)``."""
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s0, traj = rollout(env, key, policy_fn, steps, state=state)
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(10, 5.6))
    draw(ax, env, s0, traj, title)
    if fig is not None:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=5, fontsize=7,
                  frameon=False)
        fig.tight_layout()
        if out:
            fig.savefig(out, dpi=130)
    return fig, s0, traj


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="map.png")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--family", type=int, default=None, help="draw only this family (0-3)")
    ap.add_argument("--all-families", action="store_true", help="a 2 x 2 panel, one per family")
    ap.add_argument("--policy", choices=sorted(POLICIES), default="random")
    args = ap.parse_args(argv)
    policy = POLICIES[args.policy]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = jax.random.PRNGKey(args.seed)
    if args.all_families:
        fig, axes = plt.subplots(2, 2, figsize=(14, 7.6))
        for fam, (ax, k) in enumerate(zip(axes.ravel(), jax.random.split(key, 4))):
            render(MobileRobot(families=(fam,)), k, policy, ax=ax)
            ax.legend(loc="best", fontsize=6, framealpha=0.8)
        fig.tight_layout()
        fig.savefig(args.out, dpi=130)
    else:
        families = (args.family,) if args.family is not None else (0, 1, 2, 3)
        render(MobileRobot(families=families), key, policy, out=args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
