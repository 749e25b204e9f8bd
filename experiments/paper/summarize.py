"""Print the mean r_base (or another column) per run over consecutive windows
of a run's metrics.csv (or the metrics.csv.gz of a results folder).

    python -m experiments.paper.summarize runs/pendulum-swingup/xxx/metrics.csv --window 50000

One line per run: seed, w_target, phase reached and the mean r_base of each
window of ``--window`` env steps (the paper's "last 50k steps" figure is the
last column when the run's length is a multiple of the window).
"""

from __future__ import annotations

import argparse
import csv
import gzip
from collections import defaultdict


def open_metrics(path: str):
    """A metrics.csv, or the metrics.csv.gz of a results folder, opened as text."""
    return (gzip.open if path.endswith(".gz") else open)(path, "rt", newline="")


def windows(path: str, window: int, key: str = "r_base") -> dict:
    """run -> (row of the last chunk, [mean of `key` per window])."""
    if window < 1:
        raise ValueError(f"window={window}: must be at least 1 env step")
    per_run = defaultdict(list)
    with open_metrics(path) as f:
        reader = csv.DictReader(f)
        columns = [c for c in reader.fieldnames or [] if c not in ("chunk", "step", "run")]
        if key not in columns:
            raise ValueError(f"key={key!r} is not a column of {path}; "
                             f"columns: {', '.join(columns)}")
        for row in reader:
            per_run[int(row["run"])].append(row)
    out = {}
    for run, rows in sorted(per_run.items()):
        sums = defaultdict(list)
        for r in rows:
            sums[(int(r["step"]) - 1) // window].append(float(r[key]))
        out[run] = (rows[-1], [sum(v) / len(v) for _, v in sorted(sums.items())])
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("metrics", nargs="+")
    p.add_argument("--window", type=int, default=50_000, help="env steps per window")
    p.add_argument("--key", default="r_base", help="the metrics.csv column to average")
    args = p.parse_args()
    for path in args.metrics:
        try:
            per_run = windows(path, args.window, args.key)
        except ValueError as e:
            p.error(str(e))
        print(f"{path}: mean {args.key} per {args.window} steps")
        for run, (last, means) in per_run.items():
            cells = " ".join(f"{m:.3f}" for m in means)
            print(f"  run {run} seed {last['seed']} w_target {float(last['w_target']):.2f} "
                  f"step {last['step']} phase {last['phase']}: {cells}")


if __name__ == "__main__":
    main()
