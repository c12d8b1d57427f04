"""The step's frame (zones, leaders, distance to the line) and the tally, without SUMO."""

import math

import numpy as np
import pytest

from avsignal.frame import BOX, CZ, EZ, LaneMap, build
from avsignal.sumo import Snapshot
from avsignal.tally import Tally

LANES = LaneMap(arm={"in1_0": 1, ":C_0": 1, "out1_0": 1, "in2_0": 2},
                zone={"in1_0": CZ, ":C_0": BOX, "out1_0": EZ, "in2_0": CZ},
                offset={"in1_0": 0.0, ":C_0": 400.0, "out1_0": 430.0, "in2_0": 0.0},
                stop_line={1: 400.0, 2: 400.0})


def snap(rows):
    """A snapshot as SUMO gives it: lane by lane in LaneMap.lanes order, back to front."""
    order = LANES.lanes
    rows = sorted(rows, key=lambda r: (order.index(r[1]), r[2]))
    ids, lanes, pos, speed, accel = zip(*rows)
    return Snapshot(list(ids), np.array([order.index(ln) for ln in lanes]), np.array(pos),
                    np.array(speed), np.array(accel))


def test_leaders_follow_the_route_across_lanes_and_never_across_arms():
    f = build(snap([("a", "in1_0", 390.0, 5.0, 0.0), ("b", ":C_0", 2.0, 8.0, 0.0),
                    ("c", "in2_0", 399.0, 3.0, 0.0), ("d", "in1_0", 100.0, 9.0, 0.0)]),
              LANES, length=5.0)
    i = {v: k for k, v in enumerate(f.ids)}
    assert [f.zone[i[v]] for v in "abcd"] == [CZ, BOX, CZ, CZ]
    assert f.x[i["b"]] == 402.0
    assert f.gap[i["a"]] == pytest.approx(402.0 - 5.0 - 390.0)  # behind b, in the box
    assert f.v_leader[i["a"]] == 8.0
    assert f.gap[i["d"]] == pytest.approx(390.0 - 5.0 - 100.0)
    assert math.isinf(f.gap[i["b"]]) and math.isinf(f.gap[i["c"]])  # c is alone on arm 2
    assert f.to_line[i["a"]] == pytest.approx(10.0) and f.to_line[i["c"]] == pytest.approx(1.0)
    assert math.isinf(f.to_line[i["b"]])


def test_tally_splits_the_control_zone_from_the_trip():
    t = Tally(["a"], ["hdv"], dt=0.5, decel=4.5, emergency_decel=9.0)
    red = np.array([False, True, False, False, False])
    rows = t.rows(["a"])
    t.step(1, 0.0, build(snap([("a", "in1_0", 0.0, 10.0, 0.0)]), LANES, 5.0), rows, red)
    t.step(2, 0.5, build(snap([("a", "in1_0", 399.0, 8.0, -2.0)]), LANES, 5.0), rows, red)
    t.step(3, 1.0, build(snap([("a", ":C_0", 3.0, 3.0, -10.0)]), LANES, 5.0), rows, red)
    t.step(4, 1.5, build(snap([("a", "out1_0", 1.0, 5.0, 4.0)]), LANES, 5.0), rows, red)
    # the step that crosses the line still counts in the control zone
    assert t.u2_cz[0] == pytest.approx((4 + 100) * 0.5)
    assert t.u2[0] == pytest.approx((4 + 100 + 16) * 0.5)
    assert (t.box_enter[0], t.box_exit[0]) == (1.0, 1.5)
    assert t.entered_on_red[0]
    assert t.emergency_steps[0] == 1 and t.emergency_events[0] == 1 and t.hard_steps[0] == 1
    s = t.summary()["hdv"]
    assert s["peak_decel"] == 10.0 and s["steps_beyond_emergency_decel"] == 1
