"""Replay the convergence switch (paper Section "Phase Switch Mechanisms") on the
per-chunk ``r_base`` a program logged, to see when and how nearly each curriculum
run met it.

    python -m experiments.paper.switch runs/paper/fig_rc_improve/reacher-hard/TD3+RC-TD3

The directory holds ``metrics.csv`` (or ``metrics.csv.gz``) and ``config.yaml``.
One line per curriculum run: the step it switched at, as logged and as replayed
(the two agree: the replay feeds the logged chunk means through
:func:`rcjax.curriculum.update` exactly as the trainer does), the longest streak
of consecutive chunks on which the criterion held before the switch (it needs
``m_slope``), and the mean Huber slope over the last chunks of phase 0.
"""

from __future__ import annotations

import argparse
import csv
import os
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from experiments.paper.summarize import open_metrics
from rcjax import curriculum

# CurriculumParams leaves the convergence switch reads, as config.yaml names them.
_LEAVES = ("w_target", "anneal_steps", "eps_slope", "baseline_factor")


@dataclass(frozen=True)
class Replay:
    """One run's switch, chunk by chunk (arrays of length ``chunks``)."""

    run: int
    seed: int
    step: np.ndarray  # env steps at each chunk's end
    slope: np.ndarray  # Huber slope of the rolling mean, NaN while the history is not full
    streak: np.ndarray  # consecutive chunks, this one included, on which the criterion held
    phase: np.ndarray  # phase after the chunk
    logged_t_switch: int  # t_switch of the run's last logged chunk (-1: never switched)

    @property
    def phase0(self) -> slice:
        """The chunks that began in phase 0, the switching chunk included."""
        ones = np.flatnonzero(self.phase == 1)
        return slice(0, int(ones[0]) + 1 if ones.size else self.phase.size)

    @property
    def t_switch(self) -> int:
        """Replayed switch step, -1 if the run stays in phase 0."""
        ones = np.flatnonzero(self.phase == 1)
        return int(self.step[ones[0]]) if ones.size else -1

    def longest_streak(self) -> tuple[int, int, int]:
        """(length, first step, last step) of the longest streak in phase 0; (0, -1, -1) if none."""
        before = self.streak[self.phase0]
        if before.size == 0 or before.max() == 0:
            return 0, -1, -1
        end = int(np.argmax(before))
        n = int(before[end])
        return n, int(self.step[end - n + 1]), int(self.step[end])


def read_program(where: str) -> tuple[dict, dict[int, list[dict]]]:
    """A program directory's config.yaml settings and its metrics rows by run,
    each run's in step order, every row with its ``curriculum`` (a program of
    one curriculum mode logs no such column)."""
    with open(os.path.join(where, "config.yaml")) as f:
        settings = yaml.safe_load(f)
    mode = settings["curriculum"] if isinstance(settings["curriculum"], str) else "rc"
    for name in ("metrics.csv", "metrics.csv.gz"):
        path = os.path.join(where, name)
        if os.path.exists(path):
            runs: dict[int, list[dict]] = {}
            with open_metrics(path) as f:
                for row in csv.DictReader(f):
                    row.setdefault("curriculum", mode)
                    runs.setdefault(int(row["run"]), []).append(row)
            return settings, {run: sorted(rows, key=lambda r: int(r["step"]))
                              for run, rows in sorted(runs.items())}
    raise FileNotFoundError(f"{where} holds neither metrics.csv nor metrics.csv.gz")


def _config(settings: dict) -> curriculum.CurriculumConfig:
    if settings["switch"] != "convergence":
        raise ValueError(f"switch={settings['switch']!r}: only switch=convergence is replayed")
    return curriculum.CurriculumConfig(
        mode="rc", switch="convergence", schedule=settings["anneal"],
        smooth_window=settings["smooth_window"], slope_window=settings["slope_window"],
        m_slope=settings["m_slope"])


def _params(settings: dict, row: dict) -> curriculum.CurriculumParams:
    """The run's leaves: its metrics column where the key was swept, else config.yaml's."""
    values = {}
    for key in _LEAVES:
        value = row[key] if key in row else settings[key]
        if isinstance(value, list):
            raise ValueError(f"{key}={value} is swept but metrics.csv has no {key} column")
        values[key] = float(value)
    return curriculum.CurriculumParams(**values, rc=1.0)


def replay_run(cfg: curriculum.CurriculumConfig, params: curriculum.CurriculumParams,
               r_base: np.ndarray, *, chunk_steps: int, prefill_chunks: int):
    """Feeds the chunk means ``r_base`` (``[chunks]``, or ``[runs, chunks]`` with each
    leaf of ``params`` ``[runs]``) through the curriculum as the trainer does
    (``rcjax.trainer.chunk``): the prefill chunks set the random-policy baseline and
    cannot switch. Returns ``(slope, streak, phase)`` per chunk as numpy arrays."""
    r = np.asarray(r_base, np.float32)
    if r.ndim == 1:
        return tuple(x[0] for x in replay_run(
            cfg, jax.tree.map(lambda v: jnp.asarray(v)[None], params), r[None],
            chunk_steps=chunk_steps, prefill_chunks=prefill_chunks))
    out = [_replay(cfg, jax.tree.map(lambda v, i=i: v[i], params), jnp.asarray(r[i]),
                   chunk_steps=chunk_steps, prefill_chunks=min(prefill_chunks, r.shape[1]))
           for i in range(r.shape[0])]  # one run at a time: phase 1 skips the Huber fit
    slope, streak, phase = (np.stack([np.asarray(o[k]) for o in out]) for k in range(3))
    return slope, streak.astype(int), phase.astype(int)


@partial(jax.jit, static_argnames=("cfg", "chunk_steps", "prefill_chunks"))
def _replay(cfg, params, r, chunk_steps, prefill_chunks):
    state = curriculum.init(cfg, params)
    for i in range(prefill_chunks):
        state = curriculum.set_baseline(state, (state.r_base_init * i + r[i]) / (i + 1))
        state = curriculum.update(cfg, params, state, step=(i + 1) * chunk_steps,
                                  r_base_mean=r[i], actor_fit_loss=jnp.inf, can_switch=False)

    def phase0(state, step, r_i):
        # update's streak is check_switch's for a chunk begun in phase 0.
        new = curriculum.update(cfg, params, state, step=step, r_base_mean=r_i,
                                actor_fit_loss=jnp.inf)
        slope = curriculum.huber_slope(curriculum.rolling_mean(new.history, cfg.smooth_window),
                                       cfg.huber_epsilon)
        slope = jnp.where(new.count >= cfg.history_len, slope, jnp.nan)
        return new, (slope, new.streak, new.phase)

    def phase1(state, step, r_i):  # phase 1 is never left: nothing to replay
        return state, (jnp.float32(jnp.nan), jnp.int32(0), state.phase)

    def body(state, x):
        return jax.lax.cond(state.phase == 0, phase0, phase1, state, *x)

    steps = jnp.arange(prefill_chunks + 1, r.shape[0] + 1, dtype=jnp.int32) * chunk_steps
    _, (slope, streak, phase) = jax.lax.scan(body, state, (steps, r[prefill_chunks:]))
    pad = jnp.zeros(prefill_chunks, jnp.int32)
    return (jnp.concatenate([jnp.full(prefill_chunks, jnp.nan), slope]),
            jnp.concatenate([pad, streak]), jnp.concatenate([pad, phase]))


def replay(where: str) -> list[Replay]:
    """Every curriculum run of the program in directory ``where``, each replayed."""
    settings, every_run = read_program(where)
    cfg = _config(settings)
    chunk_steps, prefill = settings["chunk_steps"], settings["prefill_steps"]
    per_run = {run: rows for run, rows in every_run.items() if rows[0]["curriculum"] == "rc"}
    runs = sorted(per_run)
    if not runs:
        return []
    steps = np.array([int(r["step"]) for r in per_run[runs[0]]])
    for run in runs:
        mine = np.array([int(r["step"]) for r in per_run[run]])
        if not np.array_equal(mine, chunk_steps * np.arange(1, steps.size + 1)):
            raise ValueError(f"{where}: run {run}'s chunks are not the program's consecutive "
                             f"chunks from step {chunk_steps}")
    params = [_params(settings, per_run[run][0]) for run in runs]
    params = jax.tree.map(lambda *v: jnp.asarray(v, jnp.float32), *params)
    r_base = np.array([[float(r["r_base"]) for r in per_run[run]] for run in runs])
    slope, streak, phase = replay_run(cfg, params, r_base, chunk_steps=chunk_steps,
                                      prefill_chunks=prefill // chunk_steps)
    return [Replay(run=run, seed=int(per_run[run][0]["seed"]), step=steps, slope=slope[i],
                   streak=streak[i], phase=phase[i],
                   logged_t_switch=int(per_run[run][-1]["t_switch"]))
            for i, run in enumerate(runs)]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("program", nargs="+", help="directories with metrics.csv and config.yaml")
    p.add_argument("--last", type=int, default=50, help="chunks of phase 0 the mean slope spans")
    args = p.parse_args(argv)
    if args.last < 1:
        p.error(f"--last={args.last}: must be at least 1 chunk")
    for where in args.program:
        try:
            runs = replay(where)
        except (ValueError, FileNotFoundError) as e:
            p.error(str(e))
        print(f"{where}: convergence switch replayed from the logged chunk means")
        for r in runs:
            n, first, last = r.longest_streak()
            phase0 = r.slope[r.phase0]
            tail = phase0[~np.isnan(phase0)][-args.last:]
            mean = f"{tail.mean():.4f}" if tail.size else "n/a"
            print(f"  run {r.run} seed {r.seed}: t_switch logged {r.logged_t_switch}, "
                  f"replayed {r.t_switch}; longest streak in phase 0 {n} chunks"
                  + (f" ({first}-{last})" if n else "")
                  + f"; mean slope over the last {tail.size} chunks of phase 0 {mean}")


if __name__ == "__main__":
    main()
