"""Timing benchmark: duration of cograsp's path-following timing against Drake's Toppra.

Plans each of ``--paths`` (default: pair (42, 116) of configs/tasks/default.yaml and two pairs of bench_bar.yaml),
then times the same path both ways with the same limits (90 % of the Dingo-O's 1.3 m/s and 1.0 m/s^2 on both
bases' x and y; the object's axes free): Toppra with velocity and acceleration limits only (no jerk limit), on
Drake's own grid; cograsp's timing (the chain smoothed within a tolerance, a jerk-limited speed profile, Ruckig
from and to rest) at 50 Hz, jerk-limited on every axis: ``time_verified`` (the loosest tolerance whose setpoints
pass the planner's re-check) and ``time_path`` at its default tolerance, each with the local smoothing (the
default) and, as the baseline in the same run, the uniform one (one penalty weight for the whole path, what the
timing did before). Prints durations, their ratio (goal <= 1.3), compute times (median of ``--repeats``), limit
usage (finite differences at 50 Hz) and the deviation from the path; and, since Toppra meets its limits at its
grid points only, Toppra again with limits lowered until its 50 Hz output passes the same finite-difference check
as cograsp's. Writes ``--plot``: speed, acceleration and jerk of the bases along ``--plot-path`` (the bar path),
both smoothings and Toppra, as shares of the limits.

    .venv/bin/python bench/timing.py [--repeats 5] [--paths default.yaml:42:116 bench_bar.yaml:21:67 ...]
        [--plot out/bench_timing_bar.png] [--plot-path bench_bar.yaml:21:67]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the default task's first pair, and two pairs of the bar benchmark task (found feasible by a seeded search)
PATHS = ("default.yaml:42:116", "bench_bar.yaml:21:67", "bench_bar.yaml:46:13")
PLOT_PATH = "bench_bar.yaml:21:67"


from cograsp.runtime.timing.toppra import toppra_duration  # noqa: E402


def describe(name: str, runs, recheck_times=None) -> None:
    """One line for a timing of ours: the last run's figures, the median compute time of all."""
    f = runs[-1].figures
    extra = "" if recheck_times is None else f", re-check median {statistics.median(recheck_times) * 1e3:.0f} ms"
    print(f"{name}: duration {f.duration:.2f} s, compute median "
          f"{statistics.median(o.figures.compute_time for o in runs) * 1e3:.0f} ms{extra}, attempts {f.attempts}, "
          f"usage v {f.usage.velocity:.3f} a {f.usage.acceleration:.3f} jerk {f.usage.jerk:.3f}, "
          f"max deviation {f.deviation.position * 1e3:.3f} mm (bases {f.deviation.per_point[0] * 1e3:.3f}, "
          f"{f.deviation.per_point[1] * 1e3:.3f}; object {f.deviation.per_point[2] * 1e3:.3f}), "
          f"yaw {f.deviation.yaw:.2e} rad; smooth path: fit {f.smoothing.position * 1e3:.3f} mm, formation bend "
          f"{f.smoothing.formation * 1e3:.3f} mm")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", nargs="+", default=list(PATHS),
                    help="TASK:I:J planner paths to time (task YAML under configs/tasks, candidate rows i and j)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--plot", type=Path, default=ROOT / "out/bench_timing_bar.png",
                    help="where to write the speed / acceleration / jerk plot (PNG)")
    ap.add_argument("--plot-path", default=PLOT_PATH, help="which of --paths to plot")
    args = ap.parse_args(argv)
    ratios = {}
    for spec in args.paths:
        task, i, j = spec.rsplit(":", 2)
        plot = args.plot if spec == args.plot_path else None
        ratio = bench_path(ROOT / "configs/tasks" / task, (int(i), int(j)), args.repeats, plot)
        if ratio is None:
            return 1
        ratios[spec] = ratio
    for k, name in enumerate(("local smoothing", "uniform smoothing (before)")):
        worst = max(r[k] for r in ratios.values())
        print(f"duration ratios time_verified / toppra, {name}: " + ", ".join(f"{r[k]:.2f}" for r in ratios.values())
              + f" (goal <= 1.3: {'met' if worst <= 1.3 else 'NOT met'})")
    return 0


def limit_shares(q: np.ndarray, dt: float, limits) -> list[np.ndarray]:
    """The largest share of the velocity, acceleration and jerk limits over the limited axes, per finite difference
    of q (n, D) with the robots at rest before and after (each (n + 2 REST_SAMPLES - r,) for order r)."""
    from cograsp.runtime.timing.path_following import rest_padded

    pad = rest_padded(q)
    out = []
    for r, bound in ((1, limits.velocity), (2, limits.acceleration), (3, limits.jerk)):
        finite = np.isfinite(bound)
        out.append((np.abs(np.diff(pad[:, finite], n=r, axis=0)) / dt**r / bound[finite]).max(axis=1))
    return out


def write_plot(path: Path, title: str, arc, runs, limits, dt: float) -> None:
    """Speed, acceleration and jerk shares (largest over the bases' axes) along the path's arc length, one line per
    timing in ``runs`` ((label, q (n, D), s (n,)) each), and the 90 % line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cograsp.runtime.timing.limits import USAGE
    from cograsp.runtime.timing.path_following import REST_SAMPLES
    from cograsp.runtime.viz.scene_plot import save_figure

    fig, axes = plt.subplots(3, 1, figsize=(12, 8.5), sharex=True)
    for label, q, s in runs:
        sigma = np.interp(s, arc.s_table, arc.sigma_table)
        # a difference of order r over setpoints k .. k + r is drawn at the path position of its middle setpoint
        pad = np.r_[np.full(REST_SAMPLES, sigma[0]), sigma, np.full(REST_SAMPLES, sigma[-1])]
        for r, (ax, share) in enumerate(zip(axes, limit_shares(q, dt, limits)), start=1):
            ax.plot(pad[r // 2:r // 2 + len(share)], share, lw=0.8, label=label)
    for ax, what in zip(axes, ("speed", "acceleration", "jerk")):
        ax.axhline(USAGE, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{what} / limit")
        ax.grid(True, alpha=0.3)
    axes[2].set_ylim(0.0, 2.0)   # Toppra's jerk (no limit) reaches 10-20x: clipped
    axes[0].legend(loc="upper left", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    axes[2].set_xlabel("arc length along the path [m] (bases, object, yaw at 0.5 m)")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    print(f"plot: {path}")


def bench_path(task: Path, pair: tuple[int, int], repeats: int, plot: Path | None = None) -> tuple | None:
    """Times one planned path every way; returns the ratios time_verified / Toppra with the local and the uniform
    smoothing (None: the pair is infeasible)."""

    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.tasks import load_task
    from cograsp.runtime.timing.limits import USAGE, formation_limits, limit_usage
    from cograsp.runtime.timing.path import ArcPath, ChainPath
    from cograsp.runtime.timing.path_following import SMOOTHING_TOLERANCE, _weights, time_path
    from cograsp.runtime.timing.verified import time_verified

    situation = load_task(task).situation
    plan = CooperativePlanner(situation).plan_pair(*pair)
    if not plan.feasible:
        print(f"{task.name} pair {pair} is infeasible ({plan.reason}); pick another", file=sys.stderr)
        return None
    limits = formation_limits(situation.robots)
    rate = 50.0
    print(f"path: {task.name} pair {pair}, {plan.chain.segments} segments, nominal {plan.chain.duration:.2f} s")

    tops = [toppra_duration(plan.chain, limits, USAGE, rate) for _ in range(repeats)]
    t_dur, _, t_q, t_s = tops[-1]
    t_use = limit_usage(t_q, 1.0 / rate, limits)
    print(f"drake toppra (no jerk limit): duration {t_dur:.2f} s, compute median "
          f"{statistics.median(c for _, c, _, _ in tops) * 1e3:.1f} ms, usage v {t_use.velocity:.3f} "
          f"a {t_use.acceleration:.3f} jerk {t_use.jerk:.2f}")
    ratios, shown = [], []
    for smoothing in ("local", "uniform"):
        verified = [time_verified(situation, plan.formation, plan.chain, limits, rate=rate, smoothing=smoothing)
                    for _ in range(repeats)]
        v = verified[-1]
        plain = [time_path(plan.chain, limits, rate=rate, smoothing=smoothing) for _ in range(repeats)]
        describe(f"cograsp time_verified, {smoothing} smoothing ({v.tolerance * 1e3:.1f} mm, {v.tried} tried, "
                 f"re-check {'passed' if v.recheck.ok else 'FAILED'})", [o.timed for o in verified],
                 [o.recheck_time for o in verified])
        describe(f"cograsp time_path, {smoothing} smoothing ({SMOOTHING_TOLERANCE * 1e3:.1f} mm, no re-check)", plain)
        f = v.timed.figures
        ratios.append(f.duration / t_dur)
        print(f"duration ratio time_verified / toppra, {smoothing} smoothing: {ratios[-1]:.2f} (goal <= 1.3: "
              f"{'met' if ratios[-1] <= 1.3 else 'NOT met'}); time_path / toppra: "
              f"{plain[-1].figures.duration / t_dur:.2f}")
        shown.append((f"time_verified, {smoothing} smoothing ({v.tolerance * 1e3:.1f} mm): {f.duration:.2f} s",
                      v.timed.q, v.timed.s))
    # Toppra meets its limits at its grid points only: lower them until its 50 Hz output passes the same check
    share, checked = USAGE, None
    for _ in range(8):
        dur, _, q, _ = toppra_duration(plan.chain, limits, share, rate)
        use = limit_usage(q, 1.0 / rate, limits)
        worst = max(use.velocity, use.acceleration)
        if worst <= USAGE:
            checked = dur
            break
        share *= 0.98 * USAGE / worst
    if checked is None:
        print("drake toppra, limits lowered: no run passed the 50 Hz check in 8 tries")
    else:
        print(f"drake toppra, limits lowered to {share:.3f} so its 50 Hz output stays within {USAGE:.0%}: duration "
              f"{checked:.2f} s, usage v {use.velocity:.3f} a {use.acceleration:.3f}; ratio time_verified (local) "
              f"/ this {ratios[0] * t_dur / checked:.2f}")
    if plot is not None:
        shown.append((f"Drake Toppra, v and a at 90 % (no jerk limit): {t_dur:.2f} s", t_q, t_s))
        arc = ArcPath(ChainPath(plan.chain), _weights(plan.chain.control_points.shape[2]))
        write_plot(plot, f"{task.name} pair {pair}: bases' largest share of each limit, 50 Hz finite differences",
                   arc, shown[::-1], limits, 1.0 / rate)
    return tuple(ratios)


if __name__ == "__main__":
    raise SystemExit(main())
