"""The dataset card: what was generated, what was sampled, how the labels came out, what it cost, what the audit
found. Markdown plus plots (matplotlib, Agg) in a folder beside it. Every shard is verified when read; one that
does not read intact is listed by name and never counted.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from cograsp.learning.data.audit import AUDIT_NAME, PROOF_REASONS
from cograsp.learning.data.fidelity import FIDELITY_NAME
from cograsp.learning.data.folders import MINED_NAME
from cograsp.learning.data.generate import GENERATION_NAME
from cograsp.learning.data.index import build_index
from cograsp.learning.data.label import LABEL_REASONS
from cograsp.learning.data.shard import Shard, ShardError, read_shard, shard_paths
from cograsp.learning.data.spec import SpecError, spec_from_json
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.planning.planner import UNPROVED_REASONS


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def _group_rows(shards: list[Shard], key) -> list[list]:
    groups: dict[str, list[Shard]] = defaultdict(list)
    for sh in shards:
        groups[key(sh)].append(sh)
    rows = []
    for name in sorted(groups):
        g = groups[name]
        lab = sum(s.n_labelled for s in g)
        fea = sum(s.n_feasible for s in g)
        none = sum(s.n_feasible == 0 for s in g)
        rows.append([name, len(g), lab, fea, _pct(fea / lab) if lab else "-", _pct(none / len(g))])
    return rows


def cpu_seconds(sh: Shard) -> float:
    """CPU seconds the situation took (its wall seconds in shards that predate the CPU clock)."""
    run = sh.meta["run"]
    return float(run.get("cpu_seconds", run["seconds"]))


def _total_times(sh: Shard) -> np.ndarray:
    """(n,) CPU seconds per labelled pair: its wall time scaled by the situation's CPU / wall ratio (on a loaded
    machine wall time overstates what a core costs)."""
    wall = sh.arrays["timings"][:, sh.meta["timing_names"].index("total")].astype(float)
    ratio = cpu_seconds(sh) / max(float(sh.meta["run"]["seconds"]), 1e-9)
    return wall * min(1.0, ratio)


def stratum_estimates(shards: list[Shard]) -> tuple[float, float, dict[str, list[float]]]:
    """(estimated feasible pairs over all pairs of these situations, estimated core-seconds to label every pair of
    them, pooled per-stratum [pairs in all, labelled, seconds]). Within a stratum the labelled pairs are a
    uniform sample, so its feasible fraction and mean time scale to its total; a stratum with nothing labelled
    in one situation takes the pooled mean time of that stratum."""
    pooled: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0, 0.0])  # total, labelled, seconds, feasible
    for sh in shards:
        t, lab = _total_times(sh), sh.arrays["label"]
        for k, st in enumerate(sh.meta["sampling"]["strata"]):
            sel = sh.arrays["stratum"] == k
            p = pooled[st["name"]]
            p[0] += st["total"]
            p[1] += int(sel.sum())
            p[2] += float(t[sel].sum())
            p[3] += int((lab[sel] == 1).sum())
    feasible = cost = 0.0
    for sh in shards:
        t, lab = _total_times(sh), sh.arrays["label"]
        for k, st in enumerate(sh.meta["sampling"]["strata"]):
            sel = sh.arrays["stratum"] == k
            p = pooled[st["name"]]
            if sel.any():
                feasible += st["total"] * float((lab[sel] == 1).mean())
                cost += st["total"] * float(t[sel].mean())
            elif p[1]:
                feasible += st["total"] * p[3] / p[1]
                cost += st["total"] * p[2] / p[1]
    return feasible, cost, dict(pooled)


def _plots(shards: list[Shard], img: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img.mkdir(parents=True, exist_ok=True)
    out = {}
    ms = [s.m for s in shards]
    fracs = [s.n_feasible / s.n_labelled if s.n_labelled else 0.0 for s in shards]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    axes[0].hist(ms, bins=min(20, max(1, len(set(ms)))), color="#4878a8")
    axes[0].set_xlabel("m (grasp configuration candidates)")
    axes[0].set_ylabel("situations")
    axes[1].hist(fracs, bins=20, range=(0, max(0.05, max(fracs))), color="#58a05a")
    axes[1].set_xlabel("feasible fraction of the labelled pairs")
    axes[1].set_ylabel("situations")
    fig.tight_layout()
    out["distributions"] = img / "distributions.png"
    fig.savefig(out["distributions"], dpi=110)
    plt.close(fig)

    times: dict[str, list[float]] = defaultdict(list)
    for s in shards:
        total = s.arrays["timings"][:, s.meta["timing_names"].index("total")]
        for r, t in zip(s.reasons(), total):
            times[r or "feasible"].append(float(t))
    names = sorted(times, key=lambda r: -len(times[r]))
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(names) + 1.2))
    ax.boxplot([times[n] for n in names], orientation="horizontal", showfliers=True)
    ax.set_yticks(range(1, len(names) + 1), [f"{n} ({len(times[n])})" for n in names])
    ax.set_xscale("symlog", linthresh=0.01)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("CPU seconds per label (planner + replay)")
    fig.tight_layout()
    out["times"] = img / "label_times.png"
    fig.savefig(out["times"], dpi=110)
    plt.close(fig)
    return out


def write_card(folder: str | Path, out: str | Path | None = None, cores: int = 64, note: str | None = None
               ) -> tuple[Path, list[ShardError]]:
    """Write the card of the dataset in ``folder`` (to ``out``, default ``folder/card.md``), with ``note`` (why it
    was subsampled, what it is for) under the title; returns (path, bad shards)."""
    folder = Path(folder)
    gen_path = folder / GENERATION_NAME
    if not gen_path.is_file() and (folder / MINED_NAME).is_file():
        raise SpecError(f"{folder}: a mined overlay (`cograsp data mine`), not a generated folder: its {MINED_NAME}"
                        " holds its runs and settings, `cograsp data audit` re-checks its labels, and the card is"
                        " written for generated folders only")
    if not gen_path.is_file():
        raise SpecError(f"{folder}: no {GENERATION_NAME} (not a dataset folder made by `cograsp data generate`)")
    gen = json.loads(gen_path.read_text())
    spec = spec_from_json(gen["spec"], folder)
    index = build_index(folder, spec.split, spec.seed)
    shards, bad = [], list(index.bad)
    for path in shard_paths(folder):
        try:
            shards.append(read_shard(path))
        except ShardError:
            pass  # already in index.bad
    out = Path(out) if out else folder / "card.md"
    img = out.parent / f"{out.stem}_img"
    if not shards:
        raise SpecError(f"{folder}: no intact shards ({len(bad)} bad)")
    cfg = spec.config()
    n_all_situations = len(cfg)
    st = shards[0].meta["settings"]
    labelled = sum(s.n_labelled for s in shards)
    feasible = sum(s.n_feasible for s in shards)
    pairs_total = sum(s.meta["sampling"]["pairs_total"] for s in shards)
    no_feasible = sum(s.n_feasible == 0 for s in shards)
    ms = [s.m for s in shards]
    core_s = sum(cpu_seconds(s) for s in shards)
    wall_s = sum(float(s.meta["run"]["seconds"]) for s in shards)
    per_label = core_s / labelled if labelled else float("nan")
    hosts = sorted({s.meta["run"]["host"] for s in shards})
    plots = _plots(shards, img)

    cap = "every pair" if st["max_pairs"] is None else f"at most {st['max_pairs']} per situation"
    sample_rule = (f"`{st['sampling']}`, {cap} planned" if st["sampling"] == "uniform" else
                   f"`{st['sampling']}`: every pair through the start checks and prefilter, {cap} of the pairs they"
                   " leave possible planned")
    limits = {k: st[k] for k in ("pair_time_limit", "regions_time_limit", "nlp_time_limit") if st[k] is not None}
    budgets = (", ".join(f"{k} {v:g} s" for k, v in limits.items()) if limits else
               "none (only the planner's count caps: labels do not depend on machine load)")
    machine = platform.processor() or platform.machine()
    L = [f"# Dataset card: {cfg.name} ({folder.name})", ""]
    if note:
        L += [note.strip(), ""]
    judge = shards[0].meta.get("judge", "full")
    if judge == "fast":
        unproved = sum(int(np.isin(s.reasons(), UNPROVED_REASONS).sum()) for s in shards)
        L += ["Generated by `cograsp data generate --judge fast` (learning/data/), written by `cograsp data card`."
              " Labels by the **fast judge**: feasible = a direct route (bases attached, shifted, or along another"
              " pair's object path) passed the dense re-check and the arm check; infeasible = a proof (start"
              " checks, prefilters), `bases_blocked`, or `not_proved` (no direct route verified, regions and the"
              f" NLP not tried: not a proof; {unproved} labels here). No twin replay; the fidelity audit below"
              " compares these labels with the full judge. No trajectories are stored (a pair can be re-planned).",
              ""]
    else:
        L += ["Generated by `cograsp data generate` (learning/data/), written by `cograsp data card`. Labels:"
              " feasible = the planner's trajectory passed its dense re-check *and* replayed clean in the PyBullet"
              " twin; infeasible = the planner's reason, or `replay_<kind>` for the twin's first report; unlabelled"
              " = not in the pair sample.", ""]
    L += ["## What was generated and what was sampled", ""]
    L += [f"- dataset config: `{Path(spec.dataset).name}` ({cfg.name}: {n_all_situations} situations =",
          f"  {len(cfg.scenes)} scene(s) x {len(cfg.objects)} object(s) x tables x {cfg.yaws} yaws); config hash"
          f" `{gen['config_hash']}`, planner `{shards[0].meta['planner_version']}`",
          f"- situations in this folder: **{len(shards)} of {n_all_situations}**"
          + (f" ({len(bad)} bad shard(s) listed below)" if bad else ""),
          f"- pair sample: {sample_rule}"
          f" (seed {st['seed']}; {shards[0].meta['sampling']['rule']}): **{labelled} of {pairs_total}"
          f" unordered pairs labelled ({_pct(labelled / pairs_total)})**, the rest unlabelled",
          f"- planner wall-clock budgets: {budgets}; regions grown per situation in memory (no shared cache),"
          " pairs planned in the sample's order"]
    runs = gen.get("runs", [])
    for r in runs:
        sel = r["spec"]
        what = []
        if sel.get("situations"):
            what.append(f"situations {sel['situations'][0]}:{sel['situations'][1]}")
        if sel.get("exclude"):
            what.append("without the situations of " + ", ".join(f"`{Path(d).name}`" for d in sel["exclude"]))
        if sel.get("max_situations"):
            what.append(f"a seeded subset of {sel['max_situations']} (seed {sel['seed']})")
        L.append(f"- run {r['started']}: {r['generated']} labelled, {r['skipped']} skipped"
                 f" ({', '.join(what) or 'every situation'}), {r['seconds']:.0f} s wall,"
                 f" workers {r['workers'] if not r['scheduler'] else r['scheduler']}")
    L += ["", f"Indices labelled: {_ranges([s.meta['index'] for s in shards])}.", ""]

    est_feasible, est_cost, strata = stratum_estimates(shards)
    planned_ok = sum(int(((s.arrays["label"] == 1) | np.isin(s.reasons(), _REPLAY_REASONS)).sum()) for s in shards)
    L += ["## Labels", "",
          f"- {labelled} labels, **{feasible} feasible ({_pct(feasible / labelled)} of the labelled pairs)**;"
          f" estimated feasible fraction of *all* pairs of these situations (each sampling stratum scaled to its"
          f" size): **{_pct(est_feasible / pairs_total)}**",
          f"- situations with no feasible labelled pair: **{no_feasible} of {len(shards)}"
          f" ({_pct(no_feasible / len(shards))})** (sampled pairs only: a situation may still have feasible"
          " unlabelled pairs)",
          (f"- the planner returned a re-checked trajectory for {planned_ok} pairs; {feasible} of them replayed"
           " clean in the twin (the others carry `replay_<kind>`)" if judge == "full" else
           f"- complete: {sum(int(s.meta['sampling']['pairs_unlabelled'] == 0) for s in shards)} of {len(shards)}"
           " shards label every unordered pair (`meta.sampling.pairs_unlabelled` is 0)"),
          f"- m (candidates per situation): min {min(ms)}, median {statistics.median(ms):g}, max {max(ms)}",
          f"- split ({index_mode(spec)}): " + ", ".join(f"{k} {v}" for k, v in _split_counts(folder).items() if v),
          "", "Sampling strata (pooled over the situations here):", ""]
    L += _table(["stratum", "pairs in all", "labelled", "feasible", "CPU seconds spent"],
                [[name, int(p[0]), int(p[1]), int(p[3]), f"{p[2]:.0f}"] for name, p in strata.items()])
    L += ["", f"![m and feasible fraction]({plots['distributions'].relative_to(out.parent)})", ""]
    L += ["Per object:", ""] + _table(["object", "situations", "labelled", "feasible", "feasible fraction",
                                       "situations with none"], _group_rows(shards, lambda s: s.meta["object"]))
    L += ["", "Per table:", ""] + _table(["scene/table", "situations", "labelled", "feasible", "feasible fraction",
                                          "situations with none"],
                                         _group_rows(shards, lambda s: f"{s.meta['scene']}/{s.meta['table']}"))
    reasons: Counter[str] = Counter()
    times: dict[str, list[float]] = defaultdict(list)
    for s in shards:
        for r, t in zip(s.reasons(), _total_times(s)):
            reasons[r or "feasible"] += 1
            times[r or "feasible"].append(float(t))
    L += ["", "Verdicts:", ""] + _table(
        ["verdict", "labels", "fraction", "median CPU s", "max CPU s", "share of labelling time"],
        [[r, c, _pct(c / labelled), f"{statistics.median(times[r]):.3f}", f"{max(times[r]):.2f}",
          _pct(sum(times[r]) / max(1e-9, sum(sum(v) for v in times.values())))] for r, c in reasons.most_common()])
    L += ["", f"![seconds per label by verdict]({plots['times'].relative_to(out.parent)})", ""]

    per_situation = core_s / len(shards)
    full_core_s = est_cost / len(shards) * n_all_situations
    this_core_s = per_situation * n_all_situations
    L += ["## Generation time", "",
          f"Measured on {', '.join(hosts)} ({os.cpu_count()} CPUs seen by the card; {machine}),"
          " one situation per core; times are CPU seconds of the labelling process (wall seconds were"
          f" {wall_s:.0f}, {wall_s / max(core_s, 1e-9):.2f}x the CPU time, on a machine shared with other jobs):", "",
          f"- {core_s:.0f} CPU-seconds for {len(shards)} situations and {labelled} labels:"
          f" {per_label:.2f} s per label on average, **{per_situation:.1f} s per situation** at this sampling",
          f"- every situation of the config ({n_all_situations}) at this sampling: **{_hours(this_core_s)} on one"
          f" core, {_hours(this_core_s / 2)} on this 2-core machine, {_hours(this_core_s / cores)} on {cores}"
          " cores**",
          f"- the full set ({n_all_situations} situations, every unordered pair labelled, about"
          f" {_full_pairs(cfg, shards):,} pairs; each stratum's mean seconds per pair scaled to its size, unseen"
          f" situations taken as the mean of these): **{_hours(full_core_s)} on one core,"
          f" {_hours(full_core_s / 2)} on this 2-core machine, {_hours(full_core_s / cores)} on {cores} cores**",
          "- labelling is embarrassingly parallel (one small result per situation); the cluster figures assume"
          " this machine's per-core throughput. They change with the planner: see the verdicts for where the time"
          " goes", ""]

    L += _audit_section(folder)
    L += _fidelity_section(folder)
    if bad:
        L += ["## Bad shards (not read as data)", ""] + [f"- `{e.path.name}`: {e.why}" for e in bad] + [""]
    text = "\n".join(L) + "\n"
    atomic_write_bytes(out, text.encode())
    return out, bad


_REPLAY_REASONS = [r for r in LABEL_REASONS if r.startswith("replay_")]


def index_mode(spec) -> str:
    return "70/20/10 by situation, seeded" if spec.split == "train-val-test" else "novel-object set, kept apart"


def _split_counts(folder: Path) -> dict[str, int]:
    return json.loads((folder / "index.json").read_text())["split_counts"]


def _full_pairs(cfg, shards: list[Shard]) -> int:
    mean_pairs = float(np.mean([s.meta["sampling"]["pairs_total"] for s in shards]))
    return int(round(mean_pairs * len(cfg)))


def _hours(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _ranges(idx: list[int]) -> str:
    idx = sorted(idx)
    parts, start = [], None
    for k, v in enumerate(idx):
        if start is None:
            start = v
        if k + 1 == len(idx) or idx[k + 1] != v + 1:
            parts.append(str(start) if start == v else f"{start}-{v}")
            start = None
    return ", ".join(parts)


def _fidelity_section(folder: Path) -> list[str]:
    path = folder / FIDELITY_NAME
    if not path.is_file():
        return []
    a = json.loads(path.read_text())
    c, r = a["confusion"], a["rates"]
    L = ["## Fidelity audit (fast judge against the full judge)", "",
         f"`cograsp data audit FOLDER --judge full --sample {a['sample']}` (seed {a['seed']},"
         f" {a['seconds']:.0f} s): {a['pairs']} pairs past the prefilter from {a['situations']} situations; the"
         f" fast judge reproduced {a['reproduced']} of the stored labels.", ""]
    L += ["Sampled pairs (half of each situation's sample from its feasible labels; the rates below weight each"
          " pair by the labels it stands for):", ""]
    L += _table(["", "full feasible", "full infeasible"],
                [["fast feasible", c["fast_feasible"]["full_feasible"], c["fast_feasible"]["full_infeasible"]],
                 ["fast infeasible", c["fast_infeasible"]["full_feasible"], c["fast_infeasible"]["full_infeasible"]]])

    def rate(x) -> str:
        return f"{_pct(x['rate'])} ({x['k']} of {x['n']} sampled; 95 % Wilson {_pct(x['lo'])}-{_pct(x['hi'])})" \
            if x["n"] else "-"

    L += ["", f"- fast feasible but full infeasible (of the fast judge's feasible labels):"
              f" **{rate(r['fast_feasible_full_infeasible'])}**",
          f"- fast infeasible but full feasible (of the full judge's feasible labels):"
          f" **{rate(r['fast_infeasible_full_feasible'])}**",
          f"- the fast judge's feasible trajectories replaying clean in the twin:"
          f" **{rate(r['fast_feasible_replay_clean'])}**"]
    if "fast_feasible_unwitnessed" in r:
        L.append(f"- fast feasible, full infeasible and the fast trajectory not replaying clean (fast labels that"
                 f" nothing confirms): **{rate(r['fast_feasible_unwitnessed'])}**")
    return L + [""]


def _audit_section(folder: Path) -> list[str]:
    path = folder / AUDIT_NAME
    L = ["## Label audit", ""]
    if not path.is_file():
        return L + ["Not audited yet (`cograsp data audit FOLDER`).", ""]
    a = json.loads(path.read_text())
    fe = a["feasible"]
    clean = sum(r["clean"] for r in fe)
    L += [f"`cograsp data audit` (seed {a['seed']}, {a['seconds']:.0f} s):", "",
          f"- feasible labels: **{clean} of {len(fe)}** sampled stored trajectories re-check clean"
          f" ({a['recheck_samples']} samples per segment) and replay clean in the twin (full replay)"]
    for r in fe:
        if not r["clean"]:
            L.append(f"  - `{r['shard']}` pair {tuple(r['pair'])}: re-check {r['recheck_first'] or 'ok'},"
                     f" replay {r['replay_first'] or 'clean'}")
    rates = a["false_negative_rate"]
    for key, what in (("non_proof", "infeasible labels with a non-proof reason"),
                      ("proof", "infeasible labels with a proof reason (start checks, prefilter)")):
        k, n, lo, hi = rates[key]
        rate = f"{_pct(k / n)} (95 % Wilson {_pct(lo)}-{_pct(hi)})" if n else "-"
        L.append(f"- false negatives among {what}: **{k} of {n}** sampled ({a['infeasible_labels'][key]} such"
                 f" labels), {rate}")
    L.append(f"- estimated false-negative rate of all infeasible labels (each kind weighted by its share):"
             f" **{_pct(rates['all_estimated'])}**; re-planned by a fresh planner with budgets x{a['factor']:g}"
             " (region and corridor caps, NLP iterations)")
    by = Counter((r["reason"], r["replanned"]) for r in a["infeasible"])
    if by:
        L += ["", "Infeasible sample by reason:", ""]
        L += _table(["label reason", "re-plan verdict", "pairs", "proof"],
                    [[r, v, c, "yes" if r in PROOF_REASONS else "no"] for (r, v), c in sorted(by.items())])
    return L + [""]
