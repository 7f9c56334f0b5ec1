"""Cooperative transport planner for grasp pairs (paper App. B): prefilter, regions, Bezier-chain NLP, re-check.

``CooperativePlanner(situation)`` holds what all pairs of one situation share (candidates, the prefilter grid,
base and object regions); ``plan_pair(i, j)`` returns a :class:`PlanResult` whose trajectory, when there is one,
has passed the dense re-check. ``plan_pair(situation, i, j)`` is the one-off form.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Iterator
from functools import cached_property
from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import CograspError
from cograsp.runtime.grasping.candidates import GraspCandidates, sample_grasp_candidates
from cograsp.runtime.planning.arm_check import ArmCheck
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.corridor import CorridorRelaxer, resample
from cograsp.runtime.planning.fields import FIELD_RESOLUTION, base_free_raster, wall_clearance_field, wall_depth
from cograsp.runtime.planning.formation import PairFormation, check_start, pair_formation
from cograsp.runtime.planning.nlp import NlpOptions
from cograsp.runtime.planning.nlp_stage import ATTEMPTS, NlpProblem, solve_stage
from cograsp.runtime.planning.prefilter import FormationGrid, PrefilterResult, configurations_along, turning_radius
from cograsp.runtime.planning.recheck import RecheckResult, recheck
from cograsp.runtime.planning.region_chain import (
    BASE_PATH_RESOLUTION,
    MAX_POINTS_PER_SEGMENT,
    NoRegionChain,
    RegionBudget,
    RegionChain,
)
from cograsp.runtime.planning.rigid import rigid_chain
from cograsp.runtime.planning.shifted import RASTER_RESOLUTION, BaseClearance, shift_bases, shifted_chain
from cograsp.runtime.scene.situation import Situation

log = logging.getLogger(__name__)

PLANNER_VERSION = "cograsp-planner-8"  # bump whenever verdicts can change
#: verdicts that prove a pair infeasible: the start checks and the sound prefilters (coarse and fine), in ms
PROOF_REASONS = ("same_grasp_point", "bases_overlap", "bases_too_close", "goal_yaw_outside_window", "no_corridor")
FINE_CELL_XY = 0.05           # [m] the fine prefilter's cells ...
FINE_CELL_YAW = math.radians(5.0)
FINE_FIELD_RESOLUTION = 0.0125  # [m] ... and distance fields
FINE_OBJECT_SPACING = 0.06     # [m] object points tested against the walls (fewer points: still sound)
MAX_BORROWED_TRIES = 4        # borrowed object paths that pass the lookup screen tried per pair
MAX_OBJECT_PATHS = 64          # verified object paths kept per situation for borrowing

#: every reason a pair can be called infeasible, and what it means
REASONS = {
    "same_grasp_point": "both robots would hold the same grasp point",
    "bases_overlap": "the two bases overlap at the start",
    "bases_too_close": "the bases are closer than the planner's separation bound at the start",
    "goal_yaw_outside_window": "the goal yaw needs more turning than the formation allows",
    "no_corridor": "prefilter: no chain of possible formation cells joins start and goal (proof of infeasibility)",
    "no_region_chain": "no chain of convex regions could be found along the corridor",
    "nlp_infeasible": "the NLP found no trajectory in any attempt",
    "recheck_failed": "every trajectory the NLP returned failed the dense re-check",
    "time_limit": "the pair's time budget ran out",
    # new reasons go last: dataset shards index reasons by position
    "bases_blocked": "along the corridor a base stays inside an obstacle however it shifts within its formation"
                     " radius, and no other pair's object path fits (the NLP is not tried)",
    "not_proved": "no direct route verified (bases attached, shifted, other pairs' object paths) and regions and"
                  " the NLP were not tried: not a proof of infeasibility (the fast judge)",
}
#: verdicts that say no trajectory was found without proving that none exists
UNPROVED_REASONS = ("not_proved", "time_limit")


class PlannerError(CograspError, ValueError):
    """Bad planner input (a pair index out of range, ...)."""


class PlannerOptions(NamedTuple):
    nlp: NlpOptions = NlpOptions()
    attempts: int = 3                 # SNOPT from the corridor, SNOPT from a straightened start, IPOPT
    recheck_samples: int = 50         # per segment
    # Verdicts are bounded by work (region calls, solver iterations), so they do not depend on the machine's load;
    # the wall-clock caps below are a safety net that a loaded machine should not reach.
    pair_time_limit: float = 30.0     # [s] for the whole pair: no region growth or NLP attempt starts later
    regions_time_limit: float = 15.0  # [s] for growing the regions one pair needs
    use_cache: bool = True            # regions on disk, shared by every planner of the same (scene, object)
    direct: bool = True               # try the corridor itself (bases attached, then shifted) before regions, NLP
    fine_prefilter: bool = True       # a finer (sound) prefilter before the corridor and everything after it
    borrow_paths: bool = True         # the direct routes along other pairs' verified object paths
    near_miss: float = 0.01           # [m] regions and the NLP only for pairs whose shifted bases came this close
    arm_check: bool = True            # the re-check follows both arms along the trajectory (reach, link clearance)
    regions: bool = True              # regions and the NLP after the direct routes; off: ``not_proved`` instead


class PlanResult(NamedTuple):
    """Attributes:
        i, j: candidate rows of robot 1 and robot 2.
        feasible: a trajectory exists and passed the dense re-check.
        reason: key of ``REASONS`` when infeasible, "" when feasible.
        detail: a sentence for people.
        chain: the verified trajectory (control points (M, 4, 7)), or None.
        formation: the pair's formation, or None when rejected before it was built.
        timings: seconds per stage (start, prefilter, regions, nlp, recheck, total).
        attempts: NLP attempts made.
        planner_version: ``PLANNER_VERSION``.
        recheck: the last re-check, or None.
    """

    i: int
    j: int
    feasible: bool
    reason: str
    detail: str
    chain: Chain | None
    formation: PairFormation | None
    timings: dict[str, float]
    attempts: int
    planner_version: str = PLANNER_VERSION
    recheck: RecheckResult | None = None


class CooperativePlanner:
    """Plans the pairs of one situation; shared state is built on first use."""

    def __init__(self, situation: Situation, candidates: GraspCandidates | None = None,
                 options: PlannerOptions = PlannerOptions()):
        self.situation = situation
        self.candidates = candidates if candidates is not None else sample_grasp_candidates(situation)
        self.options = options
        #: object poses (n, 3) along the verified trajectories of this situation's pairs, newest last (borrowed)
        self.object_paths: list[np.ndarray] = []
        self._last_direct_failure = "not tried"
        self._radius_cache: dict[bytes, tuple[float, float]] = {}   # formation radii per base place (formation)

    # -- shared state ------------------------------------------------------------------------------------------
    @cached_property
    def grid(self) -> FormationGrid:
        return FormationGrid(self.situation)

    @cached_property
    def fine_grid(self) -> FormationGrid:
        """The prefilter at half the cell size and a finer field, for pairs the direct routes do not solve."""
        return FormationGrid(self.situation, FINE_CELL_XY, FINE_CELL_YAW, FINE_FIELD_RESOLUTION, FINE_OBJECT_SPACING)

    @cached_property
    def arm(self) -> ArmCheck:
        """The arm check of this situation's pairs (its cold starts are kept per candidate)."""
        return ArmCheck(self.situation, self.candidates)

    def _arm(self, options: PlannerOptions) -> ArmCheck | None:
        """The arm check where ``options`` ask for it (``arm_check``), else None."""
        return self.arm if options.arm_check else None

    @cached_property
    def base_push(self) -> BaseClearance:
        return BaseClearance(self.situation)

    @cached_property
    def relaxer(self) -> CorridorRelaxer:
        return CorridorRelaxer(self.grid)

    @cached_property
    def region_chain(self) -> RegionChain:
        """The region stage: builders and libraries of base and object regions, shared by this situation's pairs."""
        return RegionChain(self.situation, use_cache=self.options.use_cache)

    def formation(self, i: int, j: int) -> PairFormation:
        return pair_formation(self.situation, self.candidates, i, j, self._radius_cache)

    # -- the pipeline ------------------------------------------------------------------------------------------
    def _check_indices(self, i: int, j: int) -> None:
        m = self.candidates.m
        for name, k in (("i", i), ("j", j)):
            if not (isinstance(k, (int, np.integer)) and 0 <= k < m):
                raise PlannerError(f"pair index {name}={k} is out of range (valid: 0..{m - 1}, m = {m})")
        if i == j:
            raise PlannerError(f"pair ({i}, {j}) names one candidate twice; a pair needs two different rows")

    def prefilter(self, i: int, j: int, want_path: bool = False) -> tuple[PairFormation | None, PrefilterResult]:
        """The cheap sound test alone: (formation, result)."""
        self._check_indices(i, j)
        start = check_start(self.situation, self.candidates, i, j)
        if not start.ok:
            return None, PrefilterResult(False, start.reason, start.detail, None)
        formation = self.formation(i, j)
        return formation, self.grid.check(formation, want_path=want_path)

    def plan_pair(self, i: int, j: int, options: PlannerOptions | None = None) -> PlanResult:
        """Plan candidates ``i`` (robot 1) and ``j`` (robot 2); see :class:`PlanResult`. ``options``: for this
        pair only, instead of the planner's own (e.g. ``regions=False``: the fast judge first, the full one
        later on the same caches)."""
        return self._keep_path(self._plan_pair(i, j, options=options))

    def nlp_problem(self, i: int, j: int) -> NlpProblem | PlanResult:
        """The stages of ``plan_pair`` before the NLP: the NLP's input of pair (i, j), or the ``PlanResult`` of a
        pair that ends before the NLP (regions grown stay in the libraries, and a verified direct route's object
        path is kept for borrowing, as in ``plan_pair``). For timing the NLP stage on its own (bench/nlp.py)."""
        out = self._plan_pair(i, j, solve=False)
        return self._keep_path(out) if isinstance(out, PlanResult) else out

    def _keep_path(self, result: PlanResult) -> PlanResult:
        """Keep the object path of a verified trajectory for borrowing (``_borrowed``)."""
        if result.feasible and len(self.object_paths) < MAX_OBJECT_PATHS:
            _, q, _, _ = result.chain.sample(4)
            poses = q[:, 4:7]
            self.object_paths.append(poses[np.r_[True, np.abs(np.diff(poses, axis=0)).max(axis=1) > 1e-9]])
        return result

    def _plan_pair(self, i: int, j: int, solve: bool = True, options: PlannerOptions | None = None
                   ) -> PlanResult | NlpProblem:
        options = options or self.options
        run = _Run(i, j)
        self._last_direct_failure = "not tried"
        self._check_indices(i, j)
        formation, pre = self.prefilter(i, j, want_path=False)
        run.lap("prefilter")
        if not pre.possible:
            return run.done(False, pre.reason, pre.detail, formation=formation)
        if options.fine_prefilter:
            # before the corridor: a pair it rejects is infeasible, so no direct route could have solved it, and
            # the rejected pairs skip the corridor and the direct routes (same verdicts, 5-7 % less work)
            fine = self.fine_grid.check(formation, want_path=False)
            run.lap("fine_prefilter")
            if not fine.possible:
                return run.done(False, fine.reason, f"fine prefilter: {fine.detail}", formation=formation)
        pre = self.grid.check(formation, want_path=True)
        run.lap("warm_path")
        corridor = self.relaxer.relax(formation, pre.warm_path)
        run.lap("corridor")
        direct, stuck = self._direct(run, formation, corridor, options)
        direct = direct or self._borrowed(run, formation, options)
        if direct is not None:
            return direct
        if stuck < -options.near_miss:
            return run.done(False, "bases_blocked", f"with the bases shifted as far as the formation allows, a base"
                            f" stays {-stuck:.3f} m inside an obstacle along the corridor (and no other pair's"
                            " object path fits)", formation=formation)
        if not options.regions:
            return run.done(False, "not_proved", f"no direct route verified ({self._last_direct_failure});"
                            " regions and the NLP are off", formation=formation)
        return self._solve_along(run, formation, corridor, options, solve=solve)

    def plan_along(self, i: int, j: int, object_poses: np.ndarray, solvers: tuple[str, ...] = ("snopt", "ipopt"),
                   options: PlannerOptions | None = None) -> PlanResult:
        """Audit form: skip the prefilter and plan pair (i, j) along a given object path (n, 3) from the start pose
        to the goal (e.g. the object path of another pair's verified trajectory): the rigid chain, then regions
        and one NLP attempt per solver, each re-checked."""
        options = options or self.options
        run = _Run(i, j)
        self._check_indices(i, j)
        start = check_start(self.situation, self.candidates, i, j)
        if not start.ok:
            return run.done(False, start.reason, start.detail)
        formation = self.formation(i, j)
        poses = np.asarray(object_poses, dtype=float)
        if len(poses) < 2 or np.abs(poses[0] - formation.q0[4:7]).max() > 1e-6:
            raise PlannerError(f"plan_along: the object path must start at the object's start pose "
                               f"{np.round(formation.q0[4:7], 4).tolist()}")
        corridor = configurations_along(formation, poses[:, :2], poses[:, 2])
        starts = tuple((solver, False) for solver in solvers)
        return self._direct(run, formation, corridor, options)[0] or self._solve_along(run, formation, corridor,
                                                                                       options, starts)

    def _direct(self, run: _Run, formation: PairFormation, corridor: np.ndarray, options: PlannerOptions,
                laps: tuple[str, str] = ("direct", "shifted")) -> tuple[PlanResult | None, float]:
        """The corridor itself as a trajectory, without regions or the NLP: the bases attached rigidly, then
        shifted off their formation places where those come near obstacles. (The feasible result or None, the
        least base clearance [m] the shift reached along the corridor (inf when it did not run).)"""
        if not options.direct:
            return None, math.inf
        # one segment per corridor step: the same pace as an NLP segment spanning MAX_POINTS_PER_SEGMENT steps
        h = options.nlp.segment_duration / MAX_POINTS_PER_SEGMENT
        poses = corridor[:, 4:7]
        arm = self._arm(options)
        chain = rigid_chain(formation, poses, h)
        check = recheck(self.situation, formation, chain, options.recheck_samples, screen=True, arm=arm,
                        fail_fast=True)
        run.lap(laps[0])
        if check.ok:
            return run.done(True, "", f"the corridor with the bases attached rigidly, {chain.segments} segments",
                            chain, formation, 0, check), math.inf
        shifted = shift_bases(self.situation, formation, poses, self.base_push)
        chain = shifted_chain(formation, poses, shifted.offsets, h)
        check = recheck(self.situation, formation, chain, options.recheck_samples, screen=True, arm=arm,
                        fail_fast=True)
        run.lap(laps[1])
        if check.ok:
            moved = float(np.linalg.norm(shifted.offsets, axis=2).max())
            return run.done(True, "", f"the corridor with the bases shifted up to {moved:.3f} m off their formation"
                            f" places, {chain.segments} segments", chain, formation, 0, check), math.inf
        first = check.first
        self._last_direct_failure = f"{first.kind} at t={first.time:.2f} s" if first is not None else "none"
        return None, float(shifted.clearance.min())

    def _borrowed(self, run: _Run, formation: PairFormation, options: PlannerOptions) -> PlanResult | None:
        """The direct routes along the object paths of this situation's verified trajectories: a pair whose own
        corridor fails often fits a path another pair took. Paths where a formation place is farther from free
        base space than its formation radius are skipped at the cost of a lookup."""
        if not options.direct or not options.borrow_paths:
            return None
        lo, hi = formation.yaw_range
        rho = turning_radius(self.situation, formation)
        tried = 0
        for poses in reversed(self.object_paths):
            turn = poses[:, 2] - formation.q0[6]
            if not formation.turns_freely and (turn.min() < lo or turn.max() > hi):
                continue
            corridor = configurations_along(formation, poses[:, :2], poses[:, 2])
            if any((self.fine_grid.base_field.lookup(corridor[:, 2 * k:2 * k + 2])
                    > formation.formation_radius[k]).any() for k in range(2)):
                continue
            tried += 1
            result, _ = self._direct(run, formation, resample(corridor, rho), options, laps=("borrowed",) * 2)
            if result is not None:
                return result._replace(detail=result.detail + " (along another pair's object path)")
            if tried >= MAX_BORROWED_TRIES:
                break
        run.lap("borrowed")
        return None

    def _solve_along(self, run: _Run, formation: PairFormation, corridor: np.ndarray, options: PlannerOptions,
                     starts: tuple[tuple[str, bool], ...] | None = None, solve: bool = True
                     ) -> PlanResult | NlpProblem:
        """The stages after the direct routes: the region chain, then the NLP attempts (solver, straightened
        start), each trajectory re-checked. ``solve`` False: the NLP's input instead of the attempts."""
        pair_deadline = run.t0 + options.pair_time_limit
        budget = RegionBudget.for_pair(options.regions_time_limit, pair_deadline)
        try:
            segments, warm = self.region_chain.build(formation, corridor, budget)
        except NoRegionChain as exc:
            run.lap("regions")
            if time.perf_counter() > pair_deadline:
                return run.done(False, "time_limit", f"the pair's {options.pair_time_limit:g} s ran out while"
                                f" growing regions ({exc})", formation=formation)
            return run.done(False, "no_region_chain", str(exc), formation=formation)
        run.lap("regions")
        problem = NlpProblem(formation, segments, warm, self.situation.p_world_goal, self.situation.goal_yaw,
                             time.perf_counter() - run.t0)
        if not solve:
            return problem
        if starts is None:
            starts = ATTEMPTS[: options.attempts]
        stage = solve_stage(self.situation, problem, options.nlp, starts, options.recheck_samples,
                            arm=self._arm(options), deadline=pair_deadline)
        run.timings["nlp"], run.timings["recheck"] = stage.nlp_seconds, stage.recheck_seconds
        feasible = stage.verdict == "feasible"
        return run.done(feasible, "" if feasible else stage.verdict, stage.detail, stage.chain, formation,
                        stage.attempts, stage.check)

    def plan_pairs(self, pairs: Iterable[tuple[int, int]],
                   progress: Callable[[PlanResult], None] | None = None) -> Iterator[PlanResult]:
        """Plan many pairs in order (the regions grown for one pair serve the next)."""
        for i, j in pairs:
            result = self.plan_pair(i, j)
            if progress is not None:
                progress(result)
            yield result

    def all_pairs(self) -> list[tuple[int, int]]:
        """Every unordered pair (i < j): the robots are identical, so (j, i) has the same label."""
        m = self.candidates.m
        return [(i, j) for i in range(m) for j in range(i + 1, m)]


class _Run:
    """Stage timings of one pair and the PlanResult it ends with."""

    def __init__(self, i: int, j: int):
        self.i, self.j = int(i), int(j)
        self.t0 = self._last = time.perf_counter()
        self.timings: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - self._last
        self._last = now

    def done(self, feasible, reason, detail, chain=None, formation=None, attempts=0, check=None) -> PlanResult:
        self.timings["total"] = time.perf_counter() - self.t0
        return PlanResult(self.i, self.j, feasible, reason, detail, chain, formation, self.timings, attempts,
                          PLANNER_VERSION, check)


def prepare_scene(situation: Situation) -> float:
    """Build, once per process, what the planner needs that depends only on the scene and the object's shape:
    the wall fields of both prefilter grids and of the arm check, and the base-free rasters. The mission
    calls it while it waits for the system, before any live pose is known, so that a decision pays only for what
    the poses change. Returns the seconds it took (about 0 once done)."""
    t = time.perf_counter()
    scene, height = situation.scene, situation.object.underside_height
    for resolution in (FIELD_RESOLUTION, FINE_FIELD_RESOLUTION):
        wall_depth(scene, height, resolution)
    for resolution in sorted({FIELD_RESOLUTION, FINE_FIELD_RESOLUTION, RASTER_RESOLUTION, BASE_PATH_RESOLUTION}):
        base_free_raster(scene, resolution)
    wall_clearance_field(scene, height)
    if scene.obstacles:  # the arm check's obstacle field (the arms reach over everything, whatever its height)
        from cograsp.runtime.planning.arm_check import ARM_FIELD_RESOLUTION

        wall_clearance_field(scene, 0.0, ARM_FIELD_RESOLUTION)
    return time.perf_counter() - t


def plan_pair(situation: Situation, i: int, j: int, options: PlannerOptions = PlannerOptions()) -> PlanResult:
    """Plan one pair of a situation (builds the situation's shared state; use :class:`CooperativePlanner` for many)."""
    return CooperativePlanner(situation, options=options).plan_pair(i, j)
