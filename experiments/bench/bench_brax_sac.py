"""The peer for issue 6: ``brax.training.agents.sac`` on our own environments,
at the agent-steps protocol of ``experiments.bench.bench_agent_steps`` as far as
Brax lets it (one env, batch 128, one gradient step per env step, 2 x 256
MLPs, 1M buffer, gamma 0.99, Polyak 0.005, lr 3e-4).

    python -m experiments.bench.bench_brax_sac --env walker-run --steps 20000

Prints one JSON line per measurement. An agent-step is one env step plus one
gradient step. Brax's ``sac.train`` runs one environment per call, so
``runs`` is always 1 (it has no notion of N vmapped independent runs).

Timing. ``sac.train`` chunks training into epochs (``num_timesteps`` and
``num_evals``): an initial evaluation, the replay prefill, then
``num_evals - 1`` epochs, each one pmapped ``lax.scan`` of ``epoch_steps``
training steps followed by an evaluation and a ``progress_fn`` call. Brax times
each epoch itself (``training/walltime``: prefill plus the epochs, evaluation
excluded; ``training/sps``: the epoch's own env steps/s), so:

* ``compile_s``: wall time from calling ``train`` to the first progress report
  after epoch 1 (setup, the initial eval's compile and run, the prefill's
  compile and run, epoch 1's compile and run, the eval after epoch 1);
* ``steady_s``: ``training/walltime`` of the last report minus that of the
  first post-epoch report, i.e. epochs 2..K, evaluation excluded;
* ``agent_steps_per_s = (K - 1) * epoch_steps / steady_s``;
* ``agent_steps_per_s_incl_eval`` uses the host timestamps of the same
  progress reports instead (evaluations and host overhead included).

Brax 0.14.2 calls ``jax.device_put_replicated``, which current JAX removed;
``jax_compat()`` installs an equivalent for the duration of the call, only
where the attribute is missing (the library itself is not touched).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import json
import math
import sys
import time
import types
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs

# ----------------------------------------------------------------- JAX shims


def _device_put_replicated(x: Any, devices: Any) -> Any:
    """What ``jax.device_put_replicated`` did: every leaf stacked along a new
    leading axis of length ``len(devices)``, one slice per device (the layout
    ``jax.pmap`` expects for a replicated argument)."""
    devices = list(devices)
    if not devices:
        raise ValueError("device_put_replicated: `devices` is empty")
    n = len(devices)
    if n == 1:
        def put(leaf):
            return jax.device_put(jnp.asarray(leaf)[None], devices[0])
    else:
        mesh = jax.sharding.Mesh(np.asarray(devices), ("i",))

        def put(leaf):
            leaf = jnp.asarray(leaf)
            stacked = jnp.broadcast_to(leaf[None], (n,) + leaf.shape)
            spec = jax.sharding.PartitionSpec("i", *([None] * leaf.ndim))
            return jax.device_put(stacked, jax.sharding.NamedSharding(mesh, spec))
    return jax.tree_util.tree_map(put, x)


def _ensure_pjit_module() -> bool:
    """Brax's ``replay_buffers`` does ``from jax.experimental import pjit`` at
    import time (used only by its multi-device ``PjitWrapper``, not by SAC). If a
    JAX release drops that module, register a stand-in whose ``pjit`` is
    ``jax.jit``. Returns whether the stand-in was installed."""
    try:
        importlib.import_module("jax.experimental.pjit")
        return False
    except ImportError:
        stub = types.ModuleType("jax.experimental.pjit")
        stub.pjit = jax.jit  # type: ignore[attr-defined]
        sys.modules["jax.experimental.pjit"] = stub
        import jax.experimental as jexp

        jexp.pjit = stub  # type: ignore[attr-defined]
        return True


@contextlib.contextmanager
def jax_compat():
    """Shims what Brax 0.14.2's SAC path needs and this JAX lacks; yields the
    list of what was shimmed. ``device_put_replicated`` is removed again on
    exit; the ``jax.experimental.pjit`` stand-in (import-time only) stays."""
    shimmed = []
    if _ensure_pjit_module():
        shimmed.append("jax.experimental.pjit")
    added = not hasattr(jax, "device_put_replicated")
    if added:
        jax.device_put_replicated = _device_put_replicated  # type: ignore[attr-defined]
        shimmed.append("jax.device_put_replicated")
    try:
        yield shimmed
    finally:
        if added:
            del jax.device_put_replicated  # type: ignore[attr-defined]


def _brax():
    """Imports Brax lazily (after the pjit check); returns (envs, sac train, sac networks)."""
    _ensure_pjit_module()
    import brax.envs as brax_envs
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac_train

    return brax_envs, sac_train, sac_networks


# --------------------------------------------------------------- the adapter


def make_adapter(env_or_name: Any, **env_overrides):
    """A ``brax.envs.Env`` around one of our environments (``envs.core``)."""
    brax_envs, _, _ = _brax()
    env = envs.make(env_or_name, **env_overrides) if isinstance(env_or_name, str) else env_or_name

    class BraxEnvAdapter(brax_envs.Env):
        """Our env behind Brax's ``Env`` API, unbatched (``sac.train`` adds
        ``VmapWrapper``, ``EpisodeWrapper`` and ``AutoResetWrapper`` itself).

        * ``pipeline_state`` is our whole ``EnvState`` (so Brax's auto-reset,
          which copies the first reset's ``pipeline_state`` back in, also
          restores our step counter ``t``);
        * ``reward = r_base + r_outcome``: plain SAC on the base task, without
          the auxiliary ``r_aux`` that RC-SAC blends in;
        * ``done = terminated``. Time limits are left to Brax's
          ``EpisodeWrapper`` (``episode_length = env.episode_length``), which
          sets ``done`` and ``info['truncation']`` on the same step where our
          env sets ``truncated``;
        * ``info`` starts empty: ``EpisodeWrapper``/``AutoResetWrapper`` add
          ``steps``, ``truncation``, ``episode_done``, ``episode_metrics``,
          ``first_pipeline_state`` and ``first_obs``.
        """

        def __init__(self, inner):
            self.inner = inner
            self.name = getattr(inner, "name", type(inner).__name__)
            self.episode_length = int(inner.episode_length)

        def reset(self, rng: jax.Array):
            s = self.inner.reset(rng)
            zero = jnp.zeros((), jnp.float32)
            return brax_envs.State(pipeline_state=s, obs=s.obs, reward=zero, done=zero,
                                   metrics={}, info={})

        def step(self, state, action: jax.Array):
            s = self.inner.step(state.pipeline_state, action)
            reward = (s.r_base + s.r_outcome).astype(jnp.float32)
            done = s.terminated.astype(jnp.float32)
            return state.replace(pipeline_state=s, obs=s.obs, reward=reward, done=done)

        @property
        def observation_size(self) -> int:
            return int(self.inner.observation_size)

        @property
        def action_size(self) -> int:
            return int(self.inner.action_size)

        @property
        def backend(self) -> str:
            return "rcjax"

    return BraxEnvAdapter(env)


# ---------------------------------------------------------------- the bench

# What cannot match our protocol (bench_agent_steps / rcjax.sac), and why.
DEVIATIONS = [
    "critic loss: Brax 0.5 * MSE; ours Smooth-L1 (Huber, delta 1)",
    "target entropy: Brax -0.5 * action_size; ours -action_size",
    "truncated transitions: Brax zeroes their critic error (q_error *= 1 - truncation), "
    "ours bootstraps through them",
    "policy std: Brax softplus(raw) + 1e-3 (NormalTanhDistribution); ours log_std squashed to "
    "[-5, 2]; both tanh-Gaussian, alpha_init 1, alpha lr 3e-4",
    "network init: Brax lecun_uniform kernels; ours flax Dense default (lecun_normal)",
    "update order per gradient step: Brax alpha, critic (with the pre-step actor), actor (with "
    "the pre-step critic), Polyak; every step, no delay",
    "replay prefill: Brax fills min_replay_size with its initial stochastic policy; ours "
    "uniform-random actions",
    "auto-reset: Brax's AutoResetWrapper returns every episode to the first reset state "
    "(one initial state per run; for mobile-robot one map); ours draws fresh initial states",
    "reward: r_base + r_outcome (plain SAC on the base task, no r_aux / curriculum)",
    "evaluation: Brax runs one deterministic eval episode (num_eval_envs=1, episode_length "
    "steps) before training and after every epoch; excluded from agent_steps_per_s via "
    "Brax's training/walltime, included in agent_steps_per_s_incl_eval",
    "runs: Brax's sac.train is one run (num_envs=1); no vmapped N-run variant exists",
    "execution: each epoch is a jax.pmap over 1 device with donated state (Brax's design); "
    "replay buffer is one flat float32 matrix sampled uniformly with replacement",
]


def brax_settings(env_name: str, env_steps: int, *, seed: int = 0, min_replay: int = 1000,
                  epoch_steps: int = 1000, max_replay_size: int = 1_000_000,
                  episode_length: int | None = None, **env_overrides) -> dict:
    """The exact keyword arguments (network factory aside) given to ``sac.train``."""
    epochs = env_steps // epoch_steps
    if epochs < 2:
        raise ValueError(f"env_steps={env_steps} must hold at least 2 epochs of "
                         f"epoch_steps={epoch_steps} (epoch 1 includes compile)")
    if episode_length is None:
        episode_length = int(envs.make(env_name, **env_overrides).episode_length)
    return dict(
        num_timesteps=min_replay + epochs * epoch_steps,
        episode_length=int(episode_length),
        action_repeat=1,
        num_envs=1,
        num_eval_envs=1,
        batch_size=128,
        grad_updates_per_step=1,
        learning_rate=3e-4,
        discounting=0.99,
        tau=0.005,
        max_replay_size=int(max_replay_size),
        min_replay_size=int(min_replay),
        num_evals=epochs + 1,  # initial eval + one per epoch -> `epochs` epochs
        normalize_observations=False,
        reward_scaling=1.0,
        deterministic_eval=True,
        seed=int(seed),
        max_devices_per_host=1,
    )


def _scalar(v: Any) -> Any:
    try:
        a = np.asarray(v)
    except Exception:  # noqa: BLE001
        return None
    return float(a) if a.size == 1 and a.dtype.kind in "fiub" else None


def measure_brax(env_name: str, env_steps: int, *, seed: int = 0, min_replay: int = 1000,
                 epoch_steps: int = 1000, max_replay_size: int = 1_000_000,
                 env_overrides: dict | None = None) -> dict:
    """Trains Brax SAC for ``env_steps`` env steps after a ``min_replay`` prefill,
    in epochs of ``epoch_steps``; returns compile and steady-state figures."""
    env_overrides = dict(env_overrides or {})
    ours = envs.make(env_name, **env_overrides)
    settings = brax_settings(env_name, env_steps, seed=seed, min_replay=min_replay,
                             epoch_steps=epoch_steps, max_replay_size=max_replay_size,
                             episode_length=ours.episode_length)
    with jax_compat() as shimmed:
        _, sac_train, sac_networks = _brax()
        adapter = make_adapter(ours)
        reports: list[tuple[float, int, dict]] = []

        def progress(step, metrics):
            reports.append((time.perf_counter(), int(step),
                            {k: _scalar(v) for k, v in metrics.items()}))

        t0 = time.perf_counter()
        sac_train.train(
            environment=adapter,
            network_factory=functools.partial(sac_networks.make_sac_networks,
                                              hidden_layer_sizes=(256, 256)),
            progress_fn=progress,
            **settings,
        )
        total_s = time.perf_counter() - t0

    epochs = settings["num_evals"] - 1
    init = [r for r in reports if r[1] == 0]
    post = [r for r in reports if r[1] > 0]
    if len(post) != epochs or len(post) < 2:
        raise RuntimeError(f"expected {epochs} post-epoch progress reports, got {len(post)}")
    steps_per_epoch = (post[1][1] - post[0][1])
    if steps_per_epoch != epoch_steps:
        raise RuntimeError(f"Brax ran {steps_per_epoch} env steps per epoch, not {epoch_steps}")
    wall = [m["training/walltime"] for _, _, m in post]
    sps = [m["training/sps"] for _, _, m in post]
    first_epoch_s = epoch_steps / sps[0]
    steady_s = wall[-1] - wall[0]
    timed_steps = (epochs - 1) * epoch_steps
    host_s = post[-1][0] - post[0][0]
    eval_s = [m.get("eval/epoch_eval_time") for _, _, m in reports]
    device = jax.devices()[0]
    import brax

    return {
        "env": env_name, "algo": "brax-sac", "runs": 1,
        "batch_size": settings["batch_size"], "num_envs": settings["num_envs"],
        "grad_updates_per_step": settings["grad_updates_per_step"],
        "grad_steps_per_env_step": settings["grad_updates_per_step"] / settings["num_envs"],
        "env_steps_per_epoch": steps_per_epoch, "epochs": epochs, "timed_epochs": epochs - 1,
        "timed_env_steps": timed_steps,
        "min_replay_size": settings["min_replay_size"],
        "max_replay_size": settings["max_replay_size"],
        "episode_length": settings["episode_length"],
        "compile_s": round(post[0][0] - t0, 2),
        "init_eval_s": round(eval_s[0], 3) if init and eval_s[0] is not None else None,
        "prefill_s": round(wall[0] - first_epoch_s, 3),
        "first_epoch_s": round(first_epoch_s, 3),
        "steady_s": round(steady_s, 3),
        "agent_steps_per_s": round(timed_steps / steady_s, 1),
        "agent_steps_per_s_per_run": round(timed_steps / steady_s, 1),
        "epoch_sps": [round(s, 1) for s in sps],
        "eval_s_per_epoch": round(float(np.mean([e for e in eval_s[len(init) + 1:]
                                                 if e is not None] or [math.nan])), 3),
        "agent_steps_per_s_incl_eval": round(timed_steps / host_s, 1),
        "total_s": round(total_s, 2),
        "eval_return_last": post[-1][2].get("eval/episode_reward"),
        "device": getattr(device, "device_kind", device.platform),
        "jax": jax.__version__, "brax": getattr(brax, "__version__", "?"),
        "shimmed": shimmed,
        "brax_settings": {**settings, "hidden_layer_sizes": [256, 256],
                          "n_critics": 2, "alpha_init": 1.0, "alpha_learning_rate": 3e-4},
        "deviations": DEVIATIONS,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", nargs="+", default=["walker-run"])
    p.add_argument("--steps", type=int, default=20_000,
                   help="training env steps after the prefill (whole epochs)")
    p.add_argument("--epoch-steps", type=int, default=1000)
    p.add_argument("--min-replay", type=int, default=1000)
    p.add_argument("--max-replay", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    args = p.parse_args()
    results = []
    for env_name in args.env:
        r = measure_brax(env_name, args.steps, seed=args.seed, min_replay=args.min_replay,
                         epoch_steps=args.epoch_steps, max_replay_size=args.max_replay)
        results.append(r)
        print(json.dumps(r), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
