"""Replay validation in the twin: a feasible pair from the planner replays clean; the same trajectory moved 0.3 m
towards a wall reports the right bodies at the time of the first geometric contact; an arm sent beyond its reach
is reported; the world is built from the configs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cograsp.runtime.geometry.convex import ConvexPolygon, batch_penetration  # noqa: E402
from cograsp.runtime.planning.bezier import Chain  # noqa: E402
from cograsp.runtime.planning.planner import CooperativePlanner, PlannerOptions  # noqa: E402
from cograsp.runtime.scene.tasks import load_task  # noqa: E402
from cograsp.sim_twin.replay import grasp_indices_of, replay  # noqa: E402
from cograsp.sim_twin.world import TwinWorld  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def planned():
    """The default task's pair (42, 116) (found by ``cograsp plan --first-feasible 20``), planned now."""
    situation = load_task(CONFIGS / "tasks/default.yaml").situation
    planner = CooperativePlanner(situation, options=PlannerOptions(regions_time_limit=120.0, pair_time_limit=60.0))
    result = planner.plan_pair(42, 116)
    assert result.feasible, (result.reason, result.detail)
    return situation, result.chain, grasp_indices_of(situation, result.formation.p_object_grasp)


def _first_geometric_contact(situation, chain, dt=1e-3, obstacles=None):
    """(time, robot name, obstacle name) of the first exact footprint overlap (no margin) of either base with an
    obstacle (of those named in ``obstacles``, when given)."""
    t = np.arange(0.0, chain.duration, dt)
    q = chain.at(t)
    corners = ConvexPolygon.box((0, 0), situation.robots.base.footprint, situation.robots.base.yaw).vertices
    best = (np.inf, None, None)
    for r in range(2):
        fp = q[:, None, 2 * r:2 * r + 2] + corners[None]
        for o in situation.scene.obstacles:
            if obstacles is not None and o.name not in obstacles:
                continue
            hit = np.flatnonzero(batch_penetration(fp, o.polygon.vertices) > 0.0)
            if len(hit) and t[hit[0]] < best[0]:
                best = (float(t[hit[0]]), f"robot{r + 1}.base", o.name)
    return best


def test_a_feasible_pair_replays_clean(planned):
    situation, chain, grasps = planned
    assert grasps == (3, 7)  # the bar's two ends
    report = replay(situation, chain, grasps)
    assert report.clean, [e.describe() for e in report.events]
    assert report.duration == pytest.approx(chain.duration)
    assert report.physics_steps == pytest.approx(240 * chain.duration, abs=2)
    assert report.max_grasp_error < 0.005  # the hinge grasps carry the object along


@pytest.mark.parametrize("dy, wall", [(0.3, "wall_2"), (-0.3, "wall_1")])
def test_a_trajectory_moved_into_a_wall_reports_bodies_and_time(planned, dy, wall):
    situation, chain, grasps = planned
    shifted = Chain(chain.control_points + np.array([0.0, dy, 0.0, dy, 0.0, dy, 0.0]), chain.h)
    t_geom, robot, obstacle = _first_geometric_contact(situation, shifted)
    if dy < 0:  # moved down, robot 2's base meets table_1 first: then the wall
        assert (robot, obstacle) == ("robot2.base", "table_1")
    t_wall = min(_first_geometric_contact(situation, shifted, obstacles=(wall,))[0], shifted.duration)
    report = replay(situation, shifted, grasps, duration=min(shifted.duration, t_wall + 0.5))
    assert not report.clean
    first = report.first
    assert (first.kind, first.body_a, first.body_b) == ("base_obstacle", robot, obstacle)
    assert abs(first.time - t_geom) <= report.control_dt
    walls = [e for e in report.events if e.body_b == wall]
    assert walls and walls[0].body_a == "robot1.base"  # robot 1 leads through the passage
    # labelling stops at the first report: the same verdict, sooner
    quick = replay(situation, shifted, grasps, stop_at_first=True)
    assert [(e.kind, e.body_a, e.body_b) for e in quick.events] == [(first.kind, first.body_a, first.body_b)]
    assert quick.first.time == pytest.approx(first.time) and quick.duration < first.time + report.control_dt


class _BaseDrift:
    """The first seconds of a trajectory with robot 1's base drifting away from its grasp point at ``speed``."""

    def __init__(self, chain, situation, grasp, speed=0.1, duration=3.0):
        self.chain, self.speed, self.duration = chain, speed, duration
        q0 = chain.at(np.array([0.0]))[0]
        p_grasp = situation.T_world_object_start.apply(situation.object.grasp_points[grasp])
        away = q0[0:2] - p_grasp
        self.direction = away / np.linalg.norm(away)
        self.situation, self.grasp = situation, grasp

    def at(self, t):
        t = np.atleast_1d(t)
        q = self.chain.at(t).copy()
        q[:, 0:2] += self.speed * t[:, None] * self.direction
        return q

    def reach(self, t):
        """Horizontal distance [m] of robot 1's base centre from its grasp point at time t."""
        from cograsp.runtime.geometry.transforms import Pose2

        q = self.at(np.array([t]))[0]
        p = Pose2(q[4], q[5], q[6]).apply(self.situation.object.grasp_points[self.grasp])
        return float(np.linalg.norm(q[0:2] - p))


def test_an_arm_sent_beyond_its_reach_is_reported(planned):
    situation, chain, grasps = planned
    drift = _BaseDrift(chain, situation, grasps[0])
    assert drift.reach(0.0) == pytest.approx(0.55, abs=1e-3)
    report = replay(situation, drift, grasps)
    misses = [e for e in report.events if e.kind == "out_of_reach"]
    assert [(e.body_a, e.body_b) for e in misses] == [("robot1.tool", f"object.grasp_{grasps[0]}")]
    # the arm keeps up while it can (0.70 m, the band's end) and is reported soon after it cannot
    assert 0.70 < drift.reach(misses[0].time) < 0.76
    assert misses[0].amount > 0.005


def test_world_is_built_from_the_configs():
    situation = load_task(CONFIGS / "tasks/lab_l_panel.yaml").situation
    with TwinWorld(situation) as world:
        p = world.p
        obj = situation.object
        assert len(obj.convex_pieces) > 1  # the L panel: the body carries every convex piece
        assert p.getNumJoints(world.object) == len(obj.convex_pieces) - 1 + len(obj.grasp_points)
        for name, body in world.obstacles.items():
            o = situation.scene.obstacle(name)
            lo, hi = p.getAABB(body)
            assert hi[2] == pytest.approx(o.height, abs=0.01)
        lo, hi = p.getAABB(world.robots[0].body, world.robots[0].base_y)
        assert hi[0] - lo[0] == pytest.approx(0.686, abs=0.01) and hi[1] - lo[1] == pytest.approx(0.517, abs=0.01)
        assert {world.name(b, -1) for b in world.obstacles.values()} == {o.name for o in situation.scene.obstacles}


def test_cli_replays_and_writes_a_gif(planned, tmp_path, capsys):
    from PIL import Image

    from cograsp.runtime.cli.main import main

    out = tmp_path / "replay.gif"
    rc = main(["twin", "replay", str(CONFIGS / "tasks/default.yaml"), "--pair", "42", "116", "--duration", "1.0",
               "--fps", "4", "--size", "96", "72", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "clean" in text and "grasp points (3, 7)" in text
    with Image.open(out) as gif:
        assert gif.size == (2 * 96, 72)
        assert gif.n_frames == 4


def test_cli_twin_lists_its_subcommands():
    from cograsp.runtime.cli.main import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["twin"])  # a sub-subcommand is required
    args = build_parser().parse_args(["twin", "replay", "t.yaml", "--pair", "1", "2"])
    assert args.twin_command == "replay" and args.pair == [1, 2]


def test_cli_replays_a_pair_as_the_labels_do(planned, capsys):
    """``cograsp twin replay`` carries the object and paces the bases as a label's replay does (``as_replayed``):
    the same duration and the same verdict as the labels' own replay of the pair."""
    from cograsp.learning.data.label import replay_quietly
    from cograsp.runtime.arm.poses import grasp_heights
    from cograsp.runtime.cli.main import main
    from cograsp.sim_twin.replay import as_replayed

    situation, chain, grasps = planned
    carried, slowed = as_replayed(situation, chain)
    assert grasp_heights(carried).carry >= grasp_heights(situation).rest + 0.08 - 1e-9
    assert slowed.duration >= chain.duration
    labels = replay_quietly(carried, slowed, grasps, stop_at_first=True)
    rc = main(["twin", "replay", str(CONFIGS / "tasks/default.yaml"), "--pair", "42", "116"])
    text = capsys.readouterr().out
    assert f"replay of {slowed.duration:.2f} s" in text, text
    assert (rc == 0) == labels.clean and ("clean" in text) == labels.clean, text
