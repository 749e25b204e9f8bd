"""The committed results (``experiments/paper/results/``): each folder's
``report.md`` is what ``reproduce report`` writes from the folder's own
metrics, so no table there holds a number its metrics do not give."""

import gzip
import os
import re
import shutil

import pytest
import yaml

from experiments.paper import reproduce

RESULTS = os.path.join(os.path.dirname(reproduce.__file__), "results")
FOLDERS = sorted(d for d in os.listdir(RESULTS)
                 if os.path.exists(os.path.join(RESULTS, d, "report.md")))


def _programs(folder: str):
    """(experiment, env, program directory, metrics file) of every program the
    folder holds, read from the run_dir its config.yaml was trained with."""
    out = []
    for where, _, files in os.walk(os.path.join(RESULTS, folder)):
        if "config.yaml" not in files:
            continue
        with open(os.path.join(where, "config.yaml")) as f:
            run_dir = yaml.safe_load(f)["run_dir"]
        exp, env, program = os.path.normpath(run_dir).split(os.sep)[-3:]
        metrics = next(os.path.join(where, m) for m in ("metrics.csv", "metrics.csv.gz")
                       if m in files)
        out.append((exp, env, program, metrics))
    return out


def test_every_results_folder_holds_its_programs():
    assert len(FOLDERS) >= 15
    for folder in FOLDERS:
        assert _programs(folder), f"{folder} has no config.yaml beside its metrics"


@pytest.mark.parametrize("folder", FOLDERS)
def test_committed_report_is_what_its_metrics_give(folder, tmp_path):
    programs = _programs(folder)
    (name,) = {exp for exp, *_ in programs}
    exp = reproduce.load(name)
    for _, env, program, metrics in programs:
        dst = tmp_path / name / env / program
        dst.mkdir(parents=True)
        with (gzip.open if metrics.endswith(".gz") else open)(metrics, "rb") as src, \
                open(dst / "metrics.csv", "wb") as out:
            shutil.copyfileobj(src, out)
    dirs = {program for _, _, program, _ in programs}
    labels = [p.label for p in exp.programs()
              if os.path.basename(exp.run_dir("", "", p.label)) in dirs]
    assert len(labels) == len(dirs), f"{folder}: a program directory names no program of {name}"
    exp = reproduce.subset(exp, sorted({env for _, env, _, _ in programs}), labels)
    written = open(reproduce.report(exp, str(tmp_path))).read()
    committed = open(os.path.join(RESULTS, folder, "report.md")).read()
    assert written.rstrip("\n") == committed.rstrip("\n"), (
        f"{folder}/report.md is not what `reproduce report` writes from its metrics")
    # Every figure the report links is committed beside it.
    for png in re.findall(r"\]\(([^)]+\.png)\)", committed):
        assert os.path.exists(os.path.join(RESULTS, folder, png)), f"{folder}: {png}"
