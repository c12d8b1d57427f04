"""The tally's stops, leaders at insertion and emissions past the line, without SUMO."""

import numpy as np
import pytest

from avsignal.kernel.sumo import Snapshot
from avsignal.measures.tally import Tally
from avsignal.world.frame import BOX, CZ, EZ, Frame, Frames, LaneMap

LANES = LaneMap(arm={"in1_0": 1, ":C_0": 1, "out1_0": 1, "in2_0": 2},
                zone={"in1_0": CZ, ":C_0": BOX, "out1_0": EZ, "in2_0": CZ},
                offset={"in1_0": 0.0, ":C_0": 400.0, "out1_0": 430.0, "in2_0": 0.0},
                stop_line={1: 400.0, 2: 400.0})
RED = np.zeros(5, dtype=bool)


def snapshot(rows):
    """(vehicle, lane, pos, speed) rows as SUMO lists them: lane by lane, back to front."""
    order = LANES.lanes
    rows = sorted(rows, key=lambda r: (order.index(r[1]), r[2]))
    ids, lanes, pos, speed = zip(*rows)
    return Snapshot(list(ids), np.array([order.index(ln) for ln in lanes]), np.array(pos),
                    np.array(speed, dtype=float), np.zeros(len(ids)))


def test_a_stop_counts_once_per_halt_after_driving_off():
    t = Tally(["a", "b"], ["hdv", "av"], 0.1, 4.5, 9.0)
    frames = Frames(LANES, 5.0)
    ids, lane = ["a", "b"], np.array([LANES.lanes.index("in1_0")] * 2)
    # a: brakes to a halt, creeps in pulses (SUMO's IDM at a red line: no new stop), drives
    # off above RESTART and halts again; b: slows to exactly 0.1 m/s (not below), never halts
    speeds_a = [10.0, 2.0, 0.05, 0.0, 0.0, 0.09, 0.5, 0.02, 0.0, 3.0, 0.05, 2.0]
    speeds_b = [10.0, 5.0, 1.0, 0.1, 0.1, 0.2, 1.0, 0.1, 2.0, 3.0, 1.0, 2.0]
    for k, (va, vb) in enumerate(zip(speeds_a, speeds_b), start=1):
        # the same list and lanes: the steps go through the tally's held-lanes path
        s = Snapshot(ids, lane, np.array([10.0 + k, 100.0 + k]), np.array([va, vb]),
                     np.zeros(2))
        t.step(k, k * 0.1, frames.build(s), t.rows(ids), RED)
        if k == 3:
            assert t.stops.tolist() == [1, 0]  # the first halt counts
        if k == 9:
            assert t.stops.tolist() == [1, 0]  # the creeping pulses do not
    assert t.stops.tolist() == [2, 0]


def test_stops_are_the_same_whether_the_layout_is_held_or_rebuilt():
    rng = np.random.default_rng(3)
    ids = ["a", "b", "c"]
    lane = np.array([LANES.lanes.index("in1_0")] * 2 + [LANES.lanes.index("in2_0")])
    held, fresh = (Tally(ids, ["hdv", "av", "hdv"], 0.1, 4.5, 9.0) for _ in range(2))
    frames = Frames(LANES, 5.0)
    for k in range(1, 200):
        speed = np.maximum(rng.normal(0.5, 1.0, 3), 0.0)  # halts and restarts
        s = Snapshot(ids, lane, np.array([10.0, 20.0, 1.0]) + k * 0.01, speed, np.zeros(3))
        f = frames.build(s)
        held.step(k, k * 0.1, f, held.rows(ids), RED)
        copy = Frame(list(ids), f.arm.copy(), f.zone.copy(), f.x, f.speed, f.accel, f.gap,
                     f.layout)
        fresh.step(k, k * 0.1, copy, fresh.rows(list(ids)).copy(), RED)
    assert held.stops.sum() > 10
    assert held.stops.tolist() == fresh.stops.tolist()


def test_the_leader_is_the_vehicle_ahead_on_the_arm_when_first_seen():
    t = Tally(["lead", "mid", "tail", "other"], ["av", "hdv", "hdv", "av"], 0.1, 4.5, 9.0)
    t.step(1, 0.0, Frames(LANES, 5.0).build(snapshot([("lead", "in1_0", 0.0, 10.0)])),
           t.rows(["lead"]), RED)
    # mid comes behind lead and other on arm 2 in the same step; lead has crossed the line
    # when tail comes: the leader may be in the box
    f = Frames(LANES, 5.0).build(snapshot([("lead", "in1_0", 30.0, 10.0),
                                           ("mid", "in1_0", 0.0, 10.0),
                                           ("other", "in2_0", 0.0, 10.0)]))
    t.step(2, 0.1, f, t.rows(f.ids), RED)
    f = Frames(LANES, 5.0).build(snapshot([("lead", ":C_0", 5.0, 10.0),
                                           ("other", "in2_0", 30.0, 10.0),
                                           ("tail", "in1_0", 0.0, 10.0)]))
    t.step(3, 0.2, f, t.rows(f.ids), RED)  # mid left the frame; tail follows lead now
    row = t.index
    assert t.leader[row["lead"]] == -1 and t.leader[row["other"]] == -1
    assert t.leader[row["mid"]] == row["lead"]
    assert t.leader[row["tail"]] == row["lead"]
    # recorded at insertion only: lead keeps none though others came behind it
    f = Frames(LANES, 5.0).build(snapshot([("tail", "in1_0", 30.0, 10.0),
                                           ("lead", ":C_0", 8.0, 10.0)]))
    t.step(4, 0.3, f, t.rows(f.ids), RED)
    assert t.leader[row["tail"]] == row["lead"] and t.leader[row["lead"]] == -1


def test_emissions_count_past_the_line_from_the_step_after_the_crossing():
    t = Tally(["a", "b"], ["hdv", "hdv"], dt=0.5, decel=4.5, emergency_decel=9.0)
    steps = [[("a", "in1_0", 399.0, 10.0), ("b", "in2_0", 0.0, 10.0)],  # inserted
             [("a", ":C_0", 4.0, 10.0), ("b", "in2_0", 5.0, 10.0)],  # a crosses the line
             [("a", ":C_0", 9.0, 10.0), ("b", "in2_0", 10.0, 10.0)],
             [("a", "out1_0", 2.0, 10.0), ("b", "in2_0", 15.0, 10.0)]]
    past = []
    for k, rows in enumerate(steps, start=1):
        f = Frames(LANES, 5.0).build(snapshot(rows))
        t.step(k, k * 0.5, f, t.rows(f.ids), RED)
        past.append(list(t.past_line))
        n = len(t.past_line)
        t.add_emissions(np.full(n, 100.0 * k), np.full(n, 300.0 * k))  # [mg/s]
    assert past == [[], [], ["a"], ["a"]]  # the crossing step is the CZ's
    assert t.box_enter[0] == 1.0
    assert t.fuel_past.tolist() == [(300.0 + 400.0) * 0.5, 0.0]
    # the step in which a vehicle leaves the network is added at its last rates
    fuel, co2 = t.emissions_past_line(np.array([True, False]))
    assert fuel.tolist() == [(300.0 + 400.0 + 400.0) * 0.5, 0.0]
    assert co2[0] == pytest.approx(3 * fuel[0])
    fuel, _ = t.emissions_past_line(np.array([False, False]))
    assert fuel[0] == (300.0 + 400.0) * 0.5
