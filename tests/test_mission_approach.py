"""Approach and retreat paths of one base in the lab: collision-free at every timed setpoint (checked here with the
footprint polygons and the separating-axis test, not the planner's C-space obstacles), within the limits, at rest
at both ends; clear errors for a goal in an obstacle, a blocked goal and bad limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.geometry.convex import ConvexPolygon, batch_penetration
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.grasping.candidates import sample_grasp_candidates
from cograsp.runtime.mission.approach import ApproachError, parking_places, plan_approach, retreat
from cograsp.runtime.mission.errors import MissionError
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.scene.world import object_pieces_in_world
from cograsp.runtime.timing.limits import AxisLimits, base_limits

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
RATE = 50.0


@pytest.fixture(scope="module")
def situation():
    return load_task(CONFIGS / "tasks" / "default.yaml").situation


def footprints(situation, p: np.ndarray) -> np.ndarray:
    """(n, 4, 2) grown footprints of bases at p (n, 2)."""
    return situation.robots.base.clearance_polygon().vertices[None] + p[:, None, :]


def assert_collision_free(situation, p, T_world_object=None, other=None):
    feet = footprints(situation, p)
    things = [o.polygon.vertices for o in situation.scene.obstacles]
    T = situation.T_world_object_start if T_world_object is None else T_world_object
    things += [piece.vertices for piece in object_pieces_in_world(situation.object, T)]
    if other is not None:
        things.append(situation.robots.base.clearance_polygon(other).vertices)
    for v in things:
        assert batch_penetration(feet, v).max() == 0.0
    # every footprint inside the map
    assert feet.min() >= 0.0 and np.all(feet.max(axis=(0, 1)) <= situation.scene.upper)
    # and the SAT test itself on a few setpoints, against each obstacle box
    for k in np.linspace(0, len(p) - 1, 25).astype(int):
        f = ConvexPolygon(feet[k])
        assert not any(f.intersects(ConvexPolygon(v)) for v in things)


def assert_timed_well(plan, p_start, p_goal, limits):
    dt = 1.0 / RATE
    np.testing.assert_allclose(np.diff(plan.times), dt)
    np.testing.assert_allclose(plan.p[0], p_start, atol=1e-9)
    np.testing.assert_allclose(plan.p[-1], p_goal, atol=1e-9)
    np.testing.assert_allclose(plan.v[[0, -1]], 0.0, atol=1e-9)
    v = np.diff(plan.p, axis=0) / dt
    a = np.diff(plan.p, n=2, axis=0) / dt**2
    j = np.diff(plan.p, n=3, axis=0) / dt**3
    assert np.abs(v).max(axis=0).max() <= 0.9 * limits.velocity[0] + 1e-6
    assert np.abs(a).max() <= 0.9 * limits.acceleration[0] + 1e-6
    assert np.abs(j).max() <= 0.9 * limits.jerk[0] + 1e-6
    # at rest at both ends: the first and last steps are tiny
    assert np.abs(v[[0, -1]]).max() < 0.05
    assert plan.duration == pytest.approx(plan.times[-1])
    assert plan.check.collisions == 0 and plan.check.clearance > 0


def test_around_the_table(situation):
    p_start, p_goal = np.array([0.5, 0.5]), np.array([2.6, 1.2])  # the table lies between them
    plan = plan_approach(situation, p_start, p_goal)
    assert plan.method in ("polyline", "gcs", "gcs-graph")  # not straight: around it
    assert_collision_free(situation, plan.p)
    assert_timed_well(plan, p_start, p_goal, base_limits(situation.robots))
    assert plan.length > np.linalg.norm(p_goal - p_start)  # it went around


def test_through_the_passage(situation):
    p_start, p_goal = np.array([0.5, 4.2]), np.array([6.5, 1.0])
    plan = plan_approach(situation, p_start, p_goal)
    assert_collision_free(situation, plan.p)
    assert_timed_well(plan, p_start, p_goal, base_limits(situation.robots))
    # it crossed the wall line inside the passage (y between the walls)
    k = np.argmin(np.abs(plan.p[:, 0] - 4.15))
    assert 2.0 < plan.p[k, 1] < 2.65
    # the base's half width leaves ~3.6 cm each side there
    assert plan.check.clearance < 0.04


def test_straight_move_when_free(situation):
    p_start, p_goal = np.array([5.5, 0.6]), np.array([7.0, 1.8])
    plan = plan_approach(situation, p_start, p_goal)
    assert plan.method == "straight" and plan.regions == 0
    assert_collision_free(situation, plan.p)
    assert_timed_well(plan, p_start, p_goal, base_limits(situation.robots))


def test_other_robot_avoided(situation):
    p_start, p_goal, other = np.array([0.6, 3.0]), np.array([3.2, 3.0]), np.array([1.9, 3.0])
    plan = plan_approach(situation, p_start, p_goal, other_base=other)
    assert plan.method in ("polyline", "gcs", "gcs-graph")  # not straight: around it
    assert_collision_free(situation, plan.p, other=other)
    # the straight line would have driven through it
    straight = np.linspace(p_start, p_goal, 50)
    assert batch_penetration(footprints(situation, straight),
                             situation.robots.base.clearance_polygon(other).vertices).max() > 0


def test_goal_inside_an_obstacle(situation):
    with pytest.raises(ApproachError, match=r"robot2: goal \(1\.500, 1\.200\) is in collision.*table_1 by "
                                            r"0\.\d{3} m") as err:
        plan_approach(situation, [0.5, 0.5], [1.5, 1.2], robot="robot2")
    assert isinstance(err.value, MissionError)


def test_start_on_the_other_robot(situation):
    with pytest.raises(ApproachError, match=r"robot1: start .* overlaps robot2 at \(0\.700, 0\.500\) by 0\.\d{3} m"):
        plan_approach(situation, [0.5, 0.5], [2.6, 1.2], other_base=[0.7, 0.5], robot="robot1", other_name="robot2")


def test_blocked_goal_has_no_path(situation):
    # the other robot stands in the passage: the goal room is cut off
    with pytest.raises(ApproachError, match="robot1: no path from"):
        plan_approach(situation, [0.5, 4.2], [6.5, 1.0], other_base=[4.15, 2.325], robot="robot1")


@pytest.mark.parametrize("limits, field", [
    (AxisLimits(np.array([1.3, np.nan]), np.array([1.0, 1.0]), np.array([5.0, 5.0])), r"max_velocity\[1\]"),
    (AxisLimits(np.ones(3), np.ones(3), np.ones(3)), "needs 2 values"),
    (AxisLimits(np.ones(2), np.array([1.0, -1.0]), np.ones(2)), r"max_acceleration\[1\]"),
    ("fast", "needs an AxisLimits"),
])
def test_bad_limits(situation, limits, field):
    with pytest.raises(ApproachError, match=f"limits: .*{field}"):
        plan_approach(situation, [5.5, 0.6], [7.0, 1.8], limits=limits)


def test_slower_limits_are_kept(situation):
    limits = AxisLimits(np.array([0.5, 0.5]), np.array([0.4, 0.4]), np.array([2.0, 2.0]))
    p_start, p_goal = np.array([0.5, 0.5]), np.array([2.6, 1.2])
    plan = plan_approach(situation, p_start, p_goal, limits=limits)
    assert_timed_well(plan, p_start, p_goal, limits)


def test_parking_places_free_and_deterministic(situation):
    places = parking_places(situation)
    assert places.shape == (2, 2)
    np.testing.assert_array_equal(places, parking_places(situation))
    assert_collision_free(situation, places)
    table = ConvexPolygon(situation.scene.obstacle("table_1").polygon.vertices)
    feet = [ConvexPolygon(f) for f in footprints(situation, places)]
    assert all(f.distance(table) >= 0.8 - 1e-9 for f in feet)
    assert feet[0].distance(feet[1]) >= 0.8 - 1e-9
    assert all(f.distance(table) < 1.0 for f in feet)  # near the table
    # an approach exists from each place to a grasp base position, the other robot parked
    bases = sample_grasp_candidates(situation).p_world_base
    for k in range(2):
        goal = bases[np.argmin(np.linalg.norm(bases - places[k], axis=1))]
        plan = plan_approach(situation, places[k], goal, other_base=places[1 - k])
        assert_collision_free(situation, plan.p, other=places[1 - k])


def test_retreat_backs_off_from_the_placed_object(situation):
    bases = sample_grasp_candidates(situation).p_world_base
    p_base = bases[0]
    T = situation.T_world_object_start
    plan = retreat(situation, p_base, T_world_object=T)
    centre = T.apply(situation.object.polygon).mean(axis=0)
    assert np.linalg.norm(plan.p[-1] - centre) > np.linalg.norm(p_base - centre) + 0.25
    assert_collision_free(situation, plan.p, T_world_object=T)
    assert_timed_well(plan, p_base, plan.p[-1], base_limits(situation.robots))


def test_retreat_at_the_goal_pose(situation):
    T = Pose2(6.5, 1.2, 0.0)
    p_base = np.array([6.5 + 0.9, 1.2])
    plan = retreat(situation, p_base, T_world_object=T, distance=0.5)
    assert_collision_free(situation, plan.p, T_world_object=T)
    assert plan.p[-1][0] > p_base[0] or np.linalg.norm(plan.p[-1] - p_base) > 0.2


def test_path_ending_at_rest_is_timed_quickly(situation):
    # GCS ends this path with coinciding control points: the cubic's curvature is unbounded at the goal, which
    # once collapsed a speed bound (a 150000 s timing after 140 s of compute)
    p_start, p_goal, other = np.array([2.973, 0.638]), np.array([2.144, 1.76]), np.array([0.772, 1.245])
    plan = plan_approach(situation, p_start, p_goal, other_base=other)
    assert plan.duration < 10.0 and plan.compute_time < 10.0
    assert_collision_free(situation, plan.p, other=other)
    assert_timed_well(plan, p_start, p_goal, base_limits(situation.robots))


def test_a_base_the_transport_left_on_the_map_bound_retreats_a_short_way_sideways():
    """Procedural situation 12, pair (95, 253): robot 2 ends its planned transport 1 mm past the base-centre bounds,
    in a corner."""
    import math

    from cograsp.runtime.planning.planner import CooperativePlanner
    from cograsp.runtime.scene.datasets import load_dataset

    root = Path(__file__).resolve().parents[1]
    situation = load_dataset(root / "configs/datasets/procedural.yaml").situation(12)
    plan = CooperativePlanner(situation, sample_grasp_candidates(situation)).plan_pair(95, 253)
    q = plan.chain.sample(2)[1][-1]
    T = Pose2(float(q[4]), float(q[5]), float(q[6]))
    lo, hi = situation.geometry.base_center_bounds
    assert 0 < float(np.max(np.r_[lo - q[2:4], q[2:4] - hi])) <= 0.005
    out = retreat(situation, q[2:4], T_world_object=T, other_base=q[0:2], robot="robot2", distance=0.5)  # the mission's
    d = out.p[-1] - out.p[0]
    assert 0.1 <= float(np.linalg.norm(d)) <= 0.5 + 1e-9
    centre = T.apply(situation.object.polygon).mean(axis=0)
    away = out.p[0] - centre
    assert math.degrees(abs(math.remainder(math.atan2(d[1], d[0]) - math.atan2(away[1], away[0]), math.tau))) <= 150.5
