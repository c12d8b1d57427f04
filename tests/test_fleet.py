"""The AV plan life cycle, pure (a real planner, no SUMO)."""

import math

import pytest

from avsignal.config import scenario
from avsignal.fleet import AVReading, Fleet, Mode
from avsignal.planner import PlanKind, Planner

INF = math.inf


@pytest.fixture(scope="module")
def planner():
    return Planner.from_scenario(scenario("50av"))


def make_fleet(planner):
    return Fleet(planner, d_follow=5.0, v_max=13.0, control_zone=400.0)


def test_entering_av_keeps_its_speed_until_the_broadcast(planner):
    f = make_fleet(planner)
    f.enter(AVReading("1.0000", 1, 0.0, 9.7, INF))
    assert f.speeds(0.1, {"1.0000": AVReading("1.0000", 1, 1.0, 9.7, INF)}) == {"1.0000": 9.7}
    # closing on a leader mid-block: handed to IDM, not a fall-back (it held no plan)
    assert f.speeds(0.2, {"1.0000": AVReading("1.0000", 1, 2.0, 9.7, 4.0)}) == {"1.0000": -1.0}
    st = f.avs["1.0000"]
    assert st.mode is Mode.FREE and not st.fell_back and f.driven == []
    assert f.listening == ["1.0000"]


def test_green_plan_is_kept_and_red_plan_is_replaced_at_green(planner):
    f = make_fleet(planner)
    f.enter(AVReading("a", 1, 0.0, 10.0, INF))
    f.broadcast(15.0, (2, 4), False, [AVReading("a", 1, 100.0, 10.0, INF)])
    st = f.avs["a"]
    assert st.mode is Mode.RED and st.plan.kind is PlanKind.P2 and st.plans == 1
    f.broadcast(30.0, (2, 4), False, [AVReading("a", 1, 200.0, 6.0, INF)])
    assert st.plans == 1  # red again: the stop plan stands
    f.broadcast(45.0, (1, 3), True, [AVReading("a", 1, 300.0, 3.0, INF)])
    assert st.mode is Mode.GREEN and st.plan.kind is PlanKind.P1 and st.plans == 2
    assert 45.0 + 30.0 + 3.0 - 1e-6 <= st.planned_t_cross <= 45.0 + 45.0 + 1e-6
    plan = st.plan
    f.broadcast(60.0, (2, 4), False, [AVReading("a", 1, 330.0, 3.0, INF)])
    assert st.plan is plan and st.plans == 2  # a green plan is kept
    v = f.speeds(61.0, {"a": AVReading("a", 1, 333.0, 3.0, INF)})["a"]
    assert v == pytest.approx(plan.speed_at(61.0))


def test_closing_on_the_leader_drops_the_plan_for_good(planner):
    f = make_fleet(planner)
    f.enter(AVReading("a", 3, 0.0, 10.0, INF))
    f.broadcast(15.0, (1, 3), False, [AVReading("a", 3, 100.0, 10.0, INF)])
    assert f.speeds(15.1, {"a": AVReading("a", 3, 101.0, 10.0, 4.9)}) == {"a": -1.0}
    st = f.avs["a"]
    assert st.fell_back and st.mode is Mode.IDM and st.plan is None
    f.broadcast(30.0, (1, 3), False, [AVReading("a", 3, 200.0, 10.0, INF)])
    assert st.plans == 1 and f.driven == [] and f.listening == []


def test_followers_do_not_plan_and_crossed_avs_go_back_to_idm(planner):
    f = make_fleet(planner)
    for vid in ("lead", "follow"):
        f.enter(AVReading(vid, 2, 0.0, 10.0, INF))
    f.broadcast(15.0, (2, 4), False, [AVReading("lead", 2, 120.0, 10.0, INF),
                                      AVReading("follow", 2, 100.0, 10.0, 3.0)])
    assert f.avs["lead"].mode is Mode.GREEN and f.avs["follow"].mode is Mode.FREE
    assert f.avs["follow"].plans == 0
    out = f.speeds(50.0, {"lead": AVReading("lead", 2, 401.0, 12.0, INF)})
    assert out == {"lead": -1.0} and f.avs["lead"].mode is Mode.CROSSED
    assert f.driven == [] and not f.avs["lead"].fell_back


def test_a_held_up_green_plan_is_dropped_after_its_window(planner):
    f = make_fleet(planner)
    f.enter(AVReading("a", 4, 0.0, 10.0, INF))
    f.broadcast(15.0, (2, 4), False, [AVReading("a", 4, 100.0, 10.0, INF)])
    late = f.avs["a"].plan.t_end + 1.5
    assert f.speeds(late, {"a": AVReading("a", 4, 390.0, 0.0, INF)}) == {"a": -1.0}
    assert f.avs["a"].fell_back


def test_past_the_line_an_av_regains_v_max_at_the_configured_rate(planner):
    f = Fleet(planner, d_follow=5.0, v_max=13.0, control_zone=400.0, regain_accel=0.5)
    f.enter(AVReading("a", 1, 0.0, 10.0, INF))
    f.broadcast(15.0, (1, 3), False, [AVReading("a", 1, 100.0, 10.0, INF)])
    out = f.speeds(45.0, {"a": AVReading("a", 1, 401.0, 9.0, INF)}, dt=0.1)
    assert out == {"a": pytest.approx(9.05)} and f.avs["a"].mode is Mode.REGAIN
    assert f.speeds(60.0, {"a": AVReading("a", 1, 600.0, 13.0, INF)}) == {"a": -1.0}
    assert f.avs["a"].mode is Mode.CROSSED and f.driven == []
