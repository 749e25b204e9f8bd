"""Host side of the ManiSkill3 bridge (SPEC section 6, issue 5).

``HostPool`` keeps one worker process per vmapped run (ManiSkill's CPU backend
holds one env per process); slot ``i`` of the pool is row ``i`` of the runs
axis. Its two host functions take the whole ``[N, ...]`` batch and are called
through ``envs.host.ordered_rows`` (one ordered callback per step for all
runs, which is what lets the workers step in parallel).

Every episode has a *token*: a number the pool hands out when it resets a slot.
A state whose token is not the slot's current one (a pending reset, or a state
restored from a checkpoint written by another process) is reset before it is
acted on (``prepare``), so an episode's first observation is always the reset
observation of the env that is then stepped.
"""

from __future__ import annotations

import atexit
import json
import os
import secrets

import numpy as np

from envs.host import HostEnvError, WorkerProcess

try:  # the CLI prints a ConfigError as one line (rcjax/train.py)
    from rcjax.config import ConfigError as _SetupError
except ImportError:  # envs used without the trainer
    _SetupError = ValueError

WORKER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worker.py")
REPLY_TIMEOUT_S = float(os.environ.get("RCJAX_MANISKILL_TIMEOUT", "300"))


class ManiSkillMissing(_SetupError):
    """The ``maniskill`` extra is not installed."""


def require_maniskill() -> None:
    """Fails at ``envs.make`` (not inside a compiled run) when the extra is missing.

    Only looks the packages up: importing them (torch, SAPIEN) is the workers' job.
    """
    import importlib.util

    missing = []
    for name in ("mani_skill", "sapien", "torch", "gymnasium"):
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):  # ValueError: sys.modules[name] is None
            found = False
        if not found:
            missing.append(name)
    if missing:
        raise ManiSkillMissing(
            f"ManiSkill3 is not installed (missing: {', '.join(missing)}); install the extra "
            f"with: pip install -e '.[maniskill]' (docs/maniskill.md)")


def _worker(slot: int, task: str, kwargs: dict) -> WorkerProcess:
    return WorkerProcess([WORKER, "{fd}", task, json.dumps(kwargs)],
                         f"ManiSkill worker {slot}", task, REPLY_TIMEOUT_S)


class HostPool:
    """The worker processes of one task configuration, grown on demand."""

    def __init__(self, task: str, sizes: tuple[int, int, int], kwargs: dict):
        self.task, self.sizes, self.kwargs = task, sizes, kwargs
        self.workers: list[WorkerProcess | None] = []
        self.tokens = np.zeros(0, np.int32)  # current episode token per slot (-1: none)
        self._next_token = secrets.randbelow(2**30)  # differs between processes

    # -- workers ---------------------------------------------------------
    def ensure(self, n: int) -> None:
        """Slots ``0..n-1`` have a live worker (started in parallel)."""
        if len(self.workers) < n:
            self.workers += [None] * (n - len(self.workers))
            self.tokens = np.concatenate([self.tokens, -np.ones(n - len(self.tokens), np.int32)])
        for i in range(n):
            w = self.workers[i]
            if w is not None and w.proc.poll() is not None:
                # A worker that died between calls is an error, not a silent restart:
                # the run stops here; the next call (a resume) starts a fresh one.
                message = w._died()
                self._drop(i)
                raise HostEnvError(message)
        started = []
        for i in range(n):
            if self.workers[i] is None:
                self.workers[i] = _worker(i, self.task, self.kwargs)
                self.tokens[i] = -1
                started.append(i)
        errors = []
        for i in started:
            try:
                sizes = tuple(self.workers[i].recv())
            except HostEnvError as e:
                errors.append(str(e))
                self._drop(i)
                continue
            if sizes != self.sizes:
                errors.append(f"ManiSkill worker {i} ({self.task}) has (obs, action, arm "
                              f"joints) sizes {sizes}, expected {self.sizes}")
                self._drop(i)
        if errors:
            raise HostEnvError(errors[0])

    def _drop(self, i: int) -> None:
        w, self.workers[i] = self.workers[i], None
        self.tokens[i] = -1
        if w is not None:
            if w.proc.poll() is None:
                w.proc.kill()
            w.proc.wait()

    def _gather(self, slots) -> list:
        """Every reply of ``slots`` (so the protocol stays in step), then the first error."""
        out, errors = [], []
        for i in slots:
            try:
                out.append(self.workers[i].recv())
            except HostEnvError as e:
                errors.append(str(e))
                out.append(None)
                if self.workers[i].proc.poll() is not None:
                    self._drop(i)
                else:
                    self.tokens[i] = -1  # its episode is in an unknown state
        if errors:
            raise HostEnvError(errors[0])
        return out

    def close(self) -> None:
        for i, w in enumerate(self.workers):
            if w is not None:
                w.close()
                self.workers[i] = None
        self.tokens[:] = -1

    # -- the two host functions (whole batch of N rows) -------------------
    def prepare(self, pending, token, seed):
        """Resets the slots whose state is pending or stale; returns
        ``(was_reset [N], obs [N, D], qvel_arm [N, J], token [N])``."""
        n = pending.shape[0]
        self.ensure(n)
        need = (pending > 0) | (token != self.tokens[:n])
        obs = np.zeros((n, self.sizes[0]), np.float32)
        qvel = np.zeros((n, self.sizes[2]), np.float32)
        token = token.astype(np.int32).copy()
        slots = np.nonzero(need)[0]
        for i in slots:
            self.workers[i].send(("reset", int(seed[i])))
        for i, (o, q) in zip(slots, self._gather(slots)):
            obs[i], qvel[i] = o, q
            self._next_token = (self._next_token + 1) % (2**31 - 1)
            token[i] = self.tokens[i] = self._next_token
        return need, obs, qvel, token

    def step(self, token, action):
        """Steps every slot with its row of ``action``; returns
        ``(obs [N, D], r_base [N], success [N], terminated [N], qvel_arm [N, J])``."""
        n = token.shape[0]
        if action.shape != (n, self.sizes[1]):
            raise HostEnvError(f"{self.task}: actions of shape {action.shape[1:]} for "
                               f"{n} env(s); expected ({self.sizes[1]},) per env")
        if not np.isfinite(action).all():
            raise HostEnvError(f"{self.task}: the policy produced a non-finite action")
        self.ensure(n)
        stale = np.nonzero(token != self.tokens[:n])[0]
        if stale.size:
            raise HostEnvError(
                f"{self.task}: step() got a state whose host env is elsewhere (slot "
                f"{stale[0]}); call env.prepare(state) after env.reset and before each step "
                f"(the trainer does)")
        for i in range(n):
            self.workers[i].send(("step", action[i]))
        rows = self._gather(range(n))
        obs, r, success, terminated, qvel = (np.stack([np.asarray(row[k]) for row in rows])
                                             for k in range(5))
        return (obs.astype(np.float32), r.astype(np.float32), success.astype(np.float32),
                terminated.astype(np.float32), qvel.astype(np.float32))


_POOLS: dict[str, HostPool] = {}


def pool_for(task: str, sizes: tuple[int, int, int], kwargs: dict) -> HostPool:
    """One pool per task configuration and process (every ``envs.make`` shares it)."""
    key = json.dumps([task, kwargs], sort_keys=True)
    if key not in _POOLS:
        _POOLS[key] = HostPool(task, sizes, kwargs)
    return _POOLS[key]


@atexit.register
def close_all() -> None:
    for pool in _POOLS.values():
        pool.close()
