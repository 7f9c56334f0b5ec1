"""The simulated clock (``cograsp.runtime.clock``) and lockstep over the bus (``cograsp.runtime.bus.sim_clock``):
simulated time passes only while every thread that takes part waits, whatever the host does meanwhile."""

from __future__ import annotations

import threading
import time

import pytest
from bus_helpers import deploy_file

from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower, ClockServer, NoSimClock
from cograsp.runtime.clock import NS, WALL, ManualClock, SimClock


def test_wall_clock_waits_in_real_time():
    ev = WALL.event()
    t0 = WALL.now()
    assert WALL.wait(ev, 0.02) is False and WALL.now() - t0 >= 0.019
    ev.set()
    assert WALL.wait(ev, 5.0) is True
    assert abs(WALL.time_ns() - time.time_ns()) < 50_000_000


def test_sim_clock_reports_idle_only_when_every_member_waits_with_its_deadline_ahead():
    clock = SimClock()
    reports: list[tuple[int, int | None]] = []
    clock.on_idle = lambda ns, wake: reports.append((ns, wake))
    clock.advance(0)
    assert reports == [(0, None)]  # no member: nothing holds the time
    woke: list[int] = []
    go = threading.Event()

    def member():
        with clock.attach():
            go.wait()
            for _ in range(3):
                clock.sleep(0.010)
                woke.append(clock.time_ns())
                time.sleep(0.05)  # work of 50 ms wall: no report meanwhile, whatever the time says

    t = threading.Thread(target=member)
    t.start()
    time.sleep(0.05)
    assert reports == [(0, None)]  # attached and running: not idle
    go.set()
    time.sleep(0.05)
    assert reports[-1] == (0, 10_000_000)
    clock.advance(4_000_000)   # a step before the deadline: still idle, the twin needs no news
    assert reports[-1] == (0, 10_000_000) and not woke
    clock.advance(12_500_000)  # past it: the member runs, then waits for 22.5 ms
    time.sleep(0.02)
    assert woke == [12_500_000] and reports[-1] == (0, 10_000_000)  # running: no report yet
    time.sleep(0.06)
    assert reports[-1] == (12_500_000, 22_500_000)
    clock.advance(12_500_000)  # the same time again: the report again (the twin repeats while it waits)
    assert reports[-2:] == [(12_500_000, 22_500_000)] * 2
    clock.advance(30_000_000)
    time.sleep(0.08)
    clock.advance(45_000_000)
    t.join(2.0)
    assert woke == [12_500_000, 30_000_000, 45_000_000]
    assert reports[-1] == (45_000_000, None)  # the member left


def test_sim_clock_event_wakes_a_waiter_at_the_present_time():
    clock = SimClock()
    clock.advance(1 * NS)
    ev = clock.event()
    out = []
    t = threading.Thread(target=lambda: out.append((ev.wait(5.0), clock.now())))
    t.start()
    time.sleep(0.05)
    assert not out  # no simulated time passed: still waiting
    ev.set()
    t.join(2.0)
    assert out == [(True, 1.0)]
    assert ev.wait(0.0) is True
    ev.clear()
    assert ev.wait(0.0) is False


def test_manual_clock_is_set_by_its_owner():
    clock = ManualClock()
    clock.set(0.25)
    assert clock.now() == 0.25 and clock.time_ns() == 250_000_000
    clock.set(0.1)  # never back
    assert clock.now() == 0.25


@pytest.fixture
def bus(tmp_path):
    deploy = load_deploy(deploy_file(tmp_path))
    keys = Keys(deploy.fleet)
    twin, runtime = open_session(deploy, "twin"), open_session(deploy, "runtime")
    yield keys, twin, runtime
    runtime.close()
    twin.close()


def test_the_twin_steps_only_when_the_follower_has_consumed_the_step(bus):
    """A follower thread that wakes every 10 ms of simulated time and works 30 ms of wall time at some wakes: the
    server never passes a deadline while it works, the wakes fall on the first step at or after each deadline, and
    no step is taken before the follower is there."""
    keys, twin_s, rt_s = bus
    server = ClockServer(twin_s, keys)
    clock = SimClock()
    closing = threading.Event()
    dt = 1 / 240
    steps: list[int] = []
    sync_ok: list[bool] = []

    def twin_loop():
        for k in range(240):  # a second of simulated time
            ns = int(round(k * dt * NS))
            if not server.sync(ns, closing):
                return
            steps.append(ns)
        sync_ok.append(True)

    tw = threading.Thread(target=twin_loop)
    tw.start()
    time.sleep(0.3)
    assert steps == []  # no follower: the twin holds at its first step
    follower = ClockFollower(rt_s, keys, clock)
    wakes: list[tuple[int, int]] = []  # (simulated time, the twin's steps so far) at each wake
    try:
        with clock.attach():
            follower.wait_started(10.0)
            for i in range(30):
                clock.sleep(0.010)
                seen = len(steps)
                if i % 7 == 0:
                    time.sleep(0.03)  # a loaded host: the twin must not step meanwhile
                wakes.append((clock.time_ns(), seen, len(steps)))
        tw.join(10.0)
    finally:
        closing.set()
        follower.close()
        server.close()
    assert sync_ok == [True]
    assert all(before == after for _, before, after in wakes), wakes  # no step while the follower worked
    # every wake at the first step at or past its deadline: 10 ms after the previous wake
    times = [0, *(t for t, _, _ in wakes)]
    for prev, t in zip(times, times[1:]):
        k = -(-(prev + 10_000_000) * 240 // NS)
        assert t == int(round(k * dt * NS)), (prev, t)


def test_a_follower_without_a_clock_says_so(bus):
    keys, _twin, rt_s = bus
    follower = ClockFollower(rt_s, keys, SimClock())
    try:
        with pytest.raises(NoSimClock, match=r"no simulated clock on cograsp/.*/clock within 0.3 s: is the twin "
                                             r"serving with --sim-time"):
            follower.wait_started(0.3)
    finally:
        follower.close()


def test_a_released_clock_runs_on_at_the_wall_clocks_rate():
    clock = SimClock()
    clock.advance(2 * NS)
    out = []
    t = threading.Thread(target=lambda: (clock.sleep(0.2), out.append(time.monotonic())))
    t.start()
    time.sleep(0.1)
    assert not out
    t0 = time.monotonic()
    clock.release()
    t.join(2.0)
    assert out and 0.05 < out[0] - t0 < 0.5  # what was left of the 0.2 s, in real time
    assert clock.now() >= 2.05
    clock.advance(100 * NS)  # a clock message after the release changes nothing
    assert clock.now() < 3.0


def test_the_follower_releases_its_clock_when_the_twin_is_gone(bus):
    keys, twin_s, rt_s = bus
    server = ClockServer(twin_s, keys)
    clock = SimClock()
    follower = ClockFollower(rt_s, keys, clock)
    try:
        assert server.sync(0, threading.Event()) is True  # the follower has nothing that takes part: free
        follower.wait_started(10.0)
        assert not clock.released
        server.close()  # the twin stops: its clock owner token goes
        t_end = time.monotonic() + 10.0
        while not clock.released and time.monotonic() < t_end:
            time.sleep(0.01)
        assert clock.released
    finally:
        follower.close()
