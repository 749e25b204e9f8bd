"""A critic's mean Q against the largest value its rewards allow, per chunk, to
tell an overestimating critic from a high one.

    python -m experiments.paper.soft_bound runs/paper/fig_rc_improve/PickCubeMO-v1/SAC+RC-SAC

The directory holds ``metrics.csv`` (or ``metrics.csv.gz``) and ``config.yaml``.
With a per-step reward of at most ``r_max`` and the chunk's ``alpha`` and policy
entropy ``H`` held ever after, SAC's soft Q (target ``r + gamma (Q' - alpha log
pi)``, ``rcjax.sac``) is at most the fixed point of ``Q = r_max + gamma (Q + alpha
H)``:

    bound = (r_max + gamma alpha H) / (1 - gamma)

and TD3's (no entropy term) ``r_max / (1 - gamma)``. ``r_max`` is 1 on DM Control
and ManiSkill3, where ``r_base`` is in [0, 1] and ``r_aux <= 1`` in every form,
so ``r_w <= 1`` at every ``w``; MobileRobot's goal reward lies outside ``r_w``, so
its ``r_max`` must be given. The bound takes one chunk's ``alpha`` as holding,
while a critic still carries the larger ``alpha`` of earlier chunks: an excess
(``q_mean - bound > 0``) while ``alpha`` falls is a lead, one while the bound
rises or holds is an overestimate.

One line per run: its peak mean Q, its largest excess over the bound in phase
0 (the chunks begun in phase 0, the switching one included; a baseline has
none) and over the whole run, each with its chunk.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

import envs
from experiments.paper.switch import read_program
from rcjax.config import LEAVES

# Families whose per-step training reward r_w is at most 1 at every w (see above).
R_MAX = {"dmc": 1.0, "maniskill": 1.0}


def bound(alpha, entropy, gamma, r_max: float = 1.0):
    """``(r_max + gamma alpha H) / (1 - gamma)``; where ``alpha`` is NaN (TD3 logs
    none) the entropy term is 0."""
    alpha, entropy = np.asarray(alpha, float), np.asarray(entropy, float)
    bonus = np.where(np.isnan(alpha), 0.0, alpha * entropy)
    return (r_max + gamma * bonus) / (1.0 - gamma)


@dataclass(frozen=True)
class Critic:
    """One run's mean Q and its bound per chunk (chunks with a logged Q only)."""

    run: int
    seed: int
    curriculum: str
    swept: dict  # the run's value of each leaf the program swept besides w_target
    chunk: np.ndarray  # 1-based chunk index
    step: np.ndarray  # env steps at the chunk's end
    q_mean: np.ndarray
    bound: np.ndarray
    phase0: np.ndarray  # bool: the chunk began in phase 0

    @property
    def excess(self) -> np.ndarray:
        return self.q_mean - self.bound

    def peak(self) -> tuple[float, int]:
        """(largest mean Q, its chunk)."""
        i = int(np.argmax(self.q_mean))
        return float(self.q_mean[i]), int(self.chunk[i])

    def largest_excess(self, phase0: bool = False) -> tuple[float, int] | None:
        """(largest excess, its chunk) over the run, or over phase 0; None without one."""
        where = np.flatnonzero(self.phase0) if phase0 else np.arange(self.chunk.size)
        if where.size == 0:
            return None
        i = where[int(np.argmax(self.excess[where]))]
        return float(self.excess[i]), int(self.chunk[i])

    def largest_q_after(self, step: int) -> float | None:
        """Largest mean Q of the chunks that end after env step ``step``."""
        later = self.q_mean[self.step > step]
        return float(later.max()) if later.size else None


def _gamma(settings: dict, row: dict) -> float:
    value = row["gamma"] if "gamma" in row else settings["gamma"]
    if isinstance(value, list):
        raise ValueError(f"gamma={value} is swept but metrics.csv has no gamma column")
    return float(value)


def critics(where: str, r_max: float | None = None) -> list[Critic]:
    """Every run of the program in directory ``where``, with its per-chunk bound."""
    settings, per_run = read_program(where)
    if r_max is None:
        family = envs.family(settings["env"])
        if family not in R_MAX:
            raise ValueError(f"env={settings['env']!r}: its largest per-step reward is not "
                             f"known here; give r_max (known for {', '.join(R_MAX)})")
        r_max = R_MAX[family]
    out = []
    for run, mine in per_run.items():
        began0 = np.array([True] + [int(r["phase"]) == 0 for r in mine[:-1]])
        q = np.array([float(r["q_mean"]) for r in mine])
        logged = ~np.isnan(q)  # the prefill chunks train nothing
        col = {k: np.array([float(r.get(k, "nan")) for r in mine])[logged]  # TD3: no alpha
               for k in ("chunk", "step", "alpha", "entropy")}
        out.append(Critic(
            run=run, seed=int(mine[0]["seed"]), curriculum=mine[0]["curriculum"],
            swept={k: float(mine[0][k]) for k in LEAVES if k in mine[0] and k != "w_target"},
            chunk=col["chunk"].astype(int), step=col["step"].astype(int), q_mean=q[logged],
            bound=bound(col["alpha"], col["entropy"], _gamma(settings, mine[0]), r_max),
            phase0=began0[logged] & (mine[0]["curriculum"] == "rc")))
    return out


def _cell(found: tuple[float, int] | None) -> str:
    return "none" if found is None else f"{found[0]:.1f} (chunk {found[1]})"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("program", nargs="+", help="directories with metrics.csv and config.yaml")
    p.add_argument("--r-max", type=float, default=None,
                   help="largest per-step training reward (default: 1 on DM Control and "
                        "ManiSkill3; required elsewhere)")
    p.add_argument("--after", type=int, default=100_000,
                   help="also print the largest mean Q of the chunks after this env step")
    args = p.parse_args(argv)
    if args.r_max is not None and not math.isfinite(args.r_max):
        p.error(f"--r-max={args.r_max}: must be a finite reward")
    for where in args.program:
        try:
            runs = critics(where, args.r_max)
        except (ValueError, FileNotFoundError) as e:
            p.error(str(e))
        print(f"{where}: mean Q against (r_max + gamma alpha H) / (1 - gamma)")
        for c in runs:
            after = c.largest_q_after(args.after)
            swept = "".join(f" {k} {v:g}" for k, v in c.swept.items())
            print(f"  run {c.run} seed {c.seed}{swept} {c.curriculum}: "
                  f"peak mean Q {_cell(c.peak())}; "
                  f"largest excess in phase 0 {_cell(c.largest_excess(phase0=True))}, "
                  f"in the run {_cell(c.largest_excess())}; largest mean Q after "
                  f"{args.after} " + ("none" if after is None else f"{after:.1f}"))


if __name__ == "__main__":
    main()
