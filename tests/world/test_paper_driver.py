"""The paper's IDM (Section II-B) on hand cases, without SUMO."""

import math
from dataclasses import dataclass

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
    # links 0..3; "near" and "far" take link 0, "other" link 1, "past" none (-1)
    ids, links = ["near", "far", "other", "past"], [0, 0, 1, -1]
    assert list(rule.stop_mask("GrGr", ids, links, [4.0, 6.0, 3.0, INF])) == [
        False, False, True, False]
    assert list(rule.stop_mask("yryr", ids, links, [4.0, 6.0, 3.0, INF])) == [
        False, True, True, False]
    # "far" comes within d_follow during the amber: it still treats the amber as red
    assert list(rule.stop_mask("yryr", ids, links, [0.5, 4.5, 3.0, INF])) == [
        False, True, True, False]
    assert list(rule.stop_mask("rGrG", ids, links, [0.5, 4.5, 3.0, INF])) == [
        True, True, False, False]
    # the latch is per link: link 2's amber, starting while link 0's runs, latches its own
    rule = AmberRule(d_follow=5.0)
    ids, links = ["a", "b"], [0, 2]
    rule.stop_mask("GrGr", ids, links, [3.0, 9.0])
    assert list(rule.stop_mask("yrGr", ids, links, [3.0, 9.0])) == [False, False]
    assert list(rule.stop_mask("yryr", ids, links, [2.0, 6.0])) == [False, True]
    assert list(rule.stop_mask("yryr", ids, links, [1.0, 4.0])) == [False, True]
    # a vehicle within d_follow when its own link's amber starts goes on
    rule = AmberRule(d_follow=5.0)
    rule.stop_mask("GrGr", ids, links, [3.0, 9.0])
    rule.stop_mask("yrGr", ids, links, [3.0, 4.0])
    assert list(rule.stop_mask("yryr", ids, links, [2.0, 4.0])) == [False, False]
    # SUMO's red-yellow 'u' is red; minor green 'g' and 'o' let go
    assert list(AmberRule(5.0).stop_mask("ug", ["a", "b"], [0, 1], [1.0, 1.0])) == [
        True, False]


def test_amber_rule_matches_the_rule_vehicle_by_vehicle():
    """The vectorised mask (and its reuse while nothing changes) against the rule written
    out for one vehicle at a time, over random lights, vehicles and distances."""
    rng = np.random.default_rng(5)
    rule, go, previous = AmberRule(d_follow=5.0), {}, ""
    n_links = 6
    ids, links = [f"v{i}" for i in range(12)], np.array(rng.integers(-1, n_links, 12))
    for _ in range(300):
        if rng.random() < 0.2:  # vehicles come and go: new objects
            ids = [f"v{i}" for i in rng.permutation(12)]
            links = np.array(rng.integers(-1, n_links, 12))
        if rng.random() < 0.3:
            light = "".join(rng.choice(["G", "g", "y", "r"], n_links))
        else:
            light = previous or "GGrrGG"
        to_line = rng.uniform(0, 10, 12)
        for k, ch in enumerate(light):
            if ch == "y" and (previous[k] if previous else "") != "y":
                go[k] = {v for v, a, d in zip(ids, links, to_line) if a == k and d <= 5.0}
        expected = [a >= 0 and (light[a] == "r" or (light[a] == "y" and v not in go[a]))
                    for v, a in zip(ids, links)]
        assert list(rule.stop_mask(light, ids, links, to_line)) == expected
        previous = light


def test_a_vehicle_inside_on_a_foe_link_holds_the_link():
    from avsignal.world.paper_driver import foe_in_box

    # the built-in net's crossing pairs: link k's foes are the two of the other parity
    crossing = np.array([[(a - b) % 2 == 1 for b in range(4)] for a in range(4)])
    link = np.array([0, -1, 2, 3, 1])  # the second vehicle is inside on link 1
    inside = np.array([-1, 1, -1, -1, -1])
    assert list(foe_in_box(link, inside, crossing)) == [True, False, True, False, False]
    assert not foe_in_box(link, np.full(5, -1), crossing).any()
    # a T-junction's left turn (link 1) conflicts with the straight ahead (0) and the
    # merge (3); a right turn (2) with nothing: one vehicle turning left inside holds
    # exactly its foes' approaches, not its own link's next vehicle nor the right turn
    foes = np.zeros((4, 4), dtype=bool)
    for a, b in ((1, 0), (1, 3)):
        foes[a, b] = foes[b, a] = True
    link = np.array([0, 1, 2, 3, -1])
    inside = np.array([-1, -1, -1, -1, 1])
    assert list(foe_in_box(link, inside, foes)) == [True, False, False, True, False]
    # two internal lanes of one link (a left turn split at an internal junction) are one
    # link: a vehicle on either holds the foes alike
    assert list(foe_in_box([0], [1], foes)) == [True]


def test_a_permissive_turn_yields_to_a_foe_about_to_enter_on_its_major_green():
    from avsignal.world.paper_driver import minor_yield

    # link 1 (a left turn, minor green 'g') crosses link 0 (the straight ahead, 'G')
    foes = np.zeros((3, 3), dtype=bool)
    foes[0, 1] = foes[1, 0] = True
    state = "Ggr"
    link = np.array([1, 0, 2])
    # the straight vehicle within d_follow of its line holds the left turner, not the
    # other way round, and a red link's vehicle holds nobody
    assert list(minor_yield(link, [1.0, 4.0, 1.0], state, foes, 5.0)) == [True, False, False]
    assert not minor_yield(link, [1.0, 6.0, 1.0], state, foes, 5.0).any()  # not yet near
    assert not minor_yield(link, [1.0, 4.0, 1.0], "GGr", foes, 5.0).any()  # no 'g' shown
    assert not minor_yield([1, -1], [1.0, 1.0], state, foes, 5.0).any()  # none ahead


@dataclass
class HandTraffic:
    """Hand-made traffic (paper_driver.Traffic): per vehicle its link, line and inside."""

    ids: list
    speed: np.ndarray
    to_line: np.ndarray
    link: np.ndarray
    inside: np.ndarray
    v_max: np.ndarray | None = None

    def __post_init__(self):
        self.gap, self.v_leader = np.full(len(self.ids), INF), np.zeros(len(self.ids))

    def __len__(self):
        return len(self.ids)

    @property
    def index(self):
        return {v: i for i, v in enumerate(self.ids)}


def test_the_world_holds_a_vehicle_at_its_line_for_a_foe_inside():
    """PaperWorld on hand-made links: the vehicle at link 1's line stops for a vehicle
    inside on its foe link 0 (and the count says so); link 2's, no foe of 0, drives on,
    and so does a planned AV's command where no foe holds it."""
    from avsignal.world.paper_driver import PaperWorld

    foes = np.zeros((3, 3), dtype=bool)
    foes[0, 1] = foes[1, 0] = True
    world = PaperWorld(Driver(model=DriverModel.PAPER), 13.0, 0.1, False, foes)
    traffic = HandTraffic(["in", "held", "free"], np.array([5.0, 8.0, 8.0]),
                          np.array([INF, 3.0, 3.0]), np.array([-1, 1, 2]),
                          np.array([0, -1, -1]))
    v = world.speeds(traffic, "GGG", {"held": 9.0, "free": 7.5})
    assert v[1] == 0.0 and v[2] == 7.5 and world.box_yields == 1
    # per-vehicle desired speeds (a user's net: each lane's limit)
    slow = HandTraffic(["a"], np.array([10.0]), np.array([INF]), np.array([-1]),
                       np.array([-1]), v_max=np.array([10.0]))
    assert world.speeds(slow, "", {})[0] == pytest.approx(10.0)
