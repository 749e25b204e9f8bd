"""Per-chunk metrics: ``metrics.csv`` (one row per run and chunk) and TensorBoard."""

from __future__ import annotations

import csv
import math
import os

import numpy as np

FIRST_COLUMNS = ["chunk", "step", "run", "seed", "w_target", "curriculum", "w", "phase",
                 "t_switch", "r_base", "r_aux", "r_w_target", "episode_return",
                 "episode_return_base", "success_rate"]


class MetricsLog:
    """Appends chunk metrics; on resume, drops rows past the checkpoint first."""

    def __init__(self, run_dir: str, runs, tensorboard: bool = True, resume_chunk=None):
        self.path = os.path.join(run_dir, "metrics.csv")
        self.runs = list(runs)
        self.columns = None
        if resume_chunk is not None and os.path.exists(self.path):
            rows = _read_rows(self.path)
            self.columns = list(rows[0].keys()) if rows else None
            if self.columns:
                _rewrite(self.path, self.columns,
                         [r for r in rows if int(r["chunk"]) <= resume_chunk])
        elif os.path.exists(self.path):
            os.remove(self.path)
        self.writers = []
        if tensorboard:
            from tensorboardX import SummaryWriter

            self.writers = [SummaryWriter(os.path.join(run_dir, "tb", f"run_{r['run']:03d}"))
                            for r in self.runs]

    def write(self, chunk_index: int, metrics: dict[str, np.ndarray]) -> None:
        """``metrics``: name -> array [N] for chunk number ``chunk_index`` (1-based)."""
        rows = []
        for i, run in enumerate(self.runs):
            row = {"chunk": chunk_index, **run}
            row.update({k: _scalar(v[i]) for k, v in metrics.items()})
            rows.append(row)
        if self.columns is None:
            rest = sorted(set(rows[0]) - set(FIRST_COLUMNS))
            self.columns = [c for c in FIRST_COLUMNS if c in rows[0]] + rest
            _rewrite(self.path, self.columns, [])
        elif new := sorted(set(rows[0]) - set(self.columns)):
            # A run resumed by a version that logs more: widen the header rather
            # than drop the new metrics; earlier rows read back as NaN there.
            self.columns = self.columns + new
            _rewrite(self.path, self.columns, _read_rows(self.path))
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.columns).writerows(rows)
        for writer, row in zip(self.writers, rows):
            for k, v in row.items():
                if k not in ("chunk", "run", "seed", "step") and isinstance(v, float) \
                        and math.isfinite(v):
                    writer.add_scalar(k, v, row["step"])

    def close(self) -> None:
        for w in self.writers:
            w.close()


def read_history(run_dir: str, num_runs: int, missing_ok: bool = False
                 ) -> dict[str, np.ndarray]:
    """``metrics.csv`` back as name -> array ``[chunks, num_runs]`` (numeric columns;
    empty cells, e.g. NaN metrics, read as NaN): the whole run, also after resumes.
    With ``missing_ok``, a run without the file yet has an empty history."""
    if missing_ok and not os.path.exists(os.path.join(run_dir, "metrics.csv")):
        return {}
    rows = _read_rows(os.path.join(run_dir, "metrics.csv"))
    out = {}
    for name in rows[0] if rows else ():
        try:
            values = [float(r[name]) if r[name] != "" else math.nan for r in rows]
        except ValueError:
            continue
        out[name] = np.asarray(values).reshape(-1, num_runs)
    return out


def failed_chunks(history: dict[str, np.ndarray], num_runs: int) -> np.ndarray:
    """``[chunks, num_runs]`` bool: the chunks a :func:`read_history` marks ``failed``
    (went non-finite; from the first such chunk on, the run is stopped)."""
    if "failed" not in history:
        return np.zeros((len(history.get("chunk", ())), num_runs), bool)
    return np.nan_to_num(history["failed"]) > 0


def _read_rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _rewrite(path: str, columns: list[str], rows) -> None:
    """Replace ``path`` whole or not at all: a kill mid-write keeps the old file."""
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def _scalar(x):
    x = np.asarray(x).item()
    return int(x) if isinstance(x, (bool, np.bool_)) else x
