"""bench/mission.py's replay of mixed search orders, against searches worked out by hand."""

from __future__ import annotations

import pytest

from bench.mission import mixed_search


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
