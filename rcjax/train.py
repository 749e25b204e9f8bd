"""``python -m rcjax.train env=walker-run [key=value ...]`` (Hydra CLI).

Keys and their defaults: ``rcjax/conf/config.yaml``. The host only sees chunk
boundaries: it logs, draws the progress bar and writes checkpoints there.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import time

import jax
import numpy as np
import yaml

import envs
from rcjax import memory, provenance
from rcjax.checkpoint import Checkpointer, RunDirLock
from rcjax.config import (
    ConfigError,
    Experiment,
    check_keys,
    compile_cache_dir,
    local_devices,
    resolve,
)
from rcjax.logger import MetricsLog, failed_chunks, read_history
from rcjax.trainer import Runner

# Keys a resumed run may change; everything else comes from its config.yaml.
RESUMABLE = {"resume", "total_steps", "progress", "tensorboard", "checkpoint_every",
             "compile_cache", "physics_workers"}
# Keys added after runs were already written, with the behaviour those runs had
# (a run dir without the key resumes as it was trained); other new keys take
# today's default.
WRITTEN_BEFORE = {"physics": "faithful", "reward_formulation": "outcome_outside",
                  "reset_every": 1}
STOPPED = 130  # the exit code after Ctrl-C or SIGTERM stopped a run early (the shell's for SIGINT)
COMPILE_CACHE_BYTES = 4 * 2**30  # compile_cache's size, least recently used evicted first


class _Interrupt:
    """First Ctrl-C or SIGTERM (``kill``, a batch scheduler's stop): finish the
    chunk, checkpoint, stop. A second Ctrl-C: stop now. A second SIGTERM changes
    nothing: a scheduler escalates with SIGKILL, and a sweep that forwards its
    own SIGTERM may repeat one the program already had."""

    SIGNALS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}

    def __init__(self):
        self.requested = False

    def __enter__(self):
        self.previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def _handle(self, signum, frame):
        if self.requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return
        self.requested = True
        name = self.SIGNALS[signum]
        again = "again " if signum == signal.SIGINT else ""
        print(f"\nrcjax: {name}: stopping after this chunk (Ctrl-C {again}to abort)",
              file=sys.stderr)

    def __exit__(self, *exc):
        for s, handler in self.previous.items():
            signal.signal(s, handler)


def train(
    exp: Experiment,
    run_dir: str,
    *,
    resume: bool = False,
    progress: bool = True,
    tensorboard: bool = True,
    checkpoint_every: int = 50,
    chunks_per_call: int = 1,
    stop_after_chunks: int | None = None,
    runner: Runner | None = None,
    devices=None,
):
    """Trains every run of ``exp``; returns ``(train_state, metrics_history)``.

    ``metrics_history`` maps each metric to an array ``[chunks, N]`` of the
    chunks run by this call. ``stop_after_chunks`` stops early (as Ctrl-C does)
    once that many chunks are complete in total.
    """
    cfg = exp.train
    total_chunks = exp.total_steps // cfg.chunk_steps
    phases = (("prefill", cfg.prefill_chunks), ("training", total_chunks - cfg.prefill_chunks))
    for name, n in phases:
        if n % chunks_per_call:
            raise ConfigError(
                f"chunks_per_call={chunks_per_call} must divide the {n} {name} chunks")
    env = envs.make(exp.env_name, **exp.env_kwargs)
    runner = runner or Runner(cfg, env, chunks_per_call=chunks_per_call, devices=devices)
    hp = exp.hparams
    # Before anything is allocated: a sweep that cannot fit fails here, in one line.
    memory.check_fits(memory.state_bytes(runner, hp, exp.keys()), exp.num_runs, runner.devices)
    unused = memory.unused_rows(cfg.buffer_capacity, exp.total_steps)
    if unused and not resume:
        print(unused, file=sys.stderr)
    os.makedirs(run_dir, exist_ok=True)
    with RunDirLock(run_dir):
        return _train(exp, run_dir, runner, hp, total_chunks, resume=resume, progress=progress,
                      tensorboard=tensorboard, checkpoint_every=checkpoint_every,
                      chunks_per_call=chunks_per_call, stop_after_chunks=stop_after_chunks)


def _train(exp, run_dir, runner, hp, total_chunks, *, resume, progress, tensorboard,
           checkpoint_every, chunks_per_call, stop_after_chunks):
    """``train``'s loop, with the run directory locked."""
    cfg = exp.train
    ts = runner.init(hp, exp.keys())
    ckpt = Checkpointer(run_dir)
    done = 0
    if resume:
        done, ts = ckpt.restore(ts)
    else:
        with open(os.path.join(run_dir, "config.yaml"), "w") as f:
            yaml.safe_dump(exp.settings, f, sort_keys=False)
    provenance.record(run_dir, runner.devices, done, resume)
    log = MetricsLog(run_dir, exp.runs, tensorboard=tensorboard,
                     resume_chunk=done if resume else None)
    if resume:  # a run that failed before stays stopped
        hp = hp.replace(active=np.where(_failed_runs(run_dir, exp.num_runs), 0.0, 1.0)
                        .astype(np.float32))
    bar = _progress_bar(exp, done, progress)
    history: dict[str, list] = {}
    t0, compile_s = time.perf_counter(), None
    try:
        with _Interrupt() as interrupt:
            while done < total_chunks:
                ts, metrics = runner.step(hp, ts, done)
                metrics = jax.device_get(metrics)
                if compile_s is None:
                    compile_s = time.perf_counter() - t0
                for c in range(chunks_per_call):
                    done += 1
                    chunk_metrics = {k: np.asarray(v[c]) for k, v in metrics.items()}
                    log.write(done, chunk_metrics)
                    hp = _stop_failed_runs(exp, hp, done, chunk_metrics)
                    for k, v in chunk_metrics.items():
                        history.setdefault(k, []).append(v)
                    _update_bar(bar, cfg.chunk_steps, chunk_metrics)
                stop = interrupt.requested or (
                    stop_after_chunks is not None and done >= stop_after_chunks)
                if stop or done % checkpoint_every == 0 or done == total_chunks:
                    ckpt.save(done, ts)
                if stop:
                    break
    finally:
        ckpt.wait()
        ckpt.close()
        log.close()
        if bar is not None:
            bar.close()
    if done < total_chunks:
        print(f"rcjax: stopped after {done} of {total_chunks} chunks; continue with "
              f"resume={run_dir}", file=sys.stderr)
    return ts, {k: np.stack(v) for k, v in history.items()}


# Metrics that are NaN by design at times (no episode ended, no success defined).
_MAY_BE_NAN = {"episode_return", "episode_return_base", "success_rate"}


def _stop_failed_runs(exp: Experiment, hp, chunk: int, metrics: dict):
    """Stops each run that went non-finite in this chunk (``metrics['failed']``
    while it was active), with one line naming it and what went non-finite."""
    new = np.flatnonzero((metrics["failed"] > 0) & (np.asarray(hp.active) > 0))
    for i in new:
        what = [k for k, v in metrics.items() if k not in _MAY_BE_NAN and k != "failed"
                and np.issubdtype(np.asarray(v).dtype, np.floating) and not np.isfinite(v[i])]
        run = exp.runs[i]
        print(f"rcjax: run {run['run']} (seed {run['seed']}) went non-finite in chunk {chunk} "
              f"({', '.join(what) if what else 'its network parameters'}); it is stopped with "
              f"its last finite networks, the other runs go on", file=sys.stderr, flush=True)
    if not new.size:
        return hp
    active = np.asarray(hp.active).copy()
    active[new] = 0.0
    return hp.replace(active=active)


def _failed_runs(run_dir: str, num_runs: int) -> np.ndarray:
    """[N] bool: the runs that metrics.csv marks as failed in any chunk."""
    return _failed_in(read_history(run_dir, num_runs, missing_ok=True), num_runs)


def _failed_in(history: dict, num_runs: int) -> np.ndarray:
    return failed_chunks(history, num_runs).any(axis=0)


def _progress_bar(exp: Experiment, done: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=exp.total_steps, initial=done * exp.train.chunk_steps, unit="step",
                unit_scale=True, dynamic_ncols=True,
                desc=f"{exp.env_name} {exp.train.algo} x{exp.num_runs}")


def _update_bar(bar, steps: int, m: dict) -> None:
    if bar is None:
        return
    bar.set_postfix(w=f"{np.mean(m['w']):.3f}", phase1=f"{int(np.sum(m['phase']))}",
                    r_base=f"{np.mean(m['r_base']):.3f}", refresh=False)
    bar.update(steps)


def summary(exp: Experiment, history: dict, last_steps: int = 50_000) -> str:
    """Per run: the mean over the last ``last_steps`` steps (the paper's result)."""
    n = max(1, min(len(history["r_base"]), math.ceil(last_steps / exp.train.chunk_steps)))
    mode = exp.train.curriculum.mode  # the runs' own where the curriculum is swept
    lines = [f"{'run':>4} {'seed':>4} {'w_target':>8} {'r_base':>8} {'r_w_target':>10} "
             f"{'phase':>5} {'t_switch':>9} {'curriculum':>10}"]
    for i, run in enumerate(exp.runs):
        lines.append(
            f"{i:>4} {run['seed']:>4} {run['w_target']:>8.3f} "
            f"{history['r_base'][-n:, i].mean():>8.4f} "
            f"{history['r_w_target'][-n:, i].mean():>10.4f} "
            f"{int(history['phase'][-1, i]):>5} {int(history['t_switch'][-1, i]):>9} "
            f"{run.get('curriculum', mode):>10}"
        )
    return "\n".join(lines)


def never_switched(exp: Experiment, history: dict) -> list[str]:
    """One line per curriculum run still in phase 0 at its last chunk, saying how
    near its switch came: an unreachable threshold (``gamma_rbase`` above any
    ``r_base`` the env gives, ``t_fixed`` past the run) leaves the run on ``r_base``
    alone, and the table's phase column alone does not say why."""
    cfg, hp = exp.train.curriculum, exp.hparams.curriculum
    if "phase" not in history or not len(history["phase"]):
        return []
    chunks, steps = len(history["phase"]), int(np.max(history["step"]))
    lines = []
    for i, run in enumerate(exp.runs):
        if run.get("curriculum", cfg.mode) != "rc" or history["phase"][-1, i] > 0:
            continue
        if cfg.switch == "fixed":
            why = f"t_fixed={float(hp.t_fixed[i]):g} is past its last step {steps}"
        elif cfg.switch == "base_reward":
            why = (f"its highest chunk r_base {np.nanmax(history['r_base'][:, i]):.4g} is "
                   f"below gamma_rbase={float(hp.gamma_rbase[i]):g}")
        elif cfg.switch == "actor_fit":
            fit = history["actor_fit_loss"][:, i]
            low = np.nanmin(fit) if np.isfinite(fit).any() else math.nan
            why = (f"actor_fit_loss < gamma_fit={float(hp.gamma_fit[i]):g} never held on "
                   f"m_fit={cfg.m_fit} chunks in a row (lowest {low:.4g})")
        else:
            earliest = cfg.earliest_convergence_chunk
            why = (f"its {chunks} chunks end before chunk {earliest}, the earliest it can fire"
                   if chunks < earliest else
                   f"slope < eps_slope={float(hp.eps_slope[i]):g} with r_base > "
                   f"baseline_factor={float(hp.baseline_factor[i]):g} x its prefill's never "
                   f"held on m_slope={cfg.m_slope} chunks in a row")
        lines.append(f"rcjax: run {run['run']} (seed {run['seed']}) never left phase 0 "
                     f"(switch={cfg.switch}: {why}); it trained on r_base alone (w = 0)")
    return lines


def _settings_from_hydra(cfg) -> tuple[dict, list[str]]:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from omegaconf import OmegaConf

    settings = OmegaConf.to_container(cfg, resolve=True)
    hc = HydraConfig.get()
    if hc.mode == RunMode.MULTIRUN:
        settings["run_dir"] = hc.runtime.output_dir
    overridden = [o.split("=", 1)[0].lstrip("+~") for o in hc.overrides.task]
    return settings, overridden


def _resume_settings(settings: dict, overridden: list[str]) -> dict:
    run_dir = settings["resume"]
    path = os.path.join(run_dir, "config.yaml")
    if not os.path.exists(path):
        raise ConfigError(f"resume={run_dir!r} has no config.yaml (not an rcjax run directory)")
    extra = sorted(set(overridden) - RESUMABLE)
    if extra:
        raise ConfigError(f"resume takes its config from {path}; {extra[0]!r} cannot change "
                          f"(allowed with resume: {', '.join(sorted(RESUMABLE))})")
    with open(path) as f:
        saved = yaml.safe_load(f)
    saved.update({k: settings[k] for k in overridden if k in RESUMABLE})
    saved.update({k: WRITTEN_BEFORE.get(k, v) for k, v in settings.items() if k not in saved})
    saved["resume"] = run_dir
    return saved


def _main(cfg) -> None:
    # Hydra sets the root logger to INFO; orbax and absl are chatty there.
    logging.getLogger().setLevel(logging.WARNING)
    settings, overridden = _settings_from_hydra(cfg)
    if settings.get("resume") is not None:
        settings = _resume_settings(settings, overridden)
    cache = compile_cache_dir(settings["compile_cache"])
    exp = resolve(settings)
    if cache is not None:
        # Same program, same executable: a rerun or a resume of the same
        # config loads it instead of compiling again (BENCHMARKS.md has the
        # compile times).
        jax.config.update("jax_compilation_cache_dir", cache)
        # A size cap turns on JAX's LRU eviction and its file lock, so sweeps
        # neither fill the disk nor race when jobs share the directory.
        jax.config.update("jax_compilation_cache_max_size", COMPILE_CACHE_BYTES)
    devices = local_devices(settings["devices"])
    if len(devices) > 1 and exp.env_kwargs.get("physics") == "mujoco":
        raise ConfigError(f"devices={len(devices)} is not supported with physics=mujoco (its "
                          "host threads serve one device); use devices=1, or physics=fast")
    if exp.num_runs % len(devices):
        raise ConfigError(f"devices={len(devices)} must divide the {exp.num_runs} runs")
    run_dir = exp.settings["run_dir"]
    print(f"rcjax: {exp.num_runs} run(s) of {exp.env_name} ({exp.train.algo}, "
          f"curriculum={settings['curriculum']}) on {len(devices)} "
          f"{devices[0].platform} device(s); "
          f"run_dir={run_dir}", file=sys.stderr)
    _, history = train(
        exp, run_dir, resume=settings.get("resume") is not None,
        progress=bool(settings["progress"]), tensorboard=bool(settings["tensorboard"]),
        checkpoint_every=int(settings["checkpoint_every"]),
        chunks_per_call=int(settings["chunks_per_call"]), devices=devices,
    )
    whole = read_history(run_dir, exp.num_runs, missing_ok=True)
    chunks = whole.get("chunk")
    finished = chunks is not None and chunks.size > 0 and \
        int(np.max(chunks)) >= exp.total_steps // exp.train.chunk_steps
    if history:  # from metrics.csv: the whole run, not only this process's chunks
        print(summary(exp, whole))
        for line in never_switched(exp, whole) if finished else ():
            print(line, file=sys.stderr)
    failed = np.flatnonzero(_failed_in(whole, exp.num_runs))
    if failed.size:
        print(f"rcjax: {failed.size} of {exp.num_runs} run(s) failed (went non-finite): run(s) "
              f"{', '.join(str(i) for i in failed)}; see the 'failed' column of "
              f"{os.path.join(run_dir, 'metrics.csv')}", file=sys.stderr)
        raise SystemExit(3)
    if not finished:
        raise SystemExit(STOPPED)


_STARTED = time.time()


def _forget_hydra_outputs() -> None:
    """Removes what Hydra wrote for a run that failed before it began (its
    ``.hydra`` record and log, made by this process), and the run directory if
    that leaves it empty: a bad value leaves nothing behind."""
    from hydra.core.hydra_config import HydraConfig

    out = HydraConfig.get().runtime.output_dir
    subdir = os.path.join(out, HydraConfig.get().output_subdir)
    mine = [os.path.join(subdir, f) for f in ("config.yaml", "hydra.yaml", "overrides.yaml")]
    mine.append(os.path.join(out, f"{HydraConfig.get().job.name}.log"))
    for path in mine:
        if os.path.isfile(path) and os.path.getmtime(path) >= _STARTED - 1:
            os.remove(path)
    for d in (subdir, os.path.join(out, ".hydra"), out):
        if os.path.isdir(d) and not os.listdir(d) and not os.path.samefile(d, os.getcwd()):
            os.rmdir(d)


def _precheck(argv: list[str]) -> None:
    """Rejects unknown keys in one line, before Hydra prints its longer error."""
    keys = [a.split("=", 1)[0] for a in argv if "=" in a and not a.startswith("-")]
    check_keys(k for k in keys if not k.startswith(("hydra.", "+hydra", "hydra/")))


def main() -> None:
    import hydra
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("rcjax_run_dir"):
        OmegaConf.register_new_resolver("rcjax_run_dir",
                                        lambda resume, run_dir: resume or run_dir)
    if not OmegaConf.has_resolver("rcjax_hydra_subdir"):
        OmegaConf.register_new_resolver(
            "rcjax_hydra_subdir",
            lambda resume, now: ".hydra" if resume is None else f".hydra/resume-{now}")

    @hydra.main(config_path="conf", config_name="config", version_base=None)
    def entry(cfg) -> None:
        try:
            _main(cfg)
        except ConfigError as e:
            print(f"rcjax: error: {e}", file=sys.stderr)
            _forget_hydra_outputs()
            raise SystemExit(2) from None
        except Exception as e:
            # A host env (ManiSkill worker) failed inside the compiled call: the
            # bridge has printed its one-line cause; JAX's traceback adds nothing.
            if "HostEnvError" in str(e):
                raise SystemExit(1) from None
            raise

    try:
        _precheck(sys.argv[1:])
    except ConfigError as e:
        print(f"rcjax: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    entry()


if __name__ == "__main__":
    main()
