"""The paper's IDM (Section II-B) on hand cases, without SUMO."""

import math

import numpy as np
import pytest

from avsignal.config import DeltaV, Driver, DriverModel
from avsignal.world.paper_driver import AmberRule, PaperIDM

INF = math.inf
IDM = PaperIDM.from_driver(Driver(model=DriverModel.PAPER), v_max=13.0)
SQRT_AB = math.sqrt(2.6 * 4.5)


def accel(v, gap=INF, v_leader=0.0, to_line=INF, stop=False, idm=IDM):
    return float(idm.accelerations([v], [gap], [v_leader], [to_line], [stop])[0])


def test_parameters_are_the_papers():
    assert (IDM.s0, IDM.tau, IDM.epsilon, IDM.d_follow, IDM.delta) == (2.0, 5.0, 1.6, 5.0, 4.0)
    assert not IDM.treiber


def test_lone_vehicle_accelerates_freely():
    assert accel(10.0) == pytest.approx(2.6 * (1 - (10 / 13) ** 4))
    assert accel(0.0) == pytest.approx(2.6)
    assert accel(13.0) == pytest.approx(0.0)


def test_follower_senses_its_leader_only_within_d_follow():
    v, vl = 10.0, 8.0
    s_star = 2.0 + 5.0 * v + v * (vl - v) / (2 * SQRT_AB)  # the paper's sign
    expected = 2.6 * (1 - (v / 13) ** 4 - s_star ** 2 / (4.0 ** 2 + 1.6 ** 2))
    assert accel(v, gap=4.0, v_leader=vl) == pytest.approx(expected)
    assert accel(v, gap=6.0, v_leader=vl) == pytest.approx(accel(v))  # s = infinity
    assert accel(v, gap=5.0, v_leader=vl) < 0  # d_follow itself is sensed


def test_treiber_sign_brakes_harder_when_closing_in():
    treiber = PaperIDM.from_driver(Driver(model=DriverModel.PAPER, delta_v=DeltaV.TREIBER), 13.0)
    v, vl = 10.0, 8.0
    s_star = 2.0 + 5.0 * v + v * (v - vl) / (2 * SQRT_AB)
    expected = 2.6 * (1 - (v / 13) ** 4 - s_star ** 2 / (4.0 ** 2 + 1.6 ** 2))
    assert accel(v, 4.0, vl, idm=treiber) == pytest.approx(expected)
    assert accel(v, 4.0, vl, idm=treiber) < accel(v, 4.0, vl)


def test_red_line_is_a_standing_vehicle_sensed_within_d_follow():
    v = 10.0
    s_star = 2.0 + 5.0 * v + v * (0.0 - v) / (2 * SQRT_AB)  # Delta v = -v
    expected = 2.6 * (1 - (v / 13) ** 4 - s_star ** 2 / (4.0 ** 2 + 1.6 ** 2))
    assert accel(v, to_line=4.0, stop=True) == pytest.approx(expected)
    assert accel(v, to_line=6.0, stop=True) == pytest.approx(accel(v))
    assert accel(v, to_line=4.0, stop=False) == pytest.approx(accel(v))  # green: no line


def test_nearer_obstacle_governs():
    both = accel(10.0, gap=2.0, v_leader=0.0, to_line=4.0, stop=True)
    assert both == pytest.approx(accel(10.0, gap=2.0, v_leader=0.0))
    assert both < accel(10.0, to_line=4.0, stop=True)


def test_eps_keeps_the_term_finite_at_zero_gap():
    # s -> 0, v = 0: s*^2 / eps^2 = s0^2 / eps^2
    assert accel(0.0, gap=0.0) == pytest.approx(2.6 * (1 - 2.0 ** 2 / 1.6 ** 2))
    assert accel(0.0, gap=1e-9) == pytest.approx(accel(0.0, gap=0.0))
    assert np.isfinite(accel(13.0, gap=0.0))
    # a standing queue creeps to the gap where the term is 1: s^2 = s0^2 - eps^2
    s_rest = math.sqrt(2.0 ** 2 - 1.6 ** 2)
    assert accel(0.0, gap=s_rest) == pytest.approx(0.0, abs=1e-12)


def test_a_sensed_standing_leader_stops_the_follower_within_one_step():
    v = IDM.speeds([13.0], [5.0], [0.0], [INF], [False], dt=0.1)
    assert v[0] == 0.0  # the paper's model: about 170 m/s^2 for one step
    assert IDM.speeds([13.0], [INF], [0.0], [INF], [False], dt=0.1)[0] == 13.0


def test_vectorised_matches_one_by_one():
    rng = np.random.default_rng(3)
    n = 50
    v, vl = rng.uniform(0, 13, n), rng.uniform(0, 13, n)
    gap = np.where(rng.random(n) < 0.3, INF, rng.uniform(0, 8, n))
    line = np.where(rng.random(n) < 0.5, INF, rng.uniform(0, 8, n))
    stop = rng.random(n) < 0.5
    got = IDM.accelerations(v, gap, vl, line, stop)
    for i in range(n):
        assert got[i] == pytest.approx(accel(v[i], gap[i], vl[i], line[i], stop[i]))


def test_amber_rule_latches_who_goes_at_onset():
    rule = AmberRule(d_follow=5.0)
    ids, arms = ["near", "far", "other"], [1, 1, 2]
    green = {1: "G", 2: "r", 3: "G", 4: "r"}
    assert list(rule.stop_mask(green, ids, arms, [4.0, 6.0, 3.0])) == [False, False, True]
    amber = {1: "y", 2: "r", 3: "y", 4: "r"}
    assert list(rule.stop_mask(amber, ids, arms, [4.0, 6.0, 3.0])) == [False, True, True]
    # "far" comes within d_follow during the amber: it still treats the amber as red
    assert list(rule.stop_mask(amber, ids, arms, [0.5, 4.5, 3.0])) == [False, True, True]
    red = {1: "r", 2: "G", 3: "r", 4: "G"}
    assert list(rule.stop_mask(red, ids, arms, [0.5, 4.5, 3.0])) == [True, True, False]


def test_amber_rule_matches_the_rule_vehicle_by_vehicle():
    """The vectorised mask (and its reuse while nothing changes) against the rule written
    out for one vehicle at a time, over random lights, vehicles and distances."""
    rng = np.random.default_rng(5)
    rule, go, previous = AmberRule(d_follow=5.0), {}, {}
    ids, arms = [f"v{i}" for i in range(12)], np.array(rng.integers(1, 5, 12))
    for _ in range(300):
        if rng.random() < 0.2:  # vehicles come and go: new objects
            ids, arms = [f"v{i}" for i in rng.permutation(12)], np.array(rng.integers(1, 5, 12))
        if rng.random() < 0.3:
            chars = rng.choice(["G", "y", "r"], 4)
            light = {j: str(c) for j, c in zip(range(1, 5), chars)}
        else:
            light = dict(previous) or {1: "G", 2: "r", 3: "G", 4: "r"}
        to_line = rng.uniform(0, 10, 12)
        for arm, ch in light.items():
            if ch == "y" and previous.get(arm) != "y":
                go[arm] = {v for v, a, d in zip(ids, arms, to_line) if a == arm and d <= 5.0}
        expected = [light[a] == "r" or (light[a] == "y" and v not in go[a])
                    for v, a in zip(ids, arms)]
        assert list(rule.stop_mask(light, ids, arms, to_line)) == expected
        previous = dict(light)


def test_a_crossing_vehicle_in_the_box_holds_the_other_pair():
    from avsignal.world.paper_driver import crossing_in_box

    arm = np.array([1, 2, 3, 4, 2])
    in_box = np.array([False, True, False, False, False])  # a vehicle of arm 2 is inside
    assert list(crossing_in_box(arm, in_box)) == [True, False, True, False, False]
    assert not crossing_in_box(arm, np.zeros(5, dtype=bool)).any()
