r"""What ``physics=fast`` changes against ``physics=faithful`` (issue 3), per task.

    python -m experiments.diagnostics.compare_physics \
        --out experiments/diagnostics/results/physics.json  # all 12
    python -m experiments.diagnostics.compare_physics --env walker-run --episodes 16 --resets 8

For each task and setting, against dm_control (MuJoCo C, float64):

* **state divergence**: from ``--resets`` dm_control reset states, both take
  the same uniform random actions; max |qpos_mjx - qpos_dm| over the resets at
  steps 1, 10, 50, ``--horizon``; and max |r_mjx - r_dm| over the first 10 steps.
* **random-policy return**: mean, sd and standard error of the 1000-step
  return over ``--episodes`` episodes (MJX: vmapped from its own resets;
  dm_control: its own resets), to set the change of the mean beside the
  episode-to-episode spread.
* **speed** (optional, ``--speed-batch``): env steps/s of a vmapped random
  rollout at that batch (time it on an idle machine; the GPU table comes from
  ``experiments.bench.bench_envs --physics faithful fast``).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from dm_control import suite

import envs
from envs.dmc.base import PHYSICS
from experiments.bench import records


def _flat_reward(ts) -> float:
    return float(ts.reward or 0.0)


def divergence(env, resets: int, horizon: int, seed: int = 0) -> dict:
    """qpos and reward gaps to dm_control from dm_control's own reset states."""
    domain, task = env.domain, env.task
    rng = np.random.default_rng(seed)
    step = jax.jit(jax.vmap(env.step))
    dms, states = [], []
    for i in range(resets):
        dm = suite.load(domain, task, task_kwargs={"random": seed + i})
        dm.reset()
        dms.append(dm)
        states.append(env.state_from_physics(dm.physics))
    state = jax.tree.map(lambda *x: jnp.stack(x), *states)
    marks = sorted({1, 10, 50, horizon})
    qpos_err, r_err = {}, []
    for t in range(1, horizon + 1):
        a = rng.uniform(-1.0, 1.0, (resets, env.action_size)).astype(np.float32)
        want_q, want_r = [], []
        for dm, a_i in zip(dms, a):
            ts = dm.step(a_i)
            want_q.append(dm.physics.data.qpos.copy())
            want_r.append(_flat_reward(ts))
        state = step(state, jnp.asarray(a))
        if t in marks:
            qpos_err[t] = float(np.abs(np.asarray(state.data.physics.qpos) - want_q).max())
        if t <= 10:
            r_err.append(float(np.abs(np.asarray(state.r_base) - want_r).max()))
    return {"qpos_err": qpos_err, "reward_err_10": max(r_err)}


def mjx_returns(env, episodes: int, seed: int = 0) -> np.ndarray:
    """1000-step returns of uniform random actions, ``episodes`` vmapped episodes."""
    n = env.episode_length

    @jax.jit
    def run(key):
        k_reset, k_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, episodes))

        def body(state, k):
            a = jax.random.uniform(k, (episodes, env.action_size), minval=-1.0, maxval=1.0)
            state = jax.vmap(env.step)(state, a)
            return state, state.r_base

        return jax.lax.scan(body, state, jax.random.split(k_act, n))[1].sum(0)

    return np.asarray(run(jax.random.PRNGKey(seed)))


def dm_returns(env, episodes: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(episodes):
        dm = suite.load(env.domain, env.task, task_kwargs={"random": 1000 + seed + i})
        ts, total = dm.reset(), 0.0
        while not ts.last():
            ts = dm.step(rng.uniform(-1.0, 1.0, env.action_size))
            total += _flat_reward(ts)
        out.append(total)
    return np.asarray(out)


def speed(env, batch: int, steps: int = 50) -> float:
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), batch))

    @jax.jit
    def roll(state, key):
        def body(state, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(state, a), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = jax.block_until_ready(roll(state, jax.random.PRNGKey(1)))
    t = time.perf_counter()
    jax.block_until_ready(roll(state, jax.random.PRNGKey(2)))
    return batch * steps / (time.perf_counter() - t)


def _stats(x: np.ndarray) -> dict:
    return {"mean": float(x.mean()), "sd": float(x.std(ddof=1)),
            "se": float(x.std(ddof=1) / np.sqrt(len(x))), "n": int(len(x))}


def compare(name: str, episodes: int, resets: int, horizon: int, speed_batch: int | None):
    row = {"env": name, "settings": {}}
    for physics in PHYSICS:
        env = envs.make(name, physics=physics)
        r = {"opt": {"iterations": int(env.mj_model.opt.iterations),
                     "ls_iterations": int(env.mj_model.opt.ls_iterations)}}
        r.update(divergence(env, resets, horizon))
        r["return"] = _stats(mjx_returns(env, episodes))
        if speed_batch:
            r["env_steps_per_s"] = round(speed(env, speed_batch), 1)
            r["speed_batch"] = speed_batch
        row["settings"][physics] = r
    row["dm_control"] = {"return": _stats(dm_returns(env, episodes))}
    f, s = row["settings"]["faithful"]["return"], row["settings"]["fast"]["return"]
    # The change of the mean in units of the episode-to-episode sd, and
    # against the standard error of the difference (two independent samples).
    row["fast_minus_faithful"] = {
        "mean": s["mean"] - f["mean"],
        "in_sd": (s["mean"] - f["mean"]) / max(f["sd"], 1e-12),
        "in_se_diff": (s["mean"] - f["mean"]) / max(np.hypot(f["se"], s["se"]), 1e-12),
    }
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    dmc = [n for n in envs.names() if envs.family(n) == "dmc"]
    p.add_argument("--env", nargs="+", default=dmc)
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--resets", type=int, default=8)
    p.add_argument("--horizon", type=int, default=100)
    p.add_argument("--speed-batch", type=int, default=None)
    p.add_argument("--out", default=None)
    args = p.parse_args()
    rows = []
    for name in args.env:
        records.record(rows, compare(name, args.episodes, args.resets, args.horizon,
                                     args.speed_batch), args.out)
    print(f"\n{'env':<20}{'setting':<10}{'qpos err @10':>13}{'@100':>10}{'r err':>9}"
          f"{'return mean':>13}{'sd':>8}{'steps/s':>9}")
    for row in rows:
        for physics, r in row["settings"].items():
            q = r["qpos_err"]
            print(f"{row['env']:<20}{physics:<10}{q[10]:>13.1e}{q[max(q)]:>10.1e}"
                  f"{r['reward_err_10']:>9.1e}{r['return']['mean']:>13.1f}{r['return']['sd']:>8.1f}"
                  f"{r.get('env_steps_per_s', float('nan')):>9.0f}")
        d = row["dm_control"]["return"]
        print(f"{row['env']:<20}{'dm_control':<10}{'':>32}{d['mean']:>13.1f}{d['sd']:>8.1f}")


if __name__ == "__main__":
    main()
