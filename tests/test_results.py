"""The committed results (``experiments/paper/results/``) hold no number their
metrics do not give: each folder's ``report.md`` is what ``reproduce report``
writes from the folder's own metrics, the tables of its README are those
metrics, and each row of the project README's results table is in a report."""

import csv
import dataclasses
import os
import re
import shutil

import numpy as np
import pytest
import yaml

import envs
from experiments.paper import reproduce, soft_bound, switch
from experiments.paper.summarize import open_metrics, windows

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, "experiments", "paper", "results")
DIAGNOSTICS = os.path.join(REPO, "experiments", "diagnostics", "results")
# What the results say, task by task: the prose the project README points to.
FINDINGS = os.path.join(RESULTS, "README.md")
FOLDERS = sorted(d for d in os.listdir(RESULTS)
                 if os.path.exists(os.path.join(RESULTS, d, "report.md")))


def _programs(folder: str):
    """(experiment, env, program directory, metrics file) of every program the
    folder holds, read from the run_dir its config.yaml was trained with; a
    seed part of a program (``reproduce run --seed``) is ``<program>/seed<K>``."""
    out = []
    for where, _, files in sorted(os.walk(os.path.join(RESULTS, folder))):
        if "config.yaml" not in files:
            continue
        with open(os.path.join(where, "config.yaml")) as f:
            run_dir = yaml.safe_load(f)["run_dir"]
        names = os.path.normpath(run_dir).split(os.sep)
        part = names.pop() if re.fullmatch(r"seed\d+", names[-1]) else None
        exp, env, program = names[-3:]
        program = os.path.join(program, part) if part else program
        metrics = next(os.path.join(where, m) for m in ("metrics.csv", "metrics.csv.gz")
                       if m in files)
        out.append((exp, env, program, metrics))
    return out


def test_every_results_folder_holds_its_programs():
    assert len(FOLDERS) >= 15
    for folder in FOLDERS:
        assert _programs(folder), f"{folder} has no config.yaml beside its metrics"


def _staged(folder: str, root) -> reproduce.Experiment:
    """The folder's programs copied under ``root`` as ``reproduce run`` lays
    them out; returns its experiment, narrowed to those programs."""
    programs = _programs(folder)
    (name,) = {exp for exp, *_ in programs}
    exp = reproduce.load(name)
    for _, env, program, metrics in programs:
        dst = root / name / env / program
        dst.mkdir(parents=True)
        with open_metrics(metrics) as src, open(dst / "metrics.csv", "w", newline="") as out:
            shutil.copyfileobj(src, out)
        for kept in ("config.yaml", "provenance.yaml"):  # the report's "Made with"
            if os.path.exists(beside := os.path.join(os.path.dirname(metrics), kept)):
                shutil.copy(beside, dst / kept)
    dirs = {program.split(os.sep)[0] for _, _, program, _ in programs}
    labels = [p.label for p in exp.programs()
              if os.path.basename(exp.run_dir("", "", p.label)) in dirs]
    assert len(labels) == len(dirs), f"{folder}: a program directory names no program of {name}"
    return reproduce.subset(exp, sorted({env for _, env, _, _ in programs}), labels)


@pytest.mark.parametrize("folder", FOLDERS)
def test_committed_report_is_what_its_metrics_give(folder, tmp_path):
    exp = _staged(folder, tmp_path)
    written = open(reproduce.report(exp, str(tmp_path))).read()
    committed = open(os.path.join(RESULTS, folder, "report.md")).read()
    assert written.rstrip("\n") == committed.rstrip("\n"), (
        f"{folder}/report.md is not what `reproduce report` writes from its metrics")
    # Every figure the report links is committed beside it.
    for png in re.findall(r"\]\(([^)]+\.png)\)", committed):
        assert os.path.exists(os.path.join(RESULTS, folder, png)), f"{folder}: {png}"


_NUMBER = re.compile(r"-?\d+\.\d+(?: ± \d+\.\d+)?")


def _tables(report: str):
    """Every markdown table of a report, as rows of {column: cell}."""
    tables, header = [], None
    for line in report.splitlines() + [""]:
        if not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if header is None:
            header = cells
            tables.append([])
        elif not set(line) <= set("|-"):
            tables[-1].append(dict(zip(header, cells)))
    return tables


def _readme_rows():
    """The README's results table: (task, w_target, algorithm, budget, baseline, RC)."""
    readme = open(os.path.join(REPO, "README.md")).read()
    (rows,) = [t for t in _tables(readme) if "paper RC" in (t[0] if t else {})]
    out = []
    for r in rows:
        task, w = re.fullmatch(r"(\S+) \((\S+)\)", r["task (w_target)"]).groups()
        out.append((task, float(w), r["algorithm"], r["steps, seeds, card"],
                    _NUMBER.match(r["baseline"]).group(), _NUMBER.match(r["RC"]).group()))
    return out


@pytest.mark.parametrize("row", _readme_rows(), ids=lambda r: f"{r[0]}-{r[1]:g}-{r[2]}")
def test_readme_results_row_is_in_a_committed_report(row):
    """Each number of the README's results table is the r_w_target of a
    committed report, in a folder named for the row's card, steps and seeds."""
    task, w, algo, budget, baseline, rc = row
    steps, seeds, card = (s.strip() for s in budget.split(","))
    found = []
    for folder in FOLDERS:
        if not (folder.startswith(card.lower() + "-") and f"-{steps}-{seeds}seed" in folder):
            continue
        report = open(os.path.join(RESULTS, folder, "report.md")).read()
        section = report.split("## r_w_target", 1)[-1]
        tables = _tables(section)  # the first is the r_w_target table
        for r in tables[0] if tables else []:
            if r["env"] != task or float(r.get("w_target", w)) != w:
                continue
            cells = (r.get(algo, ""), r.get(f"RC-{algo}", ""))
            found.append((folder, *(_NUMBER.match(c).group() if _NUMBER.match(c) else None
                                    for c in cells)))
    assert (baseline, rc) in [f[1:] for f in found], (
        f"README's {task} {algo} row ({baseline}, {rc}) is in no committed report; "
        f"reports of {card}, {steps}, {seeds} seed(s) give {found}")


_METRICS = {"r_w_target": "r_w_target", "r_base": "r_base", "r_aux": "r_aux",
            "success rate": "success_rate", "success_rate": "success_rate"}


def _job(header: str, jobs) -> str | None:
    """The job a README column is about: its first word is the job's algorithm
    (SAC, RC-TD3, ...); further words pick among jobs that share it
    ("RC-SAC in base": "RC-SAC outcome_in_base")."""
    first, *rest = re.split(r"[ ,]+", header.replace("*", "").strip())
    same = [j for j in jobs if j.split()[0] == first]
    suffix = "_".join(rest[:2])
    if len(same) > 1:
        same = [j for j in same if suffix and j.endswith(suffix)]
    return same[0] if len(same) == 1 else None


@pytest.mark.parametrize("folder", FOLDERS)
def test_folder_readme_numbers_are_its_metrics(folder, tmp_path):
    """The tables of a results folder's README (mean ± std over seeds of the
    last 50k steps' means, by metric and job) are what its metrics give."""
    exp = _staged(folder, tmp_path)
    exp = dataclasses.replace(exp, metrics=tuple(sorted(set(_METRICS.values()))))
    groups, _ = reproduce.collect(exp, str(tmp_path))
    readme = open(os.path.join(RESULTS, folder, "README.md")).read()
    checked = 0
    for table in _tables(readme):
        for row in table:
            cells = list(row.values())
            if cells[0] in exp.envs:  # a row per task: r_w_target
                env, w, metric = cells[0], None, "r_w_target"
            elif cells[0] in _METRICS:  # a row per metric, of the folder's one task
                env, w, metric = exp.envs[0], None, _METRICS[cells[0]]
            elif (named := [(e, m) for e in exp.envs for m in _METRICS
                            if cells[0] == f"{e} {m}"]):  # a row per task and metric
                (env, name), w = named[0], None
                metric = _METRICS[name]
            elif re.fullmatch(r"\d*\.\d+", cells[0]) and cells[1] in _METRICS:
                env, w, metric = exp.envs[0], float(cells[0]), _METRICS[cells[1]]
            else:
                continue
            for header, cell in row.items():
                job = _job(header, exp.jobs)
                number = _NUMBER.search(cell.replace("**", ""))
                if job is None or number is None:
                    continue
                (g,) = [g for (e, j, gw), g in groups.items()
                        if e == env and j == job and (w is None or abs(gw - w) < 1e-9)]
                mean, std, n = reproduce.mean_std(g["final"][metric])
                want = f"{mean:.3f}" + (f" ± {std:.3f}" if " ± " in number.group() else "")
                assert number.group() == want, (
                    f"{folder}/README.md: {env} {job} {metric} reads {number.group()}, "
                    f"its metrics give {want}")
                checked += 1
    assert checked, f"{folder}/README.md has no table of its numbers"


def _probe(name: str, tmp_path) -> str:
    """A diagnostics probe's metrics and config, as a program directory."""
    for src, dst in ((f"{name}.csv.gz", "metrics.csv.gz"), (f"{name}.yaml", "config.yaml")):
        os.symlink(os.path.join(DIAGNOSTICS, src), tmp_path / dst)
    return str(tmp_path)


def test_the_pullcubetool_tau_probe_table_is_its_metrics(tmp_path):
    """The probe table of the PullCubeToolMO-v1 README (seed 1 at two tau):
    each run's peak mean Q and last-50k means are what its metrics give."""
    critics = {c.swept["tau"]: c for c in
               soft_bound.critics(_probe("pullcubetool_rc_sac_tau_cpu", tmp_path))}
    with open_metrics(os.path.join(DIAGNOSTICS, "pullcubetool_rc_sac_tau_cpu.csv.gz")) as f:
        rows = list(csv.DictReader(f))
    readme = open(os.path.join(RESULTS, "cpu-2026-12-24-PullCubeToolMO-v1-200k-1seed",
                               "README.md")).read()
    probe = [row for table in _tables(readme) for row in table
             if list(row.values())[0].startswith("seed 1, tau")]
    assert len(probe) == 2
    for row in probe:
        tau = list(row.values())[0].split("tau ")[1]
        run = [r for r in rows if r["tau"] == tau]
        assert len(run) == 200
        last_50k = {k: f"{np.mean([float(r[k]) for r in run[-50:]]):.3f}"
                    for k in ("r_base", "r_w_target")}
        q = [float(r["q_mean"]) for r in run]
        peak = int(np.nanargmax(q))
        assert row["peak mean Q (chunk)"] == f"{q[peak]:.1f} ({peak + 1})"
        assert row["r_base, last 50k"] == last_50k["r_base"]
        assert row["r_w_target, last 50k"] == last_50k["r_w_target"]
        assert row["switch"] == f"{int(float(run[-1]['t_switch'])) // 1000}k"
        assert row["largest mean Q after 100k"] == f"{max(q[100:]):.1f}"
        excess, chunk = critics[float(tau)].largest_excess(phase0=True)
        assert row["phase-0 excess (chunk)"].startswith(f"{excess:.1f} ({chunk})")


def _text(path: str) -> str:
    """A README with its line breaks and indents folded to single spaces."""
    return " ".join(open(path).read().split())


MANISKILL = ("PickCubeMO-v1", "LiftPegUprightMO-v1", "PullCubeMO-v1", "PullCubeToolMO-v1")


def test_the_maniskill_phase_0_overestimate_is_the_metrics(tmp_path):
    """Each ManiSkill3 RC-SAC run's largest phase-0 excess over the soft-value
    bound (``experiments.paper.soft_bound``), the RC-TD3 runs' nearest approach
    to theirs, and the PickCubeMO-v1 probe's at tau 0.995, are the numbers the
    findings and the folders' READMEs give."""
    excess = {}
    for task in MANISKILL:
        folder = os.path.join(RESULTS, f"cpu-2026-12-24-{task}-200k-1seed")
        (rc,) = [c for c in soft_bound.critics(folder) if c.curriculum == "rc"]
        excess[task] = rc.largest_excess(phase0=True)
    findings = _text(FINDINGS)
    assert ("by {:.0f} on PickCubeMO-v1, {:.0f} on LiftPegUprightMO-v1, {:.0f} on "
            "PullCubeMO-v1 and {:.0f} on PullCubeToolMO-v1".format(
                *(excess[t][0] for t in MANISKILL))) in findings
    folder = {t: _text(os.path.join(RESULTS, f"cpu-2026-12-24-{t}-200k-1seed", "README.md"))
              for t in MANISKILL}
    assert "{:.1f} at chunk {}".format(*excess["PickCubeMO-v1"]) in folder["PickCubeMO-v1"]
    assert excess["PullCubeMO-v1"][1] == excess["PullCubeToolMO-v1"][1] == 42
    assert ("PullCubeToolMO-v1 stood {:.0f} and {:.0f} above their bound at chunk 42".format(
        excess["PullCubeMO-v1"][0], excess["PullCubeToolMO-v1"][0]) in folder["PickCubeMO-v1"])
    assert ("largest excess over the bound was {:.1f}, at chunk {}".format(
        *excess["LiftPegUprightMO-v1"]) in folder["LiftPegUprightMO-v1"])
    assert ("| seed 0, tau 0.99 (the run above) | 156k | 325.5 (200) | {:.1f} ({}) |".format(
        *excess["PullCubeToolMO-v1"]) in folder["PullCubeToolMO-v1"])
    td3 = [c.largest_excess(phase0=True)[0] for task in MANISKILL for c in soft_bound.critics(
        os.path.join(RESULTS, f"cpu-2026-12-24-{task}-td3-200k-1seed")) if c.curriculum == "rc"]
    assert len(td3) == 4
    assert f"critics stayed at least {-max(td3):.0f} under theirs" in findings
    probe = {c.swept["tau"]: c for c in
             soft_bound.critics(_probe("pickcube_rc_sac_tau_cpu", tmp_path))}
    late, chunk = probe[0.995].largest_excess(phase0=True)
    assert chunk == 95
    assert f"stood {late:.1f} above the soft-value bound" in folder["PickCubeMO-v1"]
    assert f"rose {late:.1f} above it by 95k" in findings


def test_five_maniskill_baselines_lose_their_early_action_gains():
    """The README's ManiSkill3 bullet: which baselines (run 0, w_target from
    step 0) lost r_aux after 100k with a rising critic loss and no gain in
    r_base, and the ranges it gives, per 20k window of their metrics."""
    found, kept = {}, {}
    for task in MANISKILL:
        for algo, suffix in (("SAC", ""), ("TD3", "-td3")):
            path = os.path.join(RESULTS, f"cpu-2026-12-24-{task}{suffix}-200k-1seed",
                                "metrics.csv")
            (last, r_aux), (_, loss), (_, r_base) = (
                windows(path, 20_000, key)[0] for key in ("r_aux", "critic_loss", "r_base"))
            assert last["curriculum"] == "none" and len(r_aux) == 10
            loss = np.asarray(loss)
            cell = (max(r_aux[:5]), min(r_aux[5:]), np.nanmax(loss[5:]) / np.nanmin(loss[:5]))
            gain = max(r_base[5:]) - max(r_base[:5])
            (found if cell[1] <= -1.6 and cell[2] >= 5 and gain <= 0.02 else kept)[
                f"{algo} {task}"] = cell
    assert sorted(found) == ["SAC LiftPegUprightMO-v1", "SAC PullCubeMO-v1",
                             "TD3 LiftPegUprightMO-v1", "TD3 PickCubeMO-v1",
                             "TD3 PullCubeToolMO-v1"]
    best, worst, rise = zip(*found.values())
    findings = _text(FINDINGS)
    assert (f"(best 20k window of r_aux {max(best):.1f} to {min(best):.1f}) and lost part of "
            f"that after it (worst window {max(worst):.1f} to {min(worst):.1f}) while their "
            f"critic loss rose {min(rise):.0f}-{max(rise):.0f}x") in findings
    assert f"gave up as much r_aux ({kept['TD3 PullCubeMO-v1'][1]:.2f})" in findings


def test_no_dm_control_phase_0_sac_critic_exceeds_the_soft_value_bound():
    """As the PickCubeMO-v1 README says: across every committed DM Control SAC
    program, no phase-0 chunk's mean Q exceeds its bound, and the closest is
    the one it names."""
    closest = []
    for where, _, files in os.walk(RESULTS):
        if "config.yaml" not in files:
            continue
        with open(os.path.join(where, "config.yaml")) as f:
            settings = yaml.safe_load(f)
        if settings["algo"] != "sac" or envs.family(settings["env"]) != "dmc":
            continue
        for c in soft_bound.critics(where):
            if (found := c.largest_excess(phase0=True)) is not None:
                closest.append((found[0], settings["env"]))
    assert len(closest) >= 20
    excess, env = max(closest)
    assert excess < 0
    assert (f"the closest is {-excess:.1f} below it, {env}," in
            _text(os.path.join(RESULTS, "cpu-2026-12-24-PickCubeMO-v1-200k-1seed", "README.md")))


def _assert_same_run(probe: list[dict], committed: list[dict], logged: set[str]) -> None:
    """A probe's run equals a committed run chunk by chunk, over the probe's
    chunks, in every column both log (``run``, its index in the program,
    aside); ``logged`` must be among them."""
    columns = (set(probe[0]) & set(committed[0])) - {"run"}
    assert logged <= columns
    for a, b in zip(probe, committed):
        assert {c: a[c] for c in columns} == {c: b[c] for c in columns}


def _tau_probe(name: str, folder: str, curriculum: str, chunks: int, logged: set[str]):
    """A tau probe's metrics path and its rows by tau, once its tau 0.99 run
    (``chunks`` long) is checked to equal the ``curriculum`` run of the
    results folder's one-seed program."""
    path = os.path.join(DIAGNOSTICS, f"{name}.csv.gz")
    with open_metrics(path) as f:
        probe = list(csv.DictReader(f))
    with open_metrics(os.path.join(RESULTS, folder, "metrics.csv")) as f:
        committed = [r for r in csv.DictReader(f) if r["curriculum"] == curriculum]
    at = {tau: [r for r in probe if r["tau"] == tau] for tau in ("0.99", "0.995")}
    assert len(at["0.99"]) == chunks
    _assert_same_run(at["0.99"], committed, logged)
    return path, at


def _means(path: str, window: int, key: str, **where: str) -> list[float]:
    """The per-``window`` means of ``key`` of the one run whose logged
    columns match ``where``."""
    (means,) = [m for row, m in windows(path, window, key).values()
                if all(row[k] == v for k, v in where.items())]
    return means


def _switches(path: str) -> dict:
    """Per seed: the logged t_switch of a program's curriculum run (-1: never)."""
    return {int(row["seed"]): int(row["t_switch"])
            for row, _ in windows(path, 50_000).values() if row["curriculum"] == "rc"}


def test_the_pickcube_tau_probe_at_tau_099_is_the_committed_rc_sac_run():
    """The PickCubeMO-v1 probe's tau 0.99 run, trained beside a tau 0.995
    run, equals the results folder's RC-SAC run (trained beside SAC) in every
    logged column of its 100 chunks, as its README says."""
    _tau_probe("pickcube_rc_sac_tau_cpu", "cpu-2026-12-24-PickCubeMO-v1-200k-1seed", "rc", 100,
               {"r_base", "q_mean", "critic_loss", "alpha"})


def _span(values, digits: int = 2) -> str:
    """A range of values as the READMEs write it: "min-max"."""
    return f"{min(values):.{digits}f}-{max(values):.{digits}f}"


def _by_run(path: str, window: int, key: str) -> dict:
    """Per (curriculum, seed): a run's means of ``key`` per ``window`` steps."""
    return {(row["curriculum"], int(row["seed"])): np.asarray(means)
            for row, means in windows(path, window, key).values()}


def _by_run_of(paths, window: int, key: str) -> dict:
    """``_by_run`` over several programs whose seeds differ (a cell's seed parts)."""
    return {run: means for path in paths for run, means in _by_run(path, window, key).items()}


def _last(by_run: dict) -> dict:
    """Per (curriculum, seed): the last of a run's window means, as the READMEs
    print it (3 decimals)."""
    return {run: f"{means[-1]:.3f}" for run, means in by_run.items()}


def _last_window(path: str, key: str, window: int = 50_000) -> dict:
    """Per (curriculum, seed): a run's mean ``key`` over its last ``window``
    steps, as the READMEs print it (3 decimals)."""
    return _last(_by_run(path, window, key))


def _pairs(last: dict) -> str:
    """The seeds of a ``_last_window`` as the READMEs list them, in seed order:
    "curriculum / baseline, ..."."""
    return ", ".join(f"{last['rc', s]} / {last['none', s]}" for s in sorted({s for _, s in last}))


def test_the_pullcubetool_three_seed_critics_are_the_metrics():
    """The PullCubeToolMO-v1 three-seed README and the findings: each
    RC-SAC phase-0 critic's overestimate, and no late divergence as in the
    one-seed program (mean Q 325.5 at 200k)."""
    three = soft_bound.critics(os.path.join(RESULTS, "cpu-2026-12-24-PullCubeToolMO-v1-200k-3seed"))
    rc = sorted((c for c in three if c.curriculum == "rc"), key=lambda c: c.seed)
    sac = [c for c in three if c.curriculum == "none"]
    assert len(rc) == len(sac) == 3
    folder = _text(os.path.join(RESULTS, "cpu-2026-12-24-PullCubeToolMO-v1-200k-3seed",
                                "README.md"))
    excess = [c.largest_excess(phase0=True) for c in rc]
    assert ("{:.1f}, {:.1f} and {:.1f} above the soft-value bound (chunks {}, {}, {})".format(
        *(e for e, _ in excess), *(k for _, k in excess))) in folder
    late = [c.largest_q_after(100_000) for c in rc]
    assert f"mean Q after 100k is {min(late):.1f}-{max(late):.1f}" in folder
    assert f"at most {max(c.largest_q_after(100_000) for c in sac):.1f} for the SAC" in folder
    assert f"stayed at least {int(-max(c.largest_excess()[0] for c in sac))} under it" in folder
    assert f"(mean Q at most {max(late):.0f} after 100k)" in _text(FINDINGS)
    (one,) = [c for c in soft_bound.critics(os.path.join(
        RESULTS, "cpu-2026-12-24-PullCubeToolMO-v1-200k-1seed")) if c.curriculum == "rc"]
    assert one.peak() == (pytest.approx(325.5, abs=0.05), 200)


def test_the_pullcubetool_three_seed_pairs_are_the_metrics():
    """The per-seed r_w_target (last 50k) that the three-seed README and the
    findings' ManiSkill3 bullet give, SAC and RC-SAC by seed."""
    folder = os.path.join(RESULTS, "cpu-2026-12-24-PullCubeToolMO-v1-200k-3seed")
    last = _last_window(os.path.join(folder, "metrics.csv.gz"), "r_w_target")
    readme = _text(os.path.join(folder, "README.md"))
    assert f"{last['none', 0]} and {last['none', 1]} (paper 0.00 ± 0.00)" in readme
    assert f"Its {last['none', 2]} sets the cell's std" in readme
    assert f"({_pairs(last)})" in readme
    findings = _text(FINDINGS)
    assert f"({last['none', 0]} and {last['none', 1]} against 0.00 ± 0.00)" in findings
    assert f"after 100k ({last['none', 2]})" in findings


def _first_pass(path: str, threshold: float = 0.9, chunks: int = 10, chunk_steps: int = 1000):
    """Per (curriculum, seed): the step at which a run's mean r_base over
    ``chunks`` consecutive chunks first reaches ``threshold`` (None if never)."""
    out = {}
    for run, base in _by_run(path, chunk_steps, "r_base").items():
        held = np.convolve(base, np.ones(chunks) / chunks, "valid")
        hits = np.flatnonzero(held >= threshold)
        out[run] = int(hits[0] + chunks) * chunk_steps if hits.size else None
    return out


def test_the_ball_in_cup_and_fish_upright_three_seed_pairs_are_the_metrics():
    """The per-seed numbers the H200 ball_in_cup-catch / fish-upright README
    and the findings' bullets give: r_w_target pairs, r_base by seed,
    and when each run's r_base first held 0.9."""
    folder = os.path.join(RESULTS, "h200-2026-12-24-ball_in_cup-fish-upright-sac-500k-3seed")
    readme = _text(os.path.join(folder, "README.md"))
    findings = _text(FINDINGS)

    def last(task, key):
        return _last_window(os.path.join(folder, task, "metrics.csv.gz"), key)

    def pairs(values):
        return ", ".join(f"{values['rc', s]} / {values['none', s]}" for s in range(3))

    ball, fish = last("ball_in_cup-catch", "r_w_target"), last("fish-upright", "r_w_target")
    assert f"(RC-SAC / SAC, seeds 0-2): {pairs(ball)}." in readme
    assert f"every seed pair: {pairs(fish)}, with" in readme
    assert all(float(fish["rc", s]) > float(fish["none", s]) for s in range(3))
    base = last("fish-upright", "r_base")
    rc, sac = ("{}, {} and {}".format(*(base[m, s] for s in range(3))) for m in ("rc", "none"))
    assert f"with r_base {rc} against SAC's {sac}." in readme
    assert f"r_base over the last 50k {rc} against {sac})" in findings
    passed = _first_pass(os.path.join(folder, "ball_in_cup-catch", "metrics.csv.gz"))
    assert ("first passed 0.9 at {}k, {}k and {}k for SAC and at {}k, {}k and {}k".format(
        *(passed[m, s] // 1000 for m in ("none", "rc") for s in range(3)))) in readme
    earlier = sum(passed["none", s] < passed["rc", s] for s in range(3))
    assert earlier == 2
    assert "SAC learned the catch before RC-SAC in two seed pairs of three" in findings
    fish_passed = _first_pass(os.path.join(folder, "fish-upright", "metrics.csv.gz"))
    assert all(fish_passed["none", s] is None for s in range(3))
    assert [fish_passed["rc", s] for s in (0, 2)] == [363_000, 398_000]
    assert "seed 0 at 363k, when its 10-chunk r_base first passed 0.9" in readme
    assert "seed 2 at 483k, 85k after its r_base first passed 0.9 (398k)" in readme


def _program_folder(name: str):
    """A one-program results folder: its path, its metrics, its README and
    the findings (``FINDINGS``; both folded to single spaces)."""
    folder = os.path.join(RESULTS, name)
    ((*_, metrics),) = _programs(name)
    return folder, metrics, _text(os.path.join(folder, "README.md")), _text(FINDINGS)


def test_the_pullcube_three_seed_runs_are_the_metrics():
    """The PullCubeMO-v1 three-seed README and the findings' bullet:
    per-seed success and r_w_target pairs, SAC seed 0's critic divergence and
    the RC-SAC phase-0 overestimates, from its metrics."""
    folder, metrics, readme, findings = _program_folder("cpu-2026-12-24-PullCubeMO-v1-200k-3seed")

    success, score = _last_window(metrics, "success_rate"), _last_window(metrics, "r_w_target")
    assert ("RC-SAC {}, {} and {} (seeds 0-2), SAC {}, {} and {}".format(
        *(success[m, s] for m in ("rc", "none") for s in range(3)))) in readme
    learned = sorted(s for s in range(3) if float(success["rc", s]) > 0.1)
    assert learned == [1, 2] and all(float(success["none", s]) < 0.01 for s in range(3))
    assert (f"RC-SAC in two seeds ({success['rc', 1]} and {success['rc', 2]}) and SAC in none "
            f"(at most {max((success['none', s] for s in range(3)), key=float)})") in findings
    assert f"({_pairs(score)}, RC-SAC / SAC)" in readme
    critics = {(c.curriculum, c.seed): c for c in soft_bound.critics(folder)}
    peak, chunk = critics["none", 0].peak()
    excess, at = critics["none", 0].largest_excess()
    assert (f"to {peak:.1f} at chunk {chunk}, {excess:.1f} above the soft-value bound at "
            f"chunk {at}") in readme
    assert f"(mean Q {peak:.0f} at chunk {chunk}, {excess:.0f} above its bound)" in findings
    over = [critics["rc", s].largest_excess(phase0=True) for s in range(3)]
    assert "{:.1f}, {:.1f} and {:.1f} above the soft-value bound (chunks {}, {}, {})".format(
        *(e for e, _ in over), *(k for _, k in over)) in readme
    switches = _switches(metrics)
    assert [switches[s] for s in range(3)] == [103_000, 110_000, -1]


def test_the_pickcube_td3_tau_probe_is_its_metrics():
    """The PickCubeMO-v1 TD3 probe: its tau 0.99 run, trained beside a tau
    0.995 run, equals the committed TD3 baseline (trained beside RC-TD3) in
    every logged column of its 140 chunks, and the windows its README gives
    are its metrics."""
    path, at = _tau_probe("pickcube_td3_tau_cpu", "cpu-2026-12-24-PickCubeMO-v1-td3-200k-1seed",
                          "none", 140, {"r_base", "r_aux", "q_mean", "critic_loss"})
    assert len(at["0.995"]) == 140

    def per_10k(tau, key):
        return [f"{m:.3f}" for m in _means(path, 10_000, key, tau=tau)]

    slow, fast = per_10k("0.995", "r_w_target"), per_10k("0.99", "r_w_target")
    held = [float(x) for x in slow[3:]]
    readme = _text(os.path.join(RESULTS, "cpu-2026-12-24-PickCubeMO-v1-td3-200k-1seed",
                                "README.md"))
    assert f"r_w_target {max(held):.3f} to {min(held):.3f} per 10k window from 30k" in readme
    assert {per_10k("0.995", "critic_loss")[k] for k in range(8, 14)} == {"0.014"}
    assert "(r_w_target {}, {}, {} and {} per 10k window from 100k".format(*fast[10:]) in readme
    loss = per_10k("0.99", "critic_loss")
    assert "critic loss {} over 90k-100k, then {}, {}, {} and {}".format(*loss[9:]) in readme



def test_the_pickcube_td3_seed_0_rerun_on_another_host_matches_through_the_prefill_only():
    """The README's "Sweeps": the one-seed PickCubeMO-v1 TD3 program, run
    again with its config on another 2-core host, logged the same rows
    through the prefill's 10 chunks (the env's numbers) and differed from the
    first learning chunk on, by 1e-6 to 2e-4 (relative) in its losses and
    mean Q."""
    keys = ("critic_loss", "actor_loss", "q_mean")
    with open_metrics(os.path.join(DIAGNOSTICS, "pickcube_td3_seed0_rerun_cpu.csv.gz")) as f:
        rerun = list(csv.DictReader(f))
    committed = os.path.join(RESULTS, "cpu-2026-12-24-PickCubeMO-v1-td3-200k-1seed",
                             "metrics.csv")
    with open_metrics(committed) as f:
        first = list(csv.DictReader(f))[:len(rerun)]
    with open(os.path.join(DIAGNOSTICS, "pickcube_td3_seed0_rerun_cpu.yaml")) as f:
        config = yaml.safe_load(f)
    with open(os.path.join(os.path.dirname(committed), "config.yaml")) as f:
        assert {k: v for k, v in yaml.safe_load(f).items() if k != "run_dir"} == \
            {k: v for k, v in config.items() if k != "run_dir"}
    prefill = config["prefill_steps"] // config["chunk_steps"]
    assert [r for r in rerun if int(r["chunk"]) <= prefill] == \
        [r for r in first if int(r["chunk"]) <= prefill] and prefill == 10
    learning = [(a, b) for a, b in zip(rerun, first) if int(a["chunk"]) == prefill + 1]
    assert len(learning) == 2 and all(a["r_base"] == b["r_base"] for a, b in learning)
    rel = [abs(float(a[k]) - float(b[k])) / abs(float(b[k])) for a, b in learning for k in keys]
    assert 1e-6 <= min(rel) and max(rel) <= 2e-4 and f"{max(rel):.0e}" == "2e-04"
    readme = _text(os.path.join(REPO, "README.md"))
    assert (f"logged the same {prefill} prefill chunks and differed from its first learning "
            f"chunk on (by 1e-6 to 2e-4, relative,") in readme

def test_the_reacher_td3_three_seed_pairs_are_the_metrics():
    """The H200 reacher TD3 README and the findings' bullets: per-seed
    pairs, when r_base first held 0.9, reacher-hard's reached episodes, the
    switches, and the critics' closest approach to their bound."""
    folder = os.path.join(RESULTS, "h200-2026-12-24-reacher-td3-500k-3seed")
    readme = _text(os.path.join(folder, "README.md"))
    findings = _text(FINDINGS)

    def metrics(task):
        return os.path.join(folder, task, "metrics.csv.gz")

    assert ("(RC-TD3 / TD3, seeds 0-2): r_w_target {}; r_base {}; r_aux {}.".format(
        *(_pairs(_last_window(metrics("reacher-easy"), k))
          for k in ("r_w_target", "r_base", "r_aux")))) in readme
    passed = _first_pass(metrics("reacher-easy"))
    assert ("first passed 0.9 at {}k, {}k and {}k for TD3, and at {}k, {}k and {}k".format(
        *(passed[m, s] // 1000 for m in ("none", "rc") for s in range(3)))) in readme
    assert sum(passed["rc", s] < passed["none", s] for s in range(3)) == 2

    switches = {task: _switches(metrics(task)) for task in ("reacher-easy", "reacher-hard")}
    assert [switches["reacher-easy"][s] for s in range(3)] == [461_000, 276_000, 337_000]
    assert [switches["reacher-hard"][s] for s in range(3)] == [-1, 490_000, 387_000]
    assert "two of its switches came late (461k, 337k)" in findings

    hard = _last_window(metrics("reacher-hard"), "r_base")
    assert "0.715, 0.693 and 0.811 against TD3's 0.109, 0.402 and 0.251" in readme
    assert [hard["rc", s] for s in range(3)] == ["0.715", "0.693", "0.811"]
    assert [hard["none", s] for s in range(3)] == ["0.109", "0.402", "0.251"]
    reached = {run: int((base[-50:] > 0.9).sum())
               for run, base in _by_run(metrics("reacher-hard"), 1000, "r_base").items()}
    assert [reached["rc", s] for s in range(3)] == [35, 34, 40]
    assert [reached["none", s] for s in range(3)] == [5, 17, 12]
    assert ("reached the target (r_base > 0.9) in {}, {} and {}, and TD3 in {}, {} and {}".format(
        *(reached[m, s] for m in ("rc", "none") for s in range(3)))) in readme
    score = _last_window(metrics("reacher-hard"), "r_w_target")
    ahead = [s for s in range(3) if float(score["rc", s]) > float(score["none", s])]
    assert ahead == [0, 2] and "scores above TD3 in two seed pairs of three" in findings

    excess = [(*c.largest_excess(), c.curriculum, c.seed)
              for task in ("reacher-easy", "reacher-hard")
              for c in soft_bound.critics(os.path.join(folder, task))]
    top, chunk, mode, seed = max(excess)
    assert (mode, seed) == ("rc", 2) and top < 0
    assert f"reacher-easy RC-TD3 seed 2, {-top:.1f} below it at chunk {chunk}" in readme


def test_the_pullcube_td3_three_seed_runs_are_the_metrics():
    """The PullCubeMO-v1 TD3 three-seed README and the findings'
    bullet: per-seed success and r_w_target, the switches, TD3 seed 1's late
    loss and the critics' nearest approach to their bound."""
    folder, metrics, readme, findings = _program_folder(
        "cpu-2026-12-24-PullCubeMO-v1-td3-200k-3seed")

    success, score = _last_window(metrics, "success_rate"), _last_window(metrics, "r_w_target")
    assert ("RC-TD3 {}, {} and {} (seeds 0-2), TD3 {}, {} and {}".format(
        *(success[m, s] for m in ("rc", "none") for s in range(3)))) in readme
    assert [s for s in range(3) if float(success["rc", s]) > 0.5] == [0, 2]
    assert [s for s in range(3) if float(success["none", s]) > 0.5] == [0]
    assert (f"RC-TD3 in two ({success['rc', 0]} and {success['rc', 2]}) and TD3 in one "
            f"({success['none', 0]}; the others {success['none', 1]} and {success['none', 2]})"
            ) in findings
    assert f"({_pairs(score)}, RC-TD3 / TD3)" in readme
    assert all(float(score["rc", s]) < float(score["none", s]) for s in range(3))
    switches = _switches(metrics)
    assert [switches[s] for s in range(3)] == [-1, 134_000, -1]

    r_aux, q = (_means(metrics, 10_000, key, curriculum="none", seed="1")
                for key in ("r_aux", "q_mean"))
    held = r_aux[1:13]  # 10k-130k
    assert f"r_aux held at {max(held):.2f} to {min(held):.2f} per 10k window from 10k to 130k" \
        in readme
    assert f"then fell to {r_aux[13]:.3f} and {r_aux[14]:.3f} over 130k-150k" in readme
    assert f"mean Q rose from {q[12]:.1f} (120k-130k) to {q[16]:.1f} (160k-170k)" in readme
    assert f"as its mean Q rose from {q[12]:.0f} to {q[16]:.0f}" in findings

    critics = soft_bound.critics(folder)
    excess, chunk = max(c.largest_excess(phase0=True) for c in critics if c.curriculum == "rc")
    (nearest,) = [c for c in critics if c.curriculum == "rc"
                  and c.largest_excess(phase0=True) == (excess, chunk)]
    assert nearest.seed == 2 and excess < 0
    assert f"RC-TD3 seed 2's phase 0, {-excess:.1f} below it at chunk {chunk}" in readme
    assert f"(the three of PullCubeMO-v1's three-seed program at least {int(-excess)}," in findings


def test_the_liftpeg_td3_three_seed_runs_are_the_metrics():
    """The LiftPegUprightMO-v1 TD3 three-seed README: no run above the
    prefill's r_base, no switch, the per-seed r_w_target and r_aux, each TD3
    seed's early cut and later loss, and the critics' nearest approach."""
    folder, metrics, readme, findings = _program_folder(
        "cpu-2026-12-24-LiftPegUprightMO-v1-td3-200k-3seed")
    prefill = [m[0] for _, m in windows(metrics, 10_000, "r_base").values()]
    assert f"{min(prefill):.3f}-{max(prefill):.3f} in every run" in readme
    top = max(max(m[10:]) for _, m in windows(metrics, 1000, "r_base").values())
    assert f"no later chunk of any run exceeded {top:.3f}" in readme and top < 1.5 * min(prefill)
    assert set(_switches(metrics).values()) == {-1}

    score, aux = _last_window(metrics, "r_w_target"), _last_window(metrics, "r_aux")
    assert f"({_pairs(score)}, RC-TD3 / TD3)" in readme
    assert "(r_aux {}, {}, {})".format(*(aux["rc", s] for s in range(3))) in readme
    r_aux, loss = ({s: _means(metrics, 20_000, key, curriculum="none", seed=str(s))
                    for s in range(3)} for key in ("r_aux", "critic_loss"))
    assert "r_aux {:.3f}, {:.3f} and {:.3f} over 20k-40k (seeds 0-2)".format(
        *(r_aux[s][1] for s in range(3))) in readme
    assert [int(np.argmin(r_aux[s][2:])) + 2 for s in range(3)] == [9, 4, 7]
    assert ("after that at worst {:.3f} (seed 0, 180k-200k), {:.3f} (seed 1, 80k-100k) and "
            "{:.3f}").format(*(min(r_aux[s][2:]) for s in range(3))) in readme
    assert f"to {max(loss[0][1:]):.3f} and {max(loss[1][1:]):.3f} per 20k window" in readme
    assert f"critic loss at most {max(loss[2][1:]):.3f}" in readme

    critics = soft_bound.critics(folder)
    excess, chunk = max(c.largest_excess() for c in critics)
    (nearest,) = [c for c in critics if c.largest_excess() == (excess, chunk)]
    assert (nearest.curriculum, nearest.seed) == ("none", 1) and excess < 0
    assert f"TD3 seed 1, {-excess:.1f} below it at chunk {chunk}" in readme
    rc = max(c.largest_excess(phase0=True)[0] for c in critics if c.curriculum == "rc")
    assert f"at least {-rc:.1f} under it" in readme
    assert ("for TD3 on LiftPegUprightMO-v1 and PickCubeMO-v1, two for SAC on PickCubeMO-v1, "
            "one for SAC on LiftPegUprightMO-v1)" in " ".join(findings.split()))


def test_the_pullcubetool_td3_three_seed_runs_are_the_metrics():
    """The PullCubeToolMO-v1 TD3 three-seed README and the findings: the
    switches and final w, the successful episodes, each TD3 seed's early cut
    and seed 2's later loss, phase 0's r_base and action terms, and the
    critics' nearest approach."""
    folder, metrics, readme, findings = _program_folder(
        "cpu-2026-12-24-PullCubeToolMO-v1-td3-200k-3seed")
    switches = _switches(metrics)
    assert "({}k, {}k and {}k by seed)".format(*(switches[s] // 1000 for s in range(3))) in readme
    w = _by_run(metrics, 1000, "w")
    assert "at 200k w was {:.3f}, {:.3f} and {:.3f} of the 0.25 target".format(
        *(w["rc", s][-1] for s in range(3))) in readme
    episodes = {run: int(round(20 * sr.sum()))  # 20 50-step episodes a chunk
                for run, sr in _by_run(metrics, 1000, "success_rate").items()}
    assert ("{}, {} and {} of TD3's succeeded (seeds 0-2) and {}, {} and {} of RC-TD3's".format(
        *(episodes[c, s] for c in ("none", "rc") for s in range(3)))) in readme
    score, base, aux = (_last_window(metrics, k) for k in ("r_w_target", "r_base", "r_aux"))
    assert "every seed** ({}, {} and {} over the last 50k)".format(
        *(score["none", s] for s in range(3))) in readme
    assert ("({}, {} and {} against {}, {} and {} over the last 50k) with large actions "
            "(r_aux {}, {} and {})").format(*(base["rc", s] for s in range(3)),
                                            *(base["none", s] for s in range(3)),
                                            *(aux["rc", s] for s in range(3))) in readme
    assert f"every seed pair ({_pairs(score)}, RC-TD3 / TD3)" in readme
    r_aux, loss = ({s: _means(metrics, 20_000, key, curriculum="none", seed=str(s))
                    for s in range(3)} for key in ("r_aux", "critic_loss"))
    assert "(r_aux {:.3f}, {:.3f} and {:.3f} over 20k-40k)".format(
        *(r_aux[s][1] for s in range(3))) in readme
    worst = [min(r_aux[s][2:]) for s in (0, 1)]
    assert f"(at worst {worst[0]:.3f} and {worst[1]:.3f} per 20k window after 40k)" in readme
    assert int(np.argmin(r_aux[2][1:])) + 1 == 5 and int(np.argmax(loss[2][1:])) + 1 == 5
    assert (f"({r_aux[2][5]:.3f} over 100k-120k) while its critic loss rose from "
            f"{loss[2][2]:.3f} (40k-60k) to {loss[2][5]:.3f} per 20k window") in readme
    assert f"({r_aux[2][-1]:.3f} over the last 20k)" in readme
    assert (f"PullCubeToolMO-v1 TD3 seed 2 (r_aux {r_aux[2][1]:.2f} -> {r_aux[2][5]:.2f} per "
            f"20k window by 120k, as its critic loss rose from {loss[2][2]:.3f} to "
            f"{loss[2][5]:.3f})") in findings

    critics = soft_bound.critics(folder)
    excess, chunk = max(c.largest_excess() for c in critics)
    (nearest,) = [c for c in critics if c.largest_excess() == (excess, chunk)]
    assert (nearest.curriculum, nearest.seed) == ("rc", 0) and chunk * 1000 > switches[0]
    assert f"RC-TD3 seed 0, {-excess:.1f} below it at chunk {chunk}, after its switch" in readme
    rc = max(c.largest_excess(phase0=True)[0] for c in critics if c.curriculum == "rc")
    assert f"the RC-TD3 critics stayed at least {-rc:.1f} under it" in readme
    assert f"the three of PullCubeToolMO-v1's at least {-rc:.0f})" in findings
    assert all(c.peak()[0] < 0 for c in critics if c.curriculum == "none")


def test_the_finger_turn_td3_three_seed_runs_are_the_metrics():
    """The H200 finger-turn TD3 README and the findings: no run above the
    prefill's level, the zero-scoring episodes, the seed pairs' shared
    starts, the baselines' still hands and phase 0's large actions, the
    switch's longest streaks and the critics' nearest approach."""
    folder, tasks = "h200-2026-12-24-finger-turn-td3-500k-3seed", ("easy", "hard")
    readme, findings = _text(os.path.join(RESULTS, folder, "README.md")), _text(FINDINGS)
    metrics = {t: _task_metrics(folder, f"finger-turn-{t}") for t in tasks}
    base = {t: _by_run(metrics[t], 1000, "r_base") for t in tasks}
    aux = {t: _by_run(metrics[t], 50_000, "r_aux") for t in tasks}
    assert all(set(_switches(metrics[t]).values()) == {-1} for t in tasks)
    assert all(np.array_equal(base[t]["none", s][:10], base[t]["rc", s][:10])
               for t in tasks for s in range(3))
    prefill = [f"{base[t]['none', s][:10].mean():.3f}" for t in tasks for s in range(3)]
    assert "{}, {} and {} by seed on easy; {}, {} and {} on hard".format(*prefill) in readme
    zeros = {t: [int((r[-50:] == 0).sum()) for r in base[t].values()] for t in tasks}
    assert (f"{min(zeros['easy'])}-{max(zeros['easy'])} per run on easy and "
            f"{min(zeros['hard'])}-{max(zeros['hard'])} on hard") in readme
    together = [np.mean((base[t]["none", s][10:] > 0) == (base[t]["rc", s][10:] > 0))
                for t in tasks for s in range(3)]
    assert f"together on {100 * min(together):.0f}-{100 * max(together):.0f} % of" in readme

    def span(mode):
        every = np.concatenate([aux[t][mode, s][1:] for t in tasks for s in range(3)])
        return f"{every.min():.2f}-{every.max():.2f}"

    assert f"(r_aux {span('none')} per 50k window from 50k on)" in readme
    assert f"(r_aux {span('rc')} per 50k window from 50k on;" in readme

    streaks = {t: [r.longest_streak()[0] for r in sorted(
        switch.replay(os.path.join(RESULTS, folder, f"finger-turn-{t}")), key=lambda r: r.seed)]
        for t in tasks}
    assert ("the longest streak was {}, {} and {} chunks on easy and {}, {} and {} on hard".format(
        *streaks["easy"], *streaks["hard"])) in readme

    excess = [(*c.largest_excess(), t, c.curriculum, c.seed) for t in tasks
              for c in soft_bound.critics(os.path.join(RESULTS, folder, f"finger-turn-{t}"))]
    top, chunk, *who = max(excess)
    assert who == ["easy", "none", 1] and top < 0
    assert f"finger-turn-easy TD3 seed 1, {-top:.1f} below it at chunk {chunk}" in readme
    assert "(SAC and TD3, three seeds each): both baselines hold still" in findings


PENDULUM_FISH_TD3 = "h100-2026-12-24-pendulum-fish-swim-td3-500k-3seed"


def test_the_pendulum_and_fish_swim_td3_three_seed_runs_are_the_metrics():
    """The H100 pendulum-swingup / fish-swim TD3 README and the findings: the
    baselines' still hands, phase 0's swing-ups and large actions, the
    fish-swim prefill, the switch's guard and streaks and the critics'
    nearest approach."""
    tasks = ("pendulum-swingup", "fish-swim")
    readme = _text(os.path.join(RESULTS, PENDULUM_FISH_TD3, "README.md"))
    findings = _text(FINDINGS)
    metrics = {t: _task_metrics(PENDULUM_FISH_TD3, t) for t in tasks}
    base = {t: _by_run(metrics[t], 1000, "r_base") for t in tasks}
    aux = {t: _by_run(metrics[t], 50_000, "r_aux") for t in tasks}
    last = {t: {k: _last_window(metrics[t], k) for k in ("r_base", "r_aux", "r_w_target")}
            for t in tasks}

    still = {t: _span(np.concatenate([aux[t]["none", s][1:] for s in range(3)])) for t in tasks}
    assert (f"r_aux {still['pendulum-swingup']} per 50k window from 50k on in "
            f"pendulum-swingup and {still['fish-swim']} in fish-swim") in readme
    pend = base["pendulum-swingup"]
    swung = [np.flatnonzero(pend["none", s] > 0.9) + 1 for s in range(3)]  # chunk k ends at k*1000
    assert swung[0].size == swung[2].size == 0
    assert (f"seed 1 began to swing up late ({swung[1].size} chunks scored above 0.9, the "
            f"first at {swung[1][0]}k; r_base {last['pendulum-swingup']['r_base']['none', 1]} "
            "over the last 50k), "
            f"the other two never did (r_base {last['pendulum-swingup']['r_base']['none', 0]})"
            ) in readme
    up = [int((pend["rc", s][-50:] > 0.9).sum()) for s in range(3)]
    zero = [int((pend["rc", s][-50:] == 0).sum()) for s in range(3)]
    assert up[1] == 0 and (pend["rc", 1] <= 0.9).all()
    assert (f"seed 0 scored above 0.9 in {up[0]} and exactly 0 in {zero[0]}, seed 2 in {up[2]} "
            f"and {zero[2]}; seed 1 never scored above 0.9 (r_base "
            f"{last['pendulum-swingup']['r_base']['rc', 1]} over the last 50k)") in readme
    rc_aux = [float(last["pendulum-swingup"]["r_aux"]["rc", s]) for s in range(3)]
    assert f"(r_aux {_span(rc_aux, 3)}) it is" in readme
    fish = last["fish-swim"]
    assert f"({_span([float(fish['r_base']['rc', s]) for s in range(3)], 3)} over the last 50k)" \
        in readme
    prefill = [f"{base['fish-swim']['rc', s][:10].mean():.3f}" for s in range(3)]
    assert "steps: {}, {} and {} by seed;".format(*prefill) in readme
    assert f"(r_aux {_span([float(fish['r_aux']['rc', s]) for s in range(3)], 3)})" in readme
    guard = {t: [100 * np.mean(base[t]["rc", s][100:] > 1.5 * base[t]["rc", s][:10].mean())
                 for s in range(3)] for t in tasks}
    streaks = {t: [r.longest_streak()[0] for r in sorted(
        switch.replay(os.path.join(RESULTS, PENDULUM_FISH_TD3, t)), key=lambda r: r.seed)]
        for t in tasks}
    assert ("from 100k on {:.0f} %, {:.0f} % and {:.0f} % of the chunks were above the guard, "
            "and the longest streaks were {}, {} and {} chunks by seed").format(
        *guard["pendulum-swingup"], *streaks["pendulum-swingup"]) in readme
    assert ("{:.0f} %, {:.0f} % and {:.0f} % of the chunks above the guard, longest streaks "
            "{}, {} and {}").format(*guard["fish-swim"], *streaks["fish-swim"]) in readme
    for t, words in (("pendulum-swingup", "chunk {} on pendulum-swingup"),
                     ("fish-swim", "chunk {} on fish-swim")):
        top, chunk, curriculum, seed = max(
            (*c.largest_excess(), c.curriculum, c.seed)
            for c in soft_bound.critics(os.path.join(RESULTS, PENDULUM_FISH_TD3, t)))
        assert (curriculum, seed) == ("none", 1) and top < 0
        assert f"{-top:.1f} below it at " + words.format(chunk) in readme
    mean = {t: np.mean([float(last[t]["r_w_target"]["none", s]) for s in range(3)]) for t in tasks}
    assert f"{0.49 - mean['pendulum-swingup']:.3f} below the paper's 0.49 ± 0.01" in readme
    assert f"within {0.51 - mean['fish-swim']:.3f} of the paper's 0.51 ± 0.01" in readme
    sac = _last_window(_task_metrics("h200-2026-12-23-pendulum-swingup-sac-500k-3seed",
                                     "pendulum-swingup"), "r_w_target")
    sac_mean = np.mean([float(sac["none", s]) for s in range(3)])
    assert (f"hold still, {0.49 - mean['pendulum-swingup']:.3f} (TD3) and {0.49 - sac_mean:.3f} "
            "(SAC) below the paper's 0.49 ± 0.01") in findings
    assert f"as TD3 ({mean['fish-swim']:.3f} ± " in findings



BALL_FISH_TD3 = "h100-2026-12-25-ball_in_cup-fish-upright-td3-500k-3seed"


def test_the_ball_in_cup_and_fish_upright_td3_three_seed_runs_are_the_metrics():
    """The H100 ball_in_cup-catch / fish-upright TD3 README: the seed pairs,
    when each run first held the catch, the switches, phase 0's upright fish
    and large actions, the baseline's small ones, the guards set by each
    seed's prefill, and the critics' nearest approach to their bound."""
    readme = _text(os.path.join(RESULTS, BALL_FISH_TD3, "README.md"))
    ball, fish = (_task_metrics(BALL_FISH_TD3, t) for t in ("ball_in_cup-catch", "fish-upright"))

    def by_seed(values, jobs=("rc", "none")):
        return ", ".join(" / ".join(values[j, s] for j in jobs) for s in range(3))

    assert f"(RC-TD3 / TD3, seeds 0-2): {by_seed(_last_window(ball, 'r_w_target'))}." in readme
    chunks = _by_run(ball, 1000, "r_base")
    assert all((v[-50:] > 0.9).all() for v in chunks.values()) and len(chunks) == 6
    passed = _first_pass(ball)
    assert ("first passed 0.9 at {}k, {}k and {}k for TD3 and at {}k, {}k and {}k".format(
        *(passed[m, s] // 1000 for m in ("none", "rc") for s in range(3)))) in readme
    assert [passed["rc", s] < passed["none", s] for s in range(3)] == [True, True, False]
    assert f"{(passed['rc', 2] - passed['none', 2]) // 1000}k later in the third" in readme
    ball_switch = _switches(ball)
    assert "switches fired at {}k, {}k and {}k".format(
        *(ball_switch[s] // 1000 for s in range(3))) in readme
    replayed = sorted(switch.replay(os.path.join(RESULTS, BALL_FISH_TD3, "ball_in_cup-catch")),
                      key=lambda r: r.seed)
    assert [r.longest_streak()[0] for r in replayed] == [10, 10, 10]
    assert f"w reached 0.5 by {(max(ball_switch.values()) + 200_000) // 1000}k" in readme

    last = {k: _last_window(fish, k) for k in ("r_base", "r_aux", "r_w_target")}
    assert "r_base over the last 50k is {}, {} and {} by seed against TD3's {}, {} and {}".format(
        *(last["r_base"][m, s] for m in ("rc", "none") for s in range(3))) in readme
    base = _by_run(fish, 1000, "r_base")
    up = {m: [int((base[m, s][-50:] > 0.9).sum()) for s in range(3)] for m in ("rc", "none")}
    low = {m: [int((base[m, s][-50:] < 0.1).sum()) for s in range(3)] for m in ("rc", "none")}
    assert ("it ended {}, {} and {} upright (r_base above 0.9) against TD3's {}, {} and {}, and "
            "{}, {} and {} below 0.1 against TD3's {}, {} and {}").format(
        *up["rc"], *up["none"], *low["rc"], *low["none"]) in readme
    aux = {m: [float(last["r_aux"][m, s]) for s in range(3)] for m in ("rc", "none")}
    assert f"Its r_aux is {_span(aux['rc'], 3)} (TD3: {_span(aux['none'], 3)})" in readme
    pairs = by_seed(last["r_w_target"])
    assert all(float(last["r_w_target"]["rc", s]) < float(last["r_w_target"]["none", s])
               for s in range(3))
    assert f"below TD3 in every seed pair: {pairs}." in readme
    aux50 = _by_run(fish, 50_000, "r_aux")
    base50 = _by_run(fish, 50_000, "r_base")
    assert (f"(r_aux {_span(np.concatenate([aux50['none', s][1:] for s in range(3)]), 2)} per "
            f"50k window from 50k on) with r_base "
            f"{_span(np.concatenate([base50['none', s] for s in range(3)]), 2)} per 50k window"
            ) in readme
    prefill = [base["rc", s][:10].mean() for s in range(3)]
    assert all(np.array_equal(base["rc", s][:10], base["none", s][:10]) for s in range(3))
    below = sum(float(last["r_base"]["none", s]) < prefill[s] for s in range(3))
    assert below == 2 and "below the random prefill's in two seeds" in readme
    assert "(the first 10k steps: {:.3f}, {:.3f} and {:.3f} by seed)".format(*prefill) in readme
    td3 = np.mean([float(v) for v in
                   (_by_run(fish, 50_000, "r_w_target")["none", s][-1] for s in range(3))])
    assert f"It is {0.76 - td3:.3f} below the paper's 0.76 ± 0.03" in readme
    guard = [1.5 * p for p in prefill]
    assert (f"({prefill[0]:.3f} and {prefill[2]:.3f} for seeds 0 and 2, so guards of "
            f"{guard[0]:.2f} and {guard[2]:.2f}) or not ({prefill[1]:.3f} for seed 1, a guard "
            f"of {guard[1]:.2f})") in readme
    fish_switch = _switches(fish)
    assert fish_switch == {0: -1, 1: 414_000, 2: -1}
    ends = [fish_switch[s] // 1000 if fish_switch[s] > 0 else 500 for s in range(3)]
    above = [100 * np.mean(base["rc", s][100:ends[s]] > guard[s]) for s in range(3)]
    streaks = [r.longest_streak()[0] for r in sorted(
        switch.replay(os.path.join(RESULTS, BALL_FISH_TD3, "fish-upright")), key=lambda r: r.seed)]
    assert ("{:.0f} %, {:.0f} % and {:.0f} % of the chunks were above the guard; the longest "
            "streaks were {}, {} and {} chunks").format(*above, *streaks) in readme
    rc50 = {s: ", ".join(f"{v:.3f}" for v in base50["rc", s][-3:]) for s in (0, 2)}
    assert f"(r_base {rc50[0]} over the last three 50k windows)" in readme
    assert f"seed 2 levelled off ({rc50[2]}) below its guard" in readme
    w_end = _by_run(fish, 1000, "w")["rc", 1][-1]
    assert f"switched at 414k and ended at w = {w_end:.3f}" in readme
    for task, words in (("ball_in_cup-catch", "the closest is {:.1f} below it (RC-TD3 seed {} at "
                                              "chunk {} on ball_in_cup-catch)"),
                        ("fish-upright", "on fish-upright {:.1f} below it (RC-TD3 seed {} at "
                                         "chunk {})")):
        top, chunk, curriculum, seed = max(
            (*c.largest_excess(), c.curriculum, c.seed)
            for c in soft_bound.critics(os.path.join(RESULTS, BALL_FISH_TD3, task)))
        assert curriculum == "rc" and top < 0
        assert words.format(-top, seed, chunk) in readme
    findings = _text(FINDINGS)
    assert "and RC-TD3's phase 0 before TD3 in two of three" in findings
    fish_base = {m: [float(last["r_base"][m, s]) for s in range(3)] for m in ("rc", "none")}
    assert (f"(r_base {_span(fish_base['rc'], 3)} against {_span(fish_base['none'], 3)}), but only "
            f"seed 1 switched (at 414k)") in findings
    assert (f"{guard[0]:.2f} and {guard[2]:.2f} for seeds 0 and 2, {guard[1]:.2f} for seed 1"
            in findings)
    assert "two of the three fish-upright RC-TD3 seeds (H100" in findings


def _seed_parts(folder: str, seeds) -> list[str]:
    """The metrics of a folder's seed parts (``seed<K>/``), after checking that
    their configs differ only in seed and run directory."""
    configs = []
    for k in seeds:
        with open(os.path.join(folder, f"seed{k}", "config.yaml")) as f:
            configs.append(yaml.safe_load(f))
    assert [c["seed"] for c in configs] == list(seeds)
    for other in configs[1:]:
        assert {k for k in configs[0] if configs[0][k] != other[k]} == {"seed", "run_dir"}
    return [os.path.join(folder, f"seed{k}", "metrics.csv.gz") for k in seeds]


PICKCUBE_TD3 = "cpu-2026-12-25-PickCubeMO-v1-td3-200k-3seed"
PICKCUBE_SAC = "cpu-2026-12-25-PickCubeMO-v1-200k-2seed"


def _flat_readme(folder: str) -> str:
    """A results folder's README on one line, without bold, for its prose."""
    return " ".join(_text(os.path.join(folder, "README.md")).replace("**", "").split())


def _successes(paths) -> dict:
    """Per (curriculum, seed): the episodes a run of the seed parts succeeded
    in, after checking that each ran 4,000 (200k steps of 50-step episodes)."""
    success, episodes = (_by_run_of(paths, 1000, k) for k in ("success_rate", "episodes"))
    assert {int(episodes[run].sum()) for run in episodes} == {4000}
    return {run: int(round(float((success[run] * episodes[run]).sum()))) for run in success}


def _seed_critics(folder: str, seeds) -> dict:
    """Per (curriculum, seed): ``soft_bound``'s critic of each seed part's run."""
    return {(c.curriculum, c.seed): c for k in seeds
            for c in soft_bound.critics(os.path.join(folder, f"seed{k}"))}


def _seed_streaks(folder: str, seeds) -> list:
    """Per seed part: its curriculum run's longest phase-0 streak, replayed."""
    return [switch.replay(os.path.join(folder, f"seed{k}"))[0].longest_streak() for k in seeds]


def test_the_pickcube_sac_two_seed_runs_are_the_metrics():
    """The PickCubeMO-v1 SAC two-seed README (a program per seed), its
    one-seed folder's pointer and the findings: successes, the seed pairs,
    seed 1's phase 0, critic and switch, and its SAC's lost and regained
    action-term cut."""
    folder = os.path.join(RESULTS, PICKCUBE_SAC)
    flat = _flat_readme(folder)
    seeds = (0, 1)
    paths = _seed_parts(folder, seeds)
    won = _successes(paths)
    assert won["rc", 0] == won["rc", 1] == 0
    assert (f"SAC succeeded in {won['none', 0]} (seed 0) and {won['none', 1]} (seed 1), "
            "RC-SAC in none") in flat
    last = {k: _last(_by_run_of(paths, 50_000, k)) for k in ("r_w_target", "r_base", "r_aux")}
    assert all(float(last["r_w_target"]["rc", s]) < float(last["r_w_target"]["none", s])
               for s in seeds)
    assert f"(RC-SAC / SAC: {_pairs(last['r_w_target'])})" in flat
    assert f"larger actions in both (r_aux {_pairs(last['r_aux'])})" in flat
    gap = max(abs(float(last["r_base"]["rc", s]) - float(last["r_base"]["none", s]))
              for s in seeds)
    assert f"r_base within {gap:.3f} of SAC's ({_pairs(last['r_base'])})" in flat
    per20k = {k: _by_run_of(paths, 20_000, k) for k in ("r_base", "r_aux", "q_mean")}
    base, aux, q = per20k["r_base"], per20k["r_aux"], per20k["q_mean"]
    assert ("r_base {} per 20k window to 140k (seed 0: {} to 120k), against SAC's {:.3f} and "
            "{:.3f} over 40k-60k".format(", ".join(f"{v:.3f}" for v in base["rc", 1][:7]),
                                          _span(base["rc", 0][:6], 3), base["none", 0][2],
                                          base["none", 1][2])) in flat
    critics = _seed_critics(folder, seeds)
    (e1, c1), (e0, c0) = (critics["rc", s].largest_excess(phase0=True) for s in (1, 0))
    assert ("mean Q peaked at {:.1f} at chunk {} and stood {:.1f} above the bound at chunk {} "
            "(seed 0: {:.1f} at chunk {}, {:.1f} above it at chunk {}".format(
                *critics["rc", 1].peak(), e1, c1, *critics["rc", 0].peak(), e0, c0)) in flat
    assert {s: _switches(path)[s] for s, path in zip(seeds, paths)} == {0: 114_000, 1: 151_000}
    streaks = _seed_streaks(folder, seeds)
    assert streaks == [(10, 105_000, 114_000), (10, 142_000, 151_000)]
    assert ("r_base rose to {:.3f}, {:.3f} and {:.3f} per 20k window from 140k, and r_aux to "
            "{:.2f}, {:.2f} and {:.2f}".format(*base["rc", 1][7:], *aux["rc", 1][7:])) in flat
    a1, q1 = aux["none", 1], q["none", 1]
    assert int(a1[2:].argmin()) + 2 == 5 and int(q1[1:].argmax()) + 1 == 5
    assert (f"r_aux {a1[3]:.2f} over 60k-80k, then {a1[4]:.2f} and {a1[5]:.2f} (100k-120k), "
            f"{a1[6]:.2f}, and {max(a1[7:]):.2f} to {min(a1[7:]):.2f} per 20k window from 140k"
            ) in flat
    excess, at = critics["none", 1].largest_excess()
    assert (f"mean Q rose from {q1[3]:.1f} (60k-80k) to {q1[5]:.1f} (100k-120k), "
            "{:.1f} at chunk {}".format(*critics["none", 1].peak())
            + f" ({excess:.1f} above its bound at chunk {at}), and fell back to {q1[-1]:.1f}"
            ) in flat
    a0 = aux["none", 0]
    assert (f"SAC held {max(a0[3:7]):.2f} to {min(a0[3:7]):.2f} per 20k window from 60k to "
            f"140k and {max(a0[7:]):.2f} to {min(a0[7:]):.2f} after, its mean Q at most "
            "{:.1f} (chunk {})".format(*critics["none", 0].peak())) in flat
    w = _by_run_of(paths, 1000, "w")
    assert (f"RC-SAC (w 0-{w['rc', 0][149]:.2f} -> {w['rc', 1][-1]:.2f}-{w['rc', 0][-1]:.2f})"
            ) in flat and w["rc", 1][149] == 0
    one = " ".join(_text(os.path.join(RESULTS, "cpu-2026-12-24-PickCubeMO-v1-200k-1seed",
                                      "README.md")).split())
    assert f"seed 0 of `../{PICKCUBE_SAC}/`" in one and "switched later (151k)" in one
    assert (f"PickCubeMO-v1's second seed by {e1:.0f} (its two-seed folder)"
            in " ".join(_text(FINDINGS).split()))


def test_the_pickcube_td3_three_seed_runs_are_the_metrics():
    """The PickCubeMO-v1 TD3 three-seed README (a program per seed) and the
    findings: successes, the seed pairs, seed 1's lost action-term cut and
    rising critic, seed 2's kept cut, the switches and the curriculum
    critics."""
    folder = os.path.join(RESULTS, PICKCUBE_TD3)
    readme, findings = _text(os.path.join(folder, "README.md")), _text(FINDINGS)
    seeds = (0, 1, 2)
    paths = _seed_parts(folder, seeds)

    def merged(window, key):
        return _by_run_of(paths, window, key)

    won = _successes(paths)
    assert ("TD3 succeeded in {} (seed 0), {} (seed 1) and {} (seed 2), RC-TD3 in {}, {} and {}"
            .format(*(won["none", s] for s in seeds), *(won["rc", s] for s in seeds))
            ) in " ".join(readme.split())
    last = {k: _last(merged(50_000, k))
            for k in ("r_w_target", "r_base", "r_aux")}

    def pair(key, s):
        return f"{last[key]['rc', s]} / {last[key]['none', s]}"

    flat = " ".join(readme.split())
    score = {run: float(v) for run, v in last["r_w_target"].items()}
    assert all(score["rc", s] < score["none", s] for s in seeds)
    assert f"(RC-TD3 / TD3: {_pairs(last['r_w_target'])})" in flat
    assert f"larger actions in all three (r_aux {_pairs(last['r_aux'])})" in flat
    above = [s for s in seeds if float(last["r_base"]["rc", s]) > float(last["r_base"]["none", s])]
    assert above == [0, 1]
    assert (f"r_base above TD3's in two ({pair('r_base', 0)} and {pair('r_base', 1)}; seed 2 "
            f"{pair('r_base', 2)})") in flat
    assert max(score, key=score.get) == ("none", 2)
    assert f"best run here (r_w_target {last['r_w_target']['none', 2]} over the last 50k)" in flat
    per10k = {k: merged(10_000, k) for k in ("r_aux", "r_w_target", "r_base", "critic_loss",
                                             "q_mean")}

    def down(values, digits):  # a range of negatives as the README writes it: nearest 0 first
        return f"{max(values):.{digits}f} to {min(values):.{digits}f}"

    aux, score1 = per10k["r_aux"]["none", 1], per10k["r_w_target"]["none", 1]
    assert (f"r_aux {down(aux[1:10], 2)} per 10k window from 10k to 100k, then "
            f"{down(aux[10:], 2)} (r_w_target {down(score1[1:10], 3)}, then "
            f"{down(score1[10:], 3)}, the last over 190k-200k)") in flat
    assert score1[-1] == score1[10:].min()
    loss, q = per10k["critic_loss"]["none", 1], per10k["q_mean"]["none", 1]
    assert (f"critic loss rose from {loss[1]:.3f} (10k-20k) to {loss[-1]:.3f} (190k-200k), and "
            f"its mean Q from {q[10]:.1f} (100k-110k) to {q[-1]:.1f} (190k-200k)") in flat
    critics = _seed_critics(folder, seeds)
    peak, chunk = critics["none", 1].peak()
    excess, _ = critics["none", 1].largest_excess()
    assert chunk == 200 and f"{peak:.1f} at chunk 200, {-excess:.1f} below" in flat
    assert "Seed 0's TD3 peaked at {:.1f} (chunk {})".format(*critics["none", 0].peak()) in flat
    # Seed 2's TD3 kept its cut to 170k, and its critic stayed low.
    aux2, loss2, q2 = (per10k[k]["none", 2] for k in ("r_aux", "critic_loss", "q_mean"))
    assert (f"r_aux {down(aux2[1:17], 2)} per 10k window from 10k to 170k, then "
            f"{aux2[17]:.2f}, {aux2[18]:.2f} and {aux2[19]:.2f} (190k-200k)") in flat
    assert min(aux2[17:]) < min(aux2[1:17])
    assert (f"critic loss {_span(loss2[1:17], 3)} to 170k, then up to {loss2[-1]:.3f} "
            f"(190k-200k)") in flat
    assert loss2[-1] == loss2[17:].max()
    assert int(q2[1:].argmin()) + 1 == 16
    assert (f"mean Q fell to {q2[16]:.1f} (160k-170k) and was {q2[-1]:.1f} over 190k-200k, "
            "after a peak of {:.1f} at chunk {}".format(*critics["none", 2].peak())) in flat
    assert {k: _switches(path)[k] for k, path in enumerate(paths)} == \
        {0: 105_000, 1: 105_000, 2: 103_000}
    streaks = _seed_streaks(folder, seeds)
    assert streaks == [(10, 96_000, 105_000), (10, 96_000, 105_000), (10, 94_000, 103_000)]
    base = per10k["r_base"]
    best = {s: (base["rc", s].max(), int(base["rc", s].argmax())) for s in seeds}
    (top1, at1), (top0, at0), (top2, at2) = best[1], best[0], best[2]
    assert (f"best 10k window {top1:.3f} over {at1 * 10}k-{at1 * 10 + 10}k, against "
            f"{top0:.3f} over {at0 * 10}k-{at0 * 10 + 10}k for seed 0") in flat
    assert f"Seed 2's best window was {top2:.3f} ({at2 * 10}k-{at2 * 10 + 10}k)" in flat
    assert f"fell to {_span(base['rc', 1][-2:], 3)} over 180k-200k" in flat
    rc_loss = per10k["critic_loss"]["rc", 1]
    assert (f"critic loss rose from {rc_loss[14]:.3f} (140k-150k) to "
            f"{_span(rc_loss[-2:], 3)}") in flat
    rc = [critics["rc", s] for s in seeds]
    assert f"at least {min(-c.largest_excess()[0] for c in rc):.1f} under their bound" in flat
    assert ("(peak mean Q {:.1f} at chunk {}, {:.1f} at chunk {} and {:.1f} at chunk {}, around "
            "the switch)".format(*rc[0].peak(), *rc[1].peak(), *rc[2].peak())) in flat
    w_end = [float(row["w"]) for path in paths for row, _ in windows(path, 50_000).values()
             if row["curriculum"] == "rc"]
    assert f"w was {min(w_end):.3f}-{max(w_end):.3f} of the 0.25 target" in flat
    flat_findings = " ".join(findings.split())
    assert (f"(r_aux {down(aux[1:10], 2)} per 10k window to 100k, "
            f"{aux[-1]:.2f} over 190k-200k), as its mean Q rose from {q[10]:.1f} to {peak:.1f} "
            f"at 200k, {-excess:.1f} under its bound") in flat_findings
    assert (f"seed 2 kept it to 170k (r_aux {down(aux2[1:17], 2)} per 10k window, "
            f"{aux2[-1]:.2f} over 190k-200k)") in flat_findings


WALKER_TD3 = "cpu-2026-12-25-walker-walk-td3-500k-3seed"
WALKER_SAC = "cpu-2026-12-25-walker-walk-500k-3seed"


def _walker_seeds(name: str, seeds):
    """A walker-walk folder of seed parts: its README (one line, no bold), the
    parts' metrics, their 50k-window means of the three rewards and the last
    of these as the READMEs print them."""
    folder = os.path.join(RESULTS, name)
    flat = _flat_readme(folder)
    paths = _seed_parts(folder, seeds)
    per50k = {k: _by_run_of(paths, 50_000, k) for k in ("r_w_target", "r_base", "r_aux")}
    last = {k: _last(means) for k, means in per50k.items()}
    return flat, paths, per50k, last


def _w_reached(paths, seeds, w: float = 0.5) -> list[int]:
    """Per seed: the end of the first 1000-step chunk where the curriculum
    run's w was at least ``w``."""
    means = _by_run_of(paths, 1000, "w")
    return [1000 * (int(np.argmax(means["rc", s] >= w)) + 1) for s in seeds]


def test_the_walker_walk_td3_seed_runs_are_the_metrics():
    """The walker-walk TD3 README (a program per seed): the seed pairs, the
    baselines that never walked, and the curriculum's switches and annealing."""
    seeds = (0, 1, 2)
    flat, paths, per50k, last = _walker_seeds(WALKER_TD3, seeds)
    score = {run: float(v) for run, v in last["r_w_target"].items()}
    assert all(score["rc", s] > score["none", s] for s in seeds)
    assert f"in all three seed pairs (RC-TD3 / TD3: {_pairs(last['r_w_target'])})" in flat
    kept = "{}, {} and {}".format(*(last["r_base"]["rc", s] for s in seeds))
    assert f"(r_base {kept} over the last 50k)" in flat

    # The baselines: low r_base in every window and chunk, a still policy after 50k.
    base = np.concatenate([per50k["r_base"]["none", s] for s in seeds])
    aux = np.concatenate([per50k["r_aux"]["none", s][1:] for s in seeds])
    chunks = _by_run_of(paths, 1000, "r_base")
    best = [f"{chunks['none', s].max():.3f} (seed {s})" for s in seeds]
    assert (f"r_base {_span(base, 3)} in every 50k window of the three seeds, the best "
            "1000-step chunk {}, {} and {}, with r_aux {} from 50k on".format(
                *best, _span(aux, 2))) in flat
    assert max(chunks["none", s].max() for s in seeds) < 0.2
    # The curriculum: where each run switched, on what, and when w reached 0.5.
    assert {k: _switches(path)[k] for k, path in enumerate(paths)} == \
        {0: 250_000, 1: 156_000, 2: 259_000}
    (replayed,) = switch.replay(os.path.join(RESULTS, WALKER_TD3, "seed1"))
    assert replayed.longest_streak() == (10, 147_000, 156_000)
    assert "at 156,000 on a streak of 10 chunks (147k-156k;" in flat
    rc0, rc1, rc2 = (per50k["r_base"]["rc", s] for s in seeds)
    assert (f"phase 0's r_base {rc1[2]:.3f} over 100k-150k, against seed 0's switch at "
            f"250,000 and seed 2's at 259,000 with r_base {rc0[4]:.3f} and {rc2[4]:.3f} over "
            "200k-250k") in flat
    assert ("(" + ", ".join(f"{v:.3f}" for v in rc1[4:-1]) + f" and {rc1[-1]:.3f} per 50k "
            "window from 200k)") in flat
    assert np.all(np.diff(rc1[4:]) > 0)
    reached = _w_reached(paths, seeds)
    assert "w reached 0.5 at {1:,} (seed 0: {0:,}; seed 2: {2:,})".format(*reached) in flat
    rising = [", ".join(f"{v:.3f}" for v in per50k["r_w_target"]["rc", s][-3:]) for s in seeds]
    assert all(np.all(np.diff(per50k["r_w_target"]["rc", s][-3:]) > 0) for s in seeds)
    assert "(r_w_target {} and {} and {} over the last three 50k windows)".format(*rising) in flat
    assert all(500_000 - reached[s] < 50_000 for s in (0, 2))
    assert "Seeds 0 and 2 had spent under 50k steps at w = 0.5" in flat
    findings = " ".join(_text(FINDINGS).split())
    assert f"TD3, three seeds, r_base {_span(base, 3)} in every 50k window;" in findings
    assert (f"(156k, r_base {rc1[2]:.3f} over 100k-150k) than seeds 0 and 2 (250k and 259k, "
            f"{rc0[4]:.3f} and {rc2[4]:.3f}) and ends below them") in findings
    assert score["rc", 1] < min(score["rc", 0], score["rc", 2])


def test_the_walker_walk_sac_seed_runs_are_the_metrics():
    """The walker-walk SAC README (a program per seed): the seed pairs, the
    curriculum's walk kept through the annealing, and the baselines: two
    still to 500k, one walking from about 440k."""
    seeds = (0, 1, 2)
    flat, paths, per50k, last = _walker_seeds(WALKER_SAC, seeds)
    score = {run: float(v) for run, v in last["r_w_target"].items()}
    assert all(score["rc", s] > score["none", s] for s in seeds)
    assert f"in all three seed pairs (RC-SAC / SAC: {_pairs(last['r_w_target'])})" in flat
    # The curriculum: phase 0 walked, switched, and kept the gait while w rose.
    rc = {s: per50k["r_base"]["rc", s] for s in seeds}
    assert "(r_base {:.3f}, {:.3f} and {:.3f} over 150k-200k)".format(*(rc[s][3] for s in seeds)) \
        in flat
    assert {k: _switches(path)[k] for k, path in enumerate(paths)} == \
        {0: 217_000, 1: 234_000, 2: 219_000}
    (replayed,) = switch.replay(os.path.join(RESULTS, WALKER_SAC, "seed1"))
    assert replayed.longest_streak() == (10, 225_000, 234_000)
    assert ("the switch fired at 217,000, 234,000 and 219,000 (seed 1: a streak of 10 chunks, "
            "225k-234k;") in flat
    assert "w reached 0.5 at {:,}, {:,} and {:,}".format(*_w_reached(paths, seeds)) in flat
    held = np.concatenate([rc[s][4:] for s in seeds])
    assert f"(r_base {_span(held, 3)} in every 50k window from 200k)" in flat
    assert "to {}, {} and {} over the last 50k".format(*(last["r_aux"]["rc", s] for s in seeds)) \
        in flat
    rising = [", ".join(f"{v:.3f}" for v in per50k["r_w_target"]["rc", s][-3:]) for s in seeds]
    assert all(np.all(np.diff(per50k["r_w_target"]["rc", s][-3:]) > 0) for s in seeds)
    assert "({} and {} and {} over the last three 50k windows)".format(*rising) in flat
    # The baselines: seeds 0 and 2 still throughout, seed 1 still to 400k and walking from 440k.
    base, aux = per50k["r_base"], per50k["r_aux"]
    still = np.concatenate([base["none", s] for s in (0, 2)])
    chunks = _by_run_of(paths, 1000, "r_base")
    assert (f"(r_base {_span(still, 3)} in every 50k window, the best 1000-step chunk "
            f"{chunks['none', 0].max():.3f} (seed 0) and {chunks['none', 2].max():.3f} (seed 2), "
            f"r_aux {_span(np.concatenate([aux['none', s][1:] for s in (0, 2)]), 3)} "
            "from 50k on)") in flat
    assert max(chunks["none", s].max() for s in (0, 2)) < 0.2
    assert (f"(r_base {_span(base['none', 1][:8], 3)} per 50k window, r_aux "
            f"{_span(aux['none', 1][1:8], 3)} from 50k on)") in flat
    walk = _by_run_of(paths, 10_000, "r_base")["none", 1]
    assert walk[:44].max() < 0.15 and np.all(np.diff(walk[44:]) > 0)
    assert (f"r_base {walk[44]:.2f} over 440k-450k, then "
            + ", ".join(f"{v:.2f}" for v in walk[45:49]) + f" and {walk[49]:.2f} per 10k window "
            "to 500k") in flat
    best = chunks["none", 1].max()
    assert (f"its best 1000-step chunk {best:.3f}, with r_aux down to {last['r_aux']['none', 1]} "
            "over the last 50k") in flat
    assert f"Its r_w_target, {last['r_w_target']['none', 1]} over the last 50k" in flat
    assert per50k["r_w_target"]["none", 1][-1] == per50k["r_w_target"]["none", 1].max()
    findings = " ".join(_text(FINDINGS).split())
    rc_score = [per50k["r_w_target"]["rc", s][-1] for s in seeds]
    assert (f"SAC, two of three seeds), but for SAC seed 1, which began to walk at about 440k "
            f"(r_base {walk[49]:.2f} over 490k-500k)") in findings
    assert (f"a little below the paper ({np.mean(rc_score):.3f} ± "
            f"{np.std(rc_score, ddof=1):.3f} against 0.84 ± 0.02)") in findings


# The program behind each ManiSkill3 row of the project README's table: three seeds where run.
MANISKILL_CELLS = {
    ("PullCubeToolMO-v1", "SAC"): "cpu-2026-12-24-PullCubeToolMO-v1-200k-3seed",
    ("PullCubeToolMO-v1", "TD3"): "cpu-2026-12-24-PullCubeToolMO-v1-td3-200k-3seed",
    ("PullCubeMO-v1", "SAC"): "cpu-2026-12-24-PullCubeMO-v1-200k-3seed",
    ("PullCubeMO-v1", "TD3"): "cpu-2026-12-24-PullCubeMO-v1-td3-200k-3seed",
    ("PickCubeMO-v1", "SAC"): "cpu-2026-12-25-PickCubeMO-v1-200k-2seed",
    ("PickCubeMO-v1", "TD3"): "cpu-2026-12-25-PickCubeMO-v1-td3-200k-3seed",
    ("LiftPegUprightMO-v1", "SAC"): "cpu-2026-12-24-LiftPegUprightMO-v1-200k-1seed",
    ("LiftPegUprightMO-v1", "TD3"): "cpu-2026-12-24-LiftPegUprightMO-v1-td3-200k-3seed",
}


def _cell_metrics(task: str, algo: str) -> list[str]:
    """The metrics of a cell's program, or of each of its seed parts."""
    return [metrics for *_, metrics in _programs(MANISKILL_CELLS[task, algo])]


def _cell_last_window(task: str, algo: str, key: str) -> dict:
    """``_last_window`` over every program of the cell (its seeds apart)."""
    return _last(_by_run_of(_cell_metrics(task, algo), 50_000, key))


def test_the_maniskill_table_is_the_metrics():
    """The findings' ManiSkill3 table and its lead: every curriculum run
    below its baseline's r_w_target in each seed pair, with w at most 0.12 at
    200k; the switches; and the rows' seed counts are the programs'."""
    findings, readme = _text(FINDINGS), _text(os.path.join(REPO, "README.md"))
    final_w, switches = [], {}
    for task, algo in MANISKILL_CELLS:
        paths = _cell_metrics(task, algo)
        score = _cell_last_window(task, algo, "r_w_target")
        seeds = sorted({s for _, s in score})
        assert all(float(score["rc", s]) < float(score["none", s]) for s in seeds), (task, algo)
        final_w += [float(row["w"]) for path in paths for row, _ in windows(path, 50_000).values()
                    if row["curriculum"] == "rc"]
        switch_at = {s: t for path in paths for s, t in _switches(path).items()}
        switches[task, algo] = ", ".join(f"{switch_at[s] // 1000}k" if switch_at[s] >= 0
                                         else "never" for s in sorted(switch_at))
        assert f"| {task} (0.25) | {algo} | 200k, {len(seeds)}, CPU |" in readme
    assert max(final_w) == pytest.approx(0.12, abs=0.005)
    assert "(w at most 0.12 of the target 0.25)" in findings
    assert "with w at most 0.12 of the 0.25 target" in readme
    for task in MANISKILL:
        if task == "LiftPegUprightMO-v1":  # its row says "never" for both
            assert {switches[task, a] for a in ("SAC", "TD3")} <= {"never", "never, never, never"}
            continue
        assert f" | RC-SAC {switches[task, 'SAC']}; RC-TD3 {switches[task, 'TD3']} |" in findings
    success = [float(v) for a in ("SAC", "TD3")
               for v in _cell_last_window("PickCubeMO-v1", a, "success_rate").values()]
    assert f"no run (success at most {max(success):.3f})" in findings
    base = {a: _cell_last_window("PickCubeMO-v1", a, "r_base") for a in ("SAC", "TD3")}
    assert max(base["TD3"].items(), key=lambda kv: float(kv[1])) == (("rc", 0), "0.260")
    assert max(float(v) for v in base["SAC"].values()) < 0.260
    assert (f"(0.260 over the last 50k; seeds 1 and 2 {base['TD3']['rc', 1]} and "
            f"{base['TD3']['rc', 2]}; SAC {base['SAC']['none', 0]} and {base['SAC']['none', 1]}, "
            f"RC-SAC {base['SAC']['rc', 0]} and {base['SAC']['rc', 1]}, TD3 "
            f"{base['TD3']['none', 0]}, {base['TD3']['none', 1]} and {base['TD3']['none', 2]})"
            ) in findings
    one = {a: _last_window(os.path.join(RESULTS, f"cpu-2026-12-24-PullCubeMO-v1{x}-200k-1seed",
                                        "metrics.csv"), "success_rate")
           for a, x in (("SAC", ""), ("TD3", "-td3"))}
    assert ("success {:.1f} % for RC-SAC, {:.1f} % for TD3 and {:.1f} % for RC-TD3".format(
        *(100 * float(one[a][m, 0]) for a, m in (("SAC", "rc"), ("TD3", "none"), ("TD3", "rc"))))
        ) in findings


def _task_metrics(folder: str, task: str) -> str:
    return os.path.join(RESULTS, folder, task, "metrics.csv.gz")


def test_the_readme_summary_of_the_findings_is_the_metrics():
    """The project README's short list of what the results show: RC-SAC above
    SAC in all 9 seed pairs of the paper's three strongest tasks and RC-TD3
    above TD3 on finger-spin; the curriculum ahead where its phase 0 learned
    first; and RC-SAC never switching on pendulum-swingup, finger-turn and
    fish-swim, nor RC-TD3 on finger-turn."""
    readme = _text(os.path.join(REPO, "README.md"))
    for algo, tasks in (("sac", ("finger-spin", "cheetah-run", "walker-run")),
                        ("td3", ("finger-spin",))):
        for task in tasks:
            score = _last_window(_task_metrics(f"h100-2026-12-22-dmc-{algo}-500k-3seed", task),
                                 "r_w_target")
            assert all(float(score["rc", s]) > float(score["none", s]) for s in range(3)), task
    assert "RC-SAC beats SAC in each of the 9 seed pairs; RC-TD3 beats TD3 on finger-spin" \
        in readme
    for folder, task in (("h200-2026-12-24-reacher-sac-500k-3seed", "reacher-hard"),
                         ("h200-2026-12-24-reacher-td3-500k-3seed", "reacher-hard"),
                         ("h200-2026-12-24-ball_in_cup-fish-upright-sac-500k-3seed",
                          "fish-upright")):
        score = _last_window(_task_metrics(folder, task), "r_w_target")
        rc, base = (np.mean([float(score[m, s]) for s in range(3)]) for m in ("rc", "none"))
        assert rc > base, folder
    assert ("(reacher-hard with SAC and TD3, fish-upright with SAC), the curriculum scores "
            "higher") in readme
    for folder, task in (("h200-2026-12-23-pendulum-swingup-sac-500k-3seed", "pendulum-swingup"),
                         ("h100-2026-12-23-finger-turn-sac-500k-3seed", "finger-turn-easy"),
                         ("h100-2026-12-23-finger-turn-sac-500k-3seed", "finger-turn-hard"),
                         ("h200-2026-12-24-fish-swim-sac-500k-3seed", "fish-swim")):
        assert set(_switches(_task_metrics(folder, task)).values()) == {-1}, task
    assert "(never for RC-SAC on pendulum-swingup, finger-turn and fish-swim," in readme
    for folder, task in (("h200-2026-12-24-finger-turn-td3-500k-3seed", "finger-turn-easy"),
                         ("h200-2026-12-24-finger-turn-td3-500k-3seed", "finger-turn-hard"),
                         (PENDULUM_FISH_TD3, "pendulum-swingup"), (PENDULUM_FISH_TD3, "fish-swim")):
        assert set(_switches(_task_metrics(folder, task)).values()) == {-1}, task
    assert "nor for RC-TD3 on finger-turn, pendulum-swingup and fish-swim)" in readme


def test_the_pullcube_sac_tau_probe_is_its_metrics():
    """The PullCubeMO-v1 SAC probe: its tau 0.99 run, trained beside a tau
    0.995 run, equals the committed SAC baseline (trained beside RC-SAC) in
    every logged column of its 160 chunks, and the onsets and windows its
    README and the findings give are its metrics."""
    folder = "cpu-2026-12-24-PullCubeMO-v1-200k-1seed"
    path, at = _tau_probe("pullcube_sac_tau_cpu", folder, "none", 160,
                          {"r_base", "r_aux", "q_mean", "critic_loss"})
    assert len(at["0.995"]) == 160

    onset = {tau: next(int(r["chunk"]) for r in rows
                       if int(r["chunk"]) > 60 and float(r["r_aux"]) < -1.2)
             for tau, rows in at.items()}
    assert onset == {"0.99": 125, "0.995": 157}
    readme = _text(os.path.join(RESULTS, folder, "README.md"))
    assert "was chunk 125 at tau 0.99 and chunk 157 at 0.995" in readme
    assert "but at 157k where at 0.99 it did at 125k" in _text(FINDINGS)

    def per_10k(tau, key):
        return [f"{m:.3f}" for m in _means(path, 10_000, key, tau=tau)]

    fast, slow = per_10k("0.99", "r_w_target"), per_10k("0.995", "r_w_target")
    held = sorted(fast[6:11], key=float)
    assert f"r_w_target was {held[-1]} to {held[0]} per 10k window over 60k-110k" in readme
    assert "then {}, {}, {}, {} and {} from 110k".format(*fast[11:]) in readme
    held = sorted(slow[6:15], key=float)
    assert f"r_w_target was {held[-1]} to {held[0]} per 10k window over 60k-150k" in readme
    assert f"over 150k-160k, r_w_target was {slow[15]}, r_aux {per_10k('0.995', 'r_aux')[15]}" \
        in readme
    loss = per_10k("0.99", "critic_loss")
    assert "critic loss went {} (100k-110k), {}, {}, {}, {}, {}".format(*loss[10:]) in readme
