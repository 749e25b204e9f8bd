"""rcjax.logger: metrics.csv across resumes keeps every row it should and every
column any chunk logged, and is replaced whole or not at all."""

import csv

import numpy as np
import pytest

from rcjax import logger
from rcjax.logger import MetricsLog, read_history

RUNS = [{"run": 0, "seed": 0}, {"run": 1, "seed": 1}]


def _chunk(c, **extra):
    return {"step": np.full(2, 1000 * c), "r_base": np.array([c, 10.0 + c]), **extra}


def _header(path):
    with open(path, newline="") as f:
        return next(csv.reader(f))


def test_resume_drops_the_chunks_past_the_checkpoint(tmp_path):
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False)
    for c in range(1, 6):
        log.write(c, _chunk(c))
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False, resume_chunk=3)
    log.write(4, _chunk(40))
    h = read_history(str(tmp_path), 2)
    np.testing.assert_array_equal(h["chunk"][:, 0], [1, 2, 3, 4])
    np.testing.assert_array_equal(h["r_base"][:, 1], [11, 12, 13, 50])


def test_a_column_new_after_a_resume_widens_the_header(tmp_path):
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False)
    for c in (1, 2):
        log.write(c, _chunk(c))
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False, resume_chunk=2)
    log.write(3, _chunk(3, term_r_x=np.array([0.5, 0.25])))
    log.write(4, _chunk(4, term_r_x=np.array([0.75, 1.0])))
    assert _header(tmp_path / "metrics.csv")[-1] == "term_r_x"
    h = read_history(str(tmp_path), 2)
    np.testing.assert_array_equal(h["chunk"][:, 0], [1, 2, 3, 4])
    np.testing.assert_array_equal(h["term_r_x"], [[np.nan, np.nan], [np.nan, np.nan],
                                                  [0.5, 0.25], [0.75, 1.0]])
    np.testing.assert_array_equal(h["r_base"][:, 0], [1, 2, 3, 4])


def test_a_column_missing_after_a_resume_is_left_empty(tmp_path):
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False)
    log.write(1, _chunk(1, q_mean=np.array([2.0, 3.0])))
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False, resume_chunk=1)
    log.write(2, _chunk(2))
    h = read_history(str(tmp_path), 2)
    np.testing.assert_array_equal(h["q_mean"], [[2.0, 3.0], [np.nan, np.nan]])


def test_a_rewrite_broken_off_leaves_the_old_file(tmp_path, monkeypatch):
    log = MetricsLog(str(tmp_path), RUNS, tensorboard=False)
    for c in (1, 2, 3):
        log.write(c, _chunk(c))
    before = (tmp_path / "metrics.csv").read_text()

    def killed(self, rows):
        raise KeyboardInterrupt

    monkeypatch.setattr(logger.csv.DictWriter, "writerows", killed)
    with pytest.raises(KeyboardInterrupt):
        MetricsLog(str(tmp_path), RUNS, tensorboard=False, resume_chunk=1)
    assert (tmp_path / "metrics.csv").read_text() == before
