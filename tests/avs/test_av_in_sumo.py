"""The AV planner in the loop, against the real SUMO."""

import json
from dataclasses import replace

import pandas as pd
import pytest
import sumolib

from avsignal.config import AVMode, AVs, Pair, Scenario, Timing, scenario
from avsignal.kernel.loop import ControlLoop, run
from avsignal.measures.metrics import vehicles_frame
from avsignal.runs.rundir import simulate
from avsignal.world.demand import Arrival
from helpers import Scripted

# Lane 1 is red in blocks 0-2 and green from block 3 (45 s, after 3 s of amber); the
# decision for block 3 is announced at t = 15 s. One vehicle enters lane 1 at t = 11 s.
PLAN = [Pair.P24, Pair.P13] + [Pair.P13] * 6
ENTRY = 11.0


def lone_vehicle(tmp_path, vtype, mode=AVMode.PLANNER):
    sc = Scenario(timing=Timing(initial_pending=(24, 24)), avs=AVs(mode=mode))
    arrival = Arrival("1.0000", 1, ENTRY, round(ENTRY / 0.1), vtype, 10.0)
    loop = ControlLoop(sc, 1, 120.0, tmp_path / f"{vtype}-{mode.value}", arrivals=(arrival,))
    res = run(loop, Scripted(PLAN))
    trip = next(sumolib.xml.parse_fast(str(res.tripinfo), "tripinfo",
                                       ["id", "waitingTime", "waitingCount"]))
    return res, vehicles_frame(res).iloc[0], trip


def test_lone_av_glides_through_its_green_window_at_a_tenth_of_the_hdvs_u2(tmp_path):
    av_res, av, av_trip = lone_vehicle(tmp_path, "av")
    _, hdv, hdv_trip = lone_vehicle(tmp_path, "hdv")
    assert [b.applied for b in av_res.blocks[:4]] == [24, 24, 24, 13]
    st = av_res.fleet.avs["1.0000"]
    assert st.plans == 1 and not st.fell_back
    # announced at t_k = 15 s for block 3: window [15 + 30 + 3, 15 + 45]
    assert 48.0 <= av["planned_t_cross"] <= 60.0
    assert 48.0 <= av["box_enter"] <= 60.0
    assert abs(av["box_enter"] - av["planned_t_cross"]) <= 1.0
    assert float(av_trip.waitingTime) == 0.0 and int(av_trip.waitingCount) == 0  # no stop
    assert hdv["box_enter"] >= 48.0  # the HDV was held by the red too
    assert av["u2_integral"] * 10 <= hdv["u2_integral"]
    assert not av["entered_on_red"] and not hdv["entered_on_red"]
    # SUMO's emissions device ran for both: fuel [g] and CO2 [g] over the 830 m trip
    for v in (av, hdv):
        assert 20.0 < v["fuel"] < 100.0 and 2.5 < v["co2"] / v["fuel"] < 3.5


def test_glosa_mode_gives_avs_sumos_device_instead_of_the_planner(tmp_path):
    glosa, g, g_trip = lone_vehicle(tmp_path, "av", AVMode.GLOSA)
    _, idm, _ = lone_vehicle(tmp_path, "av", AVMode.IDM)
    assert glosa.fleet is None  # no plans: SUMO's device drives
    assert 'key="has.glosa.device" value="true"' in (tmp_path / "av-glosa/routes.rou.xml"
                                                      ).read_text()
    # GLOSA read the installed program's switch at 48 s and changed the approach
    assert float(g_trip.waitingTime) == 0.0 and 48.0 <= g["box_enter"] <= 60.0
    assert abs(g["u2_integral"] - idm["u2_integral"]) > 1.0


def test_av_told_red_stops_short_of_the_line_then_crosses_in_its_green(tmp_path):
    # red announced for block 3 at t = 15 s (P2), green for block 4 at t = 30 s (P1)
    sc = Scenario(timing=Timing(initial_pending=(24, 24)))
    arrival = Arrival("1.0000", 1, 0.0, 0, "av", 10.0)
    decisions = [Pair.P24, Pair.P24] + [Pair.P13] * 8
    res = run(ControlLoop(sc, 1, 150.0, tmp_path, arrivals=(arrival,)), Scripted(decisions))
    st, v = res.fleet.avs["1.0000"], vehicles_frame(res).iloc[0]
    assert st.plans == 2 and not st.fell_back
    assert 30.0 + 30.0 + 3.0 <= v["box_enter"] <= 30.0 + 45.0 + 0.5
    assert not v["entered_on_red"] and res.monitor.ok


@pytest.fixture(scope="module")
def hour_50av(tmp_path_factory):
    out = tmp_path_factory.mktemp("hour") / "50av"
    simulate(scenario("50av"), "fixed", seed=1, duration=3600.0, out=out)
    return out


def test_an_hour_of_50av_is_safe(hour_50av):
    s = json.loads((hour_50av / "summary.json").read_text())
    assert s["safety"]["collisions"] == 0
    assert s["safety"]["emergency_braking_events"]["av"] == 0
    assert s["safety"]["entered_on_red"] == {"av": 0, "hdv": 0}
    assert s["safety"]["conflicting_green_steps"] == 0 and s["safety"]["amber_violations"] == 0
    p = s["planner"]
    assert p["plans_failed"] == 0 and p["red_guard"] == 0 and p["plans_solved"] > 0


def test_planned_and_realised_crossings_agree(hour_50av):
    v = pd.read_csv(hour_50av / "vehicles.csv")
    kept = v[(v["vtype"] == "av") & ~v["fell_back"] & v["planned_t_cross"].notna()
             & v["box_enter"].notna()]
    assert len(kept) > 0
    assert ((kept["box_enter"] - kept["planned_t_cross"]).abs() <= 1.0).all()
    s = json.loads((hour_50av / "summary.json").read_text())
    assert s["planner"]["t_cross_error_s"]["count"] == len(kept)
    assert (v.loc[v["vtype"] == "hdv", "plans"] == 0).all()


def test_avs_without_announcement_drive_exactly_like_hdvs(tmp_path):
    idm = replace(scenario("50av"), name="50av-idm", avs=AVs(mode=AVMode.IDM))
    simulate(idm, "fixed", seed=2, duration=300.0, out=tmp_path / "idm")
    simulate(scenario("hdv"), "fixed", seed=2, duration=300.0, out=tmp_path / "hdv")
    a, b = (pd.read_csv(tmp_path / d / "blocks.csv") for d in ("idm", "hdv"))
    pd.testing.assert_frame_equal(a, b)
    s = json.loads((tmp_path / "idm" / "summary.json").read_text())
    assert s["planner"] is None


def test_red_guard_keeps_holding_avs_off_a_short_control_zones_red(tmp_path):
    # 100 m of CZ: an AV holding its entry speed for up to a block reaches the line
    short = replace(scenario("50av"), name="short-cz",
                    geometry=replace(scenario("50av").geometry, control_zone=100.0))
    simulate(short, "fixed", seed=1, duration=900.0, out=tmp_path / "cz")
    s = json.loads((tmp_path / "cz" / "summary.json").read_text())
    assert s["safety"]["entered_on_red"] == {"av": 0, "hdv": 0}
    assert s["safety"]["collisions"] == 0
    assert s["planner"]["red_guard"] >= 1  # it had to act, and it did


def test_paper_world_lone_av_jumps_to_v_max_past_the_line_not_before(tmp_path):
    """The paper's world: the plan's integral of u^2 over the control zone is the plan's
    (2 x its cost), and the jump to v_max lands in the trip's integral only."""
    sc = replace(scenario("paper-50av"), timing=Timing(initial_pending=(24, 24)))
    arrival = Arrival("1.0000", 1, ENTRY, round(ENTRY / 0.1), "av", 10.0)
    res = run(ControlLoop(sc, 1, 120.0, tmp_path / "paper-av", arrivals=(arrival,)),
              Scripted(PLAN))
    av = vehicles_frame(res).iloc[0]
    st = res.fleet.avs["1.0000"]
    assert st.plans == 1 and not st.fell_back and 48.0 <= av["box_enter"] <= 60.0
    assert av["u2_cz"] == pytest.approx(2 * st.plan.cost, rel=0.05, abs=0.05)
    v_cross = float(st.plan.speed_at(st.plan.t_end))
    assert v_cross < 12.0  # it crossed slower than v_max, so there is a jump to count
    assert av["u2_integral"] - av["u2_cz"] == pytest.approx((13.0 - v_cross) ** 2 / 0.1,
                                                           rel=0.05)
