"""The AV plan life cycle, pure (a real planner, no SUMO)."""

import math

import pytest

from avsignal.avs.fleet import AVReading, Fleet, Mode
from avsignal.avs.planner import PlanKind, Planner
from avsignal.config import scenario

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


def test_a_held_up_green_plan_expires_and_the_av_follows_idm(planner):
    f = make_fleet(planner)
    f.enter(AVReading("a", 4, 0.0, 10.0, INF))
    f.broadcast(15.0, (2, 4), False, [AVReading("a", 4, 100.0, 10.0, INF)])
    late = f.avs["a"].plan.t_end + 1.5
    assert f.speeds(late, {"a": AVReading("a", 4, 390.0, 0.0, INF)}) == {"a": -1.0}
    st = f.avs["a"]
    assert st.expired == 1 and st.fell_back and st.mode is Mode.IDM
    f.broadcast(75.0, (2, 4), False, [AVReading("a", 4, 390.0, 0.0, INF)])
    assert st.plans == 1


def test_red_guard_hands_over_an_av_that_would_reach_the_line_on_red(planner):
    f = make_fleet(planner)
    f.enter(AVReading("h", 1, 0.0, 11.0, INF))

    def red(lane, t):
        return "r"

    # far from the line: the holding AV keeps its speed
    assert f.speeds(1.0, {"h": AVReading("h", 1, 300.0, 11.0, INF)}, red) == {"h": 11.0}
    # within its stopping distance (11^2 / 9 + 2.2 m) of a red line: SUMO takes over
    assert f.speeds(2.0, {"h": AVReading("h", 1, 390.0, 11.0, INF)}, red) == {"h": -1.0}
    assert f.avs["h"].red_guard == 1 and f.avs["h"].fell_back
    # a plan arriving in its green is left alone, however close
    f.enter(AVReading("g", 3, 0.0, 10.0, INF))
    f.broadcast(15.0, (1, 3), False, [AVReading("g", 3, 100.0, 10.0, INF)])
    plan = f.avs["g"].plan

    def green_at_cross(lane, t):
        return "G" if t >= plan.t_cross - 1.0 else "r"

    t = plan.t_cross - 0.3
    near = AVReading("g", 3, 400.0 - 3.0, float(plan.speed_at(t)), INF)
    assert f.speeds(t, {"g": near}, green_at_cross)["g"] > 0
    assert f.avs["g"].red_guard == 0


def test_past_the_line_an_av_regains_v_max_at_the_configured_rate(planner):
    f = Fleet(planner, d_follow=5.0, v_max=13.0, control_zone=400.0, regain_accel=0.5)
    f.enter(AVReading("a", 1, 0.0, 10.0, INF))
    f.broadcast(15.0, (1, 3), False, [AVReading("a", 1, 100.0, 10.0, INF)])
    out = f.speeds(45.0, {"a": AVReading("a", 1, 401.0, 9.0, INF)}, dt=0.1)
    assert out == {"a": pytest.approx(9.05)} and f.avs["a"].mode is Mode.REGAIN
    assert f.speeds(60.0, {"a": AVReading("a", 1, 600.0, 13.0, INF)}) == {"a": -1.0}
    assert f.avs["a"].mode is Mode.CROSSED and f.driven == []
