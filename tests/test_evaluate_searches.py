"""Recorded searches replayed and compared (``cograsp.learning.evaluate.searches``): mixed search orders and k curves
against searches worked out by hand; the situation-by-situation comparison of two runs against counts by hand."""

from __future__ import annotations

import json
import math

import pytest

from cograsp.learning.evaluate.searches import (
    k_curve,
    load_runs,
    mixed_search,
    paired_outcome,
    sign_test,
    versus_report,
)


def _t(i, j, verdict, s=1.0):
    return {"rank": 0, "pair": [i, j], "verdict": verdict, "s": s}


ROW = {"situation": "hand-made",
       "ranked": {"tried": [_t(1, 2, "start", 0.0), _t(0, 1, "no_corridor", 0.01), _t(0, 2, "bases_blocked", 0.2),
                            _t(0, 3, "feasible", 1.0)]},
       "random": {"tried": [_t(2, 0, "bases_blocked", 0.2), _t(1, 3, "no_region_chain", 0.5),
                            _t(2, 3, "feasible", 2.0)]}}


def test_the_pure_orders_replay_their_own_searches():
    # ranked: the start rejection is passed over and the prefilter's proof is not a search
    assert mixed_search(ROW, "R", 20) == (True, 1, pytest.approx(1.21))
    assert mixed_search(ROW, "Q", 20) == (True, 2, pytest.approx(2.7))


def test_an_alternating_order_skips_a_pair_the_other_order_already_tried():
    # R (0,1) proof; Q (2,0) searched; R would take (0,2) = (2,0) again, so takes (0,3): feasible
    assert mixed_search(ROW, "RQ", 20) == (True, 1, pytest.approx(1.21))
    # Q first: (2,0) searched, then R (0,1) proof, Q (1,3) searched, R (0,3) feasible
    assert mixed_search(ROW, "QR", 20) == (True, 2, pytest.approx(1.71))


def test_k_bounds_the_searched_pairs_and_an_order_can_run_out():
    assert mixed_search(ROW, "R", 1) == (False, 1, pytest.approx(0.21))
    dry = {"situation": "dry", "ranked": {"tried": [_t(0, 1, "nlp_infeasible")]},
           "random": {"tried": [_t(0, 2, "no_corridor")]}}
    assert mixed_search(dry, "RQ", 20) == (False, 1, pytest.approx(2.0))


def test_bad_patterns_and_rows_without_verdicts_are_refused():
    with pytest.raises(ValueError, match=r"mix pattern 'RX': use the letters R \(ranked\) and Q \(random\)"):
        mixed_search(ROW, "RX", 20)
    with pytest.raises(ValueError, match="no verdicts recorded"):
        mixed_search({"situation": "old", "ranked": {}, "random": {}}, "R", 20)


def _run_row(name, k, ranked, random=None, clean=None, latency=None):
    """A row of a run at ``k``: the ranked order's verdicts (and the random order's, unless it was not run)."""
    row = {"situation": name, "k": k,
           "ranked": {"tried": ranked, "feasible": any(t["verdict"] == "feasible" for t in ranked)}}
    if clean is not None:
        row["ranked"]["replay_clean"] = clean
    if latency is not None:
        row["ranked"]["latency_s"] = latency
    if random is not None:
        row["random"] = {"tried": random, "feasible": any(t["verdict"] == "feasible" for t in random)}
    return row


def test_the_k_curve_cuts_each_search_and_uses_the_longest_recorded_one():
    miss = [_t(0, 1, "bases_blocked"), _t(0, 2, "no_corridor"), _t(0, 3, "no_region_chain")]
    rows = [
        # found at the second searched pair (the prefilter's proof does not count), replayed clean
        _run_row("a", 3, [_t(1, 2, "bases_blocked"), _t(1, 3, "no_corridor"), _t(1, 4, "feasible")],
                 random=miss, clean=True, latency=2.0),
        # not found within 2 by a run at k = 2; a ranked-only run at k = 4 finds it at its fourth searched pair
        _run_row("b", 2, miss[:1] + miss[2:], random=miss),
        _run_row("b", 4, miss + [_t(5, 6, "nlp_infeasible"), _t(5, 7, "feasible")], clean=False, latency=9.0),
        # found by the random order only
        _run_row("c", 2, miss[:1], random=[_t(2, 3, "feasible")]),
    ]
    ranked = k_curve(rows, [1, 2, 3, 4, 5])
    # "c" searched one pair of its k = 2 and ran out of pairs: a miss at any k, never "short"
    assert [(p.k, p.found, p.clean, p.short) for p in ranked] == [(1, 0, 0, 0), (2, 1, 1, 0), (3, 1, 1, 0),
                                                                   (4, 2, 1, 0), (5, 2, 1, 0)]
    assert ranked[3].latencies == [2.0, 9.0]
    # random: "b" searched both pairs its k = 2 allowed, so beyond k = 2 it is unknown; "a" ran out at 2 of 3
    rand = k_curve(rows, [1, 2, 3], "random")
    assert [(p.k, p.found, p.short) for p in rand] == [(1, 1, 0), (2, 1, 0), (3, 1, 1)]
    # a ranked search cut by k = 2: short from k = 3
    cut = k_curve([_run_row("d", 2, miss[:1] + miss[2:])], [2, 3])
    assert [(p.found, p.short) for p in cut] == [(0, 0), (0, 1)]


def test_a_ranked_only_row_is_refused_for_a_pattern_that_needs_the_random_order():
    row = _run_row("ranked only", 4, [_t(0, 1, "feasible")])
    assert mixed_search(row, "R", 4) == (True, 0, pytest.approx(1.0))
    with pytest.raises(ValueError, match="ran the other order alone"):
        mixed_search(row, "RQ", 4)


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


def test_versus_report_end_to_end(tmp_path, capsys):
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
    rows_a, _, model_a = load_runs([a])
    rows_b, _, model_b = load_runs([b])
    versus_report(rows_a, rows_b, model_a, model_b)
    out = capsys.readouterr().out
    assert "A = a.onnx against B = b.onnx, on the 3 situations both ran" in out
    assert "found a feasible pair: A 2, B 1; only A 1, only B 0 (sign test p = 1.00)" in out
    assert "only A: s2" in out
    assert "median A 1 vs B 3; fewer calls: A 1, B 0, tied 0" in out
    c = run("c", [dict(full("s1", True, True, 1))])
    doc = json.loads(open(c).read())
    doc["args"]["k"] = 40
    open(c, "w").write(json.dumps(doc))
    with pytest.raises(ValueError, match="run B used k = 40, run A k = 20: compare runs with the same k"):
        versus_report(rows_a, load_runs([c])[0], model_a, "c.onnx")
