"""bench/mission.py's situation-by-situation comparison of two runs, against counts worked out by hand."""

from __future__ import annotations

import math

import pytest

from bench.mission import main, paired_outcome, sign_test


def test_sign_test_against_the_binomial_by_hand():
    assert sign_test(0, 0) == 1.0
    assert sign_test(2, 0) == pytest.approx(0.5)              # 2 * (1/4)
    assert sign_test(0, 5) == pytest.approx(2 / 32)           # 2 * (1/32)
    assert sign_test(6, 2) == sign_test(2, 6) == pytest.approx(2 * (1 + 8 + 28) / 256)
    assert sign_test(3, 3) == 1.0                              # an even split is capped at 1
    # a slow reference: the two tails summed outcome by outcome
    n = 9
    probs = [math.comb(n, i) / 2 ** n for i in range(n + 1)]
    assert sign_test(7, 2) == pytest.approx(sum(p for i, p in enumerate(probs) if i <= 2 or i >= 7))


def _row(name, found, clean=None, calls=1):
    return {"situation": name, "ranked": {"feasible": found, "planner_calls": calls,
                                          **({} if clean is None else {"replay_clean": clean})}}


def test_paired_outcome_counts_only_the_shared_situations():
    a = [_row("s1", True), _row("s2", True), _row("s3", False), _row("s4", False), _row("only_in_a", True),
         {"situation": "s5", "skipped": "no candidates"}]
    b = [_row("s1", True), _row("s2", False), _row("s3", True), _row("s4", False), _row("s5", True)]
    o = paired_outcome(a, b, lambda r: r["ranked"]["feasible"])
    assert (o.only_a, o.only_b, o.both, o.neither) == (["s2"], ["s3"], 1, 1)
    assert o.p_value == 1.0


def test_runs_with_no_shared_situation_are_refused():
    with pytest.raises(ValueError, match="share no situation"):
        paired_outcome([_row("x", True)], [_row("y", True)], lambda r: r["ranked"]["feasible"])


def test_versus_needs_report_from(capsys):
    with pytest.raises(SystemExit):
        main(["--versus", "b.json"])
    assert "--versus compares earlier runs: give run A with --report-from" in capsys.readouterr().err


def test_versus_report_end_to_end(tmp_path, capsys):
    import json

    def run(name, rows):
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"args": {"k": 20, "model": f"{name}.onnx"}, "rows": rows}))
        return str(path)

    def full(n, found, clean, calls):
        return {"situation": n, "solvable": found, "m": 10,
                "ranked": {"feasible": found, "planner_calls": calls, "replay_clean": clean, "to_decision_s": 1.0,
                           "latency_s": 1.0, "ranking_s": 0.1, "planning_s": 0.5, "timing_s": 0.4},
                "random": {"feasible": found, "planner_calls": 2 * calls, "to_decision_s": 2.0}}

    skipped = {"situation": "s4", "skipped": "no candidates"}
    a = run("a", [full("s1", True, True, 1), full("s2", True, True, 2), full("s3", False, False, 20), skipped])
    b = run("b", [full("s1", True, True, 3), full("s2", False, False, 20), full("s3", False, False, 20),
                  full("s4", True, True, 1)])
    assert main(["--report-from", a, "--versus", b]) == 0
    out = capsys.readouterr().out
    assert "A = a.onnx against B = b.onnx, on the 3 situations both ran" in out
    assert "found a feasible pair: A 2, B 1; only A 1, only B 0 (sign test p = 1.00)" in out
    assert "only A: s2" in out
    assert "median A 1 vs B 3; fewer calls: A 1, B 0, tied 0" in out
    c = run("c", [dict(full("s1", True, True, 1))])
    doc = json.loads(open(c).read())
    doc["args"]["k"] = 40
    open(c, "w").write(json.dumps(doc))
    with pytest.raises(SystemExit):
        main(["--report-from", a, "--versus", c])
    assert "run B used k = 40, run A k = 20" in capsys.readouterr().err
