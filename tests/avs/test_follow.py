"""Planning behind a predicted vehicle (pure: CasADi, no SUMO)."""

import math

import numpy as np
import pytest

from avsignal.avs.follow import Ahead, FollowPlanner
from avsignal.avs.planner import PlanKind, Planner, PlanStatus
from avsignal.avs.predict import Light
from avsignal.config import scenario

GAP, STANDSTILL = 2.0, 2.5


@pytest.fixture(scope="module")
def fp():
    return FollowPlanner(Planner.from_scenario(scenario("50av")), GAP, STANDSTILL)


def discharging(leave: float) -> Ahead:
    """A vehicle standing with its rear at 345 m until ``leave``, then off at 2.6 m/s^2."""
    times = np.arange(0.0, 90.0, 0.5)
    t = np.clip(times - leave, 0.0, None)
    front = 350.0 + np.minimum(0.5 * 2.6 * t**2, 13.89 * t)
    return Ahead(times, front - 5.0, 0.0)


def test_alone_it_is_the_papers_qp(fp):
    ref = fp.planner.solve_fixed(PlanKind.P1, 100.0, 10.0, 35.0)
    plan = fp._solve(PlanKind.P1, 0.0, 100.0, 10.0, 300.0, 35.0, None, "lone")
    assert plan.cost == pytest.approx(ref.cost, rel=1e-6)
    assert plan.status is PlanStatus.OK


def test_green_plan_keeps_the_gap_at_every_node(fp):
    ahead = discharging(leave=30.0)
    light = Light(((0.0, 33.0),), horizon=60.0)  # green from 33 s to 60 s
    plan = fp.plan(0.0, 100.0, 10.0, light, ahead, t_flow=45.0, v_flow=8.0)
    assert plan.kind is PlanKind.P1 and plan.status is PlanStatus.OK
    room = ahead.bound(plan.times, GAP, STANDSTILL) - plan.p
    assert room.min() >= -1e-6
    assert plan.t_cross >= ahead.clear_time(400.0, GAP, STANDSTILL) - 1e-9
    assert plan.v[-1] >= 0.8 * 8.0 - 1e-6  # not slower at the line than the world's driver


def test_stops_behind_a_vehicle_that_stays(fp):
    times = np.arange(0.0, 90.0, 0.5)
    ahead = Ahead(times, np.full(len(times), 300.0), 0.0)  # rear at 300 m for good
    light = Light((), horizon=0.0)  # closed from now on
    plan = fp.plan(0.0, 100.0, 10.0, light, ahead, t_flow=math.inf)
    assert plan.kind is PlanKind.P2
    assert plan.p[-1] == pytest.approx(300.0 - STANDSTILL, abs=1e-6)
    assert plan.v[-1] == 0.0
    assert (ahead.bound(plan.times, GAP, STANDSTILL) - plan.p).min() >= -1e-6


def test_never_a_later_green_than_the_worlds_driver(fp):
    # the world's driver crosses in the first green (t_flow = 12 s) but no plan behind this
    # vehicle can: the AV drives as the world's driver instead of waiting for the next
    ahead = discharging(leave=9.0)
    light = Light(((20.0, 40.0),), horizon=60.0)
    plan = fp.plan(0.0, 330.0, 12.0, light, ahead, t_flow=12.0, v_flow=12.0)
    assert plan.status is PlanStatus.WORLD
