"""experiments.bench.records: results are kept as they come, and tabled."""

import json

from experiments.bench import records


def test_record_rewrites_the_file_after_each_result(tmp_path, capsys):
    out, results = str(tmp_path / "r.json"), []
    records.record(results, {"a": 1}, out)
    assert json.load(open(out)) == [{"a": 1}]
    records.record(results, {"a": 2}, out)
    assert json.load(open(out)) == [{"a": 1}, {"a": 2}]
    assert capsys.readouterr().out.splitlines() == ['{"a": 1}', '{"a": 2}']


def test_table_aligns_formats_and_marks_missing_values():
    rows = [{"env": "walker-run", "n": 1, "rate": 92.24}, {"env": "cheetah-run", "n": 64}]
    text = records.table(rows, [("env", -12, "env", ""), ("N", 3, "n", "d"),
                                ("rate", 7, "rate", ".1f"), ("2n", 4, lambda r: 2 * r["n"], "d")])
    assert text.splitlines() == [
        "env            N    rate   2n",
        "walker-run     1    92.2    2",
        "cheetah-run   64       -  128",
    ]
