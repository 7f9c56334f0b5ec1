"""``cograsp rank TASK.yaml --model models/NAME.onnx``: the CE model's top-k grasp pairs, printed and drawn."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rank",
        help="rank the grasp pairs of a task with an exported CE model (onnxruntime, no torch)",
        description="Samples the task's grasp candidates (App. A), scores every unordered pair with the CE model"
        " (max(A_ij, A_ji), A = E_center E_context^T) and prints the k best with P(feasible) = sigmoid(A / tau)."
        " The list holds at most --per-grasp-pair pairs on the same two grasp points before every other two had theirs"
        " (default 1; 0: the plain score order). --mission lists them as the mission searches them (the start checks"
        " first, then the mission config's rule). --robots N ranks N-robot tuples (Sec. III-D) instead. --out draws"
        " the top pairs.",
    )
    p.add_argument("task", help="TASK.yaml")
    p.add_argument("--model", required=True, help="models/NAME.onnx")
    p.add_argument("-k", "--top", type=int, default=5, help="how many pairs (default 5)")
    p.add_argument("--per-grasp-pair", type=int, default=1, metavar="N",
                   help="pairs on the same two grasp points before every other two had theirs (default 1; 0: the"
                   " plain score order)")
    p.add_argument("--mission", nargs="?", const="default", metavar="MISSION",
                   help="list the pairs in the order the mission searches them instead: the planner's start checks"
                   " first, then the mission config's per_grasp_pair (configs/mission/MISSION.yaml or a file;"
                   " default: default)")
    p.add_argument("--robots", type=int, default=2, help="robots per tuple (default 2: pairs)")
    p.add_argument("--out", help="picture of the top pairs (.png)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from cograsp.runtime.errors import ModelError
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
    from cograsp.runtime.ranking.sample import sample_from_situation
    from cograsp.runtime.scene.tasks import load_task

    if args.top < 1:
        raise ModelError(f"-k must be at least 1, got {args.top}")
    if args.per_grasp_pair < 0:
        raise ModelError(f"--per-grasp-pair must be 0 (plain score order) or more, got {args.per_grasp_pair}")
    situation = load_task(args.task).situation
    cands = sample_grasp_candidates(situation)
    ranker = OnnxGraspRanker(args.model)
    sample = sample_from_situation(situation, cands)
    info = ranker.info
    print(f"{situation.name}: m = {cands.m} candidates; model {args.model} (dataset {info.dataset_id},"
          f" labels {info.labels or 'unknown'}, threshold {info.f1_threshold:.2f})")
    t0 = time.perf_counter()
    if args.robots != 2:
        r = ranker.rank_tuples(sample, args.robots, args.top)
        dt = time.perf_counter() - t0
        print(f"top {len(r.tuples)} {args.robots}-robot tuples ({dt * 1e3:.1f} ms, {r.expansions} expansions"
              f"{'' if r.complete else ', search bound reached'}):")
        for rank, (t, s) in enumerate(zip(r.tuples, r.scores), 1):
            print(f"  {rank:2d}. center {t[0]} with {', '.join(str(x) for x in t[1:])}  affinity {s:+.3f}")
        return 0
    if args.mission is not None:
        from cograsp.runtime.mission.config import load_mission
        from cograsp.runtime.mission.decide import pair_order

        cfg = load_mission(args.mission)
        every = ranker.rank(sample, cands.m * (cands.m - 1) // 2)
        where = {tuple(map(int, pair)): k for k, pair in enumerate(every.pairs)}
        ordered, _ = pair_order(situation, cands, args.top, "ranked", ranker, per_grasp_pair=cfg.per_grasp_pair)
        rows = [where[tuple(map(int, pair))] for pair in ordered]
        r = every._replace(pairs=every.pairs[rows], scores=every.scores[rows], probabilities=every.probabilities[rows])
        args.per_grasp_pair = cfg.per_grasp_pair
        print(f"the mission's search order ({args.mission}: start checks first, then per_grasp_pair"
              f" {cfg.per_grasp_pair})")
    else:
        r = ranker.rank(sample, args.top, per_grasp_pair=args.per_grasp_pair or None)
    dt = time.perf_counter() - t0
    rule = (f"at most {args.per_grasp_pair} per two grasp points first" if args.per_grasp_pair
            else "plain score order")
    print(f"top {len(r.pairs)} pairs ({rule}; {dt * 1e3:.1f} ms):")
    print(f"  {'rank':>4} {'i':>4} {'j':>4} {'grasp i':>7} {'grasp j':>7} {'affinity':>9} {'P(feasible)':>11}")
    for rank, ((i, j), s, p) in enumerate(zip(r.pairs, r.scores, r.probabilities), 1):
        print(f"  {rank:>4} {i:>4} {j:>4} {cands.grasp_index[i]:>7} {cands.grasp_index[j]:>7} {s:>+9.3f} {p:>11.3f}")
    if args.out:
        from cograsp.runtime.viz.rank_plot import ranked_pairs_figure
        from cograsp.runtime.viz.scene_plot import save_figure

        print(f"wrote {save_figure(ranked_pairs_figure(situation, cands, r), args.out)}")
    return 0
