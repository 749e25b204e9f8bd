"""experiments.paper.summarize: per-window means of a run's metrics.csv, read as
rcjax's own logger writes it."""

import gzip
import shutil
import sys

import numpy as np
import pytest

from experiments.paper import summarize
from rcjax.logger import MetricsLog


def _log(tmp_path):
    """Two runs, chunks of 25k steps to 125k; run i, chunk c has r_base = 10 i + c."""
    runs = [{"run": 0, "seed": 3, "w_target": 0.25}, {"run": 1, "seed": 4, "w_target": 0.75}]
    log = MetricsLog(str(tmp_path), runs, tensorboard=False)
    for c in range(1, 6):
        log.write(c, {"step": np.full(2, 25_000 * c), "phase": np.array([c > 2, c > 3]),
                      "r_base": np.array([c, 10.0 + c]), "r_aux": np.array([-c, -c])})
    log.close()
    return str(tmp_path / "metrics.csv")


def test_windows_are_the_means_of_whole_windows_of_env_steps(tmp_path):
    out = summarize.windows(_log(tmp_path), window=50_000)
    # Windows (0, 50k], (50k, 100k], (100k, 150k]: chunks {1, 2}, {3, 4}, {5}.
    assert sorted(out) == [0, 1]
    last, means = out[0]
    np.testing.assert_allclose(means, [1.5, 3.5, 5.0])
    np.testing.assert_allclose(out[1][1], [11.5, 13.5, 15.0])
    assert (last["seed"], last["step"], last["phase"]) == ("3", "125000", "1")
    np.testing.assert_allclose(summarize.windows(_log(tmp_path), 50_000, "r_aux")[1][1],
                               [-1.5, -3.5, -5.0])


def test_a_gzipped_metrics_file_reads_as_the_plain_one(tmp_path):
    plain = _log(tmp_path)
    with open(plain, "rb") as src, gzip.open(tmp_path / "metrics.csv.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    assert summarize.windows(str(tmp_path / "metrics.csv.gz"), 50_000) == \
        summarize.windows(plain, 50_000)


def test_cli_prints_one_line_per_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["summarize", _log(tmp_path), "--window", "125000"])
    summarize.main()
    lines = capsys.readouterr().out.splitlines()
    assert lines[1:] == ["  run 0 seed 3 w_target 0.25 step 125000 phase 1: 3.000",
                         "  run 1 seed 4 w_target 0.75 step 125000 phase 1: 13.000"]


@pytest.mark.parametrize("args, message", [
    (["--window", "0"], "window=0: must be at least 1 env step"),
    (["--key", "r_bse"], "key='r_bse' is not a column of"),
])
def test_bad_window_or_column_is_a_one_line_error(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.setattr(sys, "argv", ["summarize", _log(tmp_path), *args])
    with pytest.raises(SystemExit) as e:
        summarize.main()
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in err
    if "key=" in message:
        assert "r_base" in err and "r_aux" in err  # the allowed columns are named
