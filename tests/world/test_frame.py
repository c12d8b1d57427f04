"""The step's frame (zones, leaders, distance to the line) and the tally, without SUMO."""

import math

import numpy as np
import pytest

from avsignal.kernel.sumo import Snapshot
from avsignal.measures.tally import Tally
from avsignal.world.frame import BOX, CZ, EZ, Frame, Frames, LaneMap, build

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


def test_frames_reuse_the_layout_only_for_the_same_vehicle_list():
    first = snap([("a", "in1_0", 100.0, 9.0, 0.0), ("b", "in1_0", 150.0, 8.0, 0.0)])
    moved = Snapshot(first.ids, first.lane, first.pos + 1.0, first.speed, first.accel)
    frames = Frames(LANES, length=5.0)
    f1, f2 = frames.build(first), frames.build(moved)
    assert f2.layout is f1.layout  # the same list and lanes: nobody came, left or moved on
    expected = build(moved, LANES, 5.0)
    for name in ("arm", "zone", "x", "gap", "v_leader", "to_line"):
        assert np.array_equal(getattr(f2, name), getattr(expected, name)), name
    other = Snapshot(list(first.ids), first.lane, first.pos, first.speed, first.accel)
    assert frames.build(other).layout is not f1.layout  # an equal list is not the same one


def test_tally_of_held_lanes_matches_the_full_accounting():
    """Steps given the same rows and zone objects skip the zone bookkeeping; the sums and
    records are those of steps given fresh copies."""
    rng = np.random.default_rng(1)
    ids = ["a", "b", "c"]
    lanes = ["in1_0", "in1_0", ":C_0"]
    fast, full = (Tally(ids, ["hdv", "av", "hdv"], 0.1, 4.5, 9.0) for _ in range(2))
    frames = Frames(LANES, 5.0)
    lane = np.array([LANES.lanes.index(ln) for ln in lanes])
    red = np.array([False, True, False, False, False])
    for k in range(1, 30):
        if k == 15:  # c leaves the box
            lanes[2] = "out1_0"
            lane = np.array([LANES.lanes.index(ln) for ln in lanes])
        s = Snapshot(ids, lane, np.array([10.0, 20.0, 1.0]) + k, np.zeros(3),
                     rng.normal(0, 4, 3))
        f = frames.build(s)
        fast.step(k, k * 0.1, f, fast.rows(ids), red)
        copy = Frame(list(ids), f.arm.copy(), f.zone.copy(), f.x, f.speed, f.accel, f.gap,
                     f.layout)
        full.step(k, k * 0.1, copy, full.rows(list(ids)).copy(), red)
    for name in ("u2", "u2_cz", "hard_steps", "emergency_steps", "box_enter", "box_exit"):
        assert np.array_equal(getattr(fast, name), getattr(full, name), equal_nan=True), name
    assert fast.summary() == full.summary()
    assert fast.box_exit[2] == pytest.approx(1.5)
