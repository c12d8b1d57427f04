"""The baselines on the same protocol, one definition on every net: fixed time, max-pressure
(pure), SUMO's actuated logic and the net's own program."""

import json
import xml.etree.ElementTree as ET
from dataclasses import replace

import pandas as pd
import pytest

from avsignal.config import ConfigError, Pair, scenario
from avsignal.controllers import make_controller
from avsignal.controllers.actuated import actuated_max_gap
from avsignal.controllers.fixed import fixed_pattern, green_blocks
from avsignal.controllers.maxpressure import BUILTIN_MOVES, MaxPressureController, max_pressure
from avsignal.kernel.loop import ControlLoop
from avsignal.runs.rundir import simulate
from avsignal.signals.protocol import Observation

P13, P24 = Pair.P13, Pair.P24


def obs(queues, pending=(P13, P24), previous=None, outgoing=(0, 0, 0, 0), block=0):
    return Observation(block, 0.0, queues, (0, 0, 0, 0), pending, previous,
                       outgoing=outgoing)


def test_fixed_holds_each_green_for_its_program_duration_in_blocks():
    # half up, at least one block, times fixed.period_blocks
    assert [green_blocks(d, 15.0) for d in (0.0, 7.4, 7.5, 12.0, 22.5, 42.0)] == [
        1, 1, 1, 1, 2, 3]
    assert green_blocks(42.0, 15.0, period_blocks=2) == 6
    assert fixed_pattern((42.0, 4.0, 12.0), 15.0) == (0, 0, 0, 1, 2)
    with pytest.raises(ConfigError, match="period_blocks=0"):
        green_blocks(12.0, 15.0, 0)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_fixed_on_the_builtin_net_is_the_papers_alternation(m):
    sc = scenario("50av")  # its program's greens are 12 s: one 15 s block each
    sc = replace(sc, fixed=replace(sc.fixed, period_blocks=m))
    fixed = make_controller("fixed", sc)
    d = sc.timing.delay_blocks
    assert [fixed.decide(obs((0,) * 4, block=k)) for k in range(12)] == [
        P13 if ((k + d) // m) % 2 == 0 else P24 for k in range(12)]


def test_max_pressure_is_in_minus_out_with_ties_kept():
    moves = (((0, 0), (1, 1)), ((2, 2),), ((3, 0),))  # three greens, lane indices
    assert max_pressure(moves, (4, 1, 3, 0), (0, 0, 0, 0), None) == 0  # 5 > 3 > 0
    assert max_pressure(moves, (4, 1, 3, 0), (4, 0, 0, 0), None) == 1  # 1 < 3: out counts
    assert max_pressure(moves, (2, 1, 3, 6), (3, 1, 0, 0), None) == 1  # -1, 3, 3: the first
    assert max_pressure(moves, (2, 1, 3, 6), (3, 1, 0, 0), 2) == 2  # tied with the last
    assert max_pressure(moves, (2, 1, 3, 3), (0, 0, 0, 0), 1) == 1  # 3, 3, 3: kept
    assert max_pressure(moves, (5, 1, 3, 3), (0, 0, 0, 0), 1) == 0  # last not among the best
    assert max_pressure(moves, (0, 0, 0, 0), (0, 0, 0, 0), None) == 0  # the very first tie
    # the built-in net: arm j's link leads in{j} to out{j}
    assert BUILTIN_MOVES == (((0, 0), (2, 2)), ((1, 1), (3, 3)))
    mp = MaxPressureController()
    assert mp.decide(obs((3, 2, 3, 2), outgoing=(2, 0, 0, 0))) is P24  # 4 - 0 < 4 - 2
    assert mp.decide(obs((3, 2, 3, 2), outgoing=(2, 0, 0, 0), pending=(P24, P13))) is P13


def test_max_pressure_picks_the_fuller_pair_and_holds_on_ties():
    mp = MaxPressureController()
    assert mp.decide(obs((5, 1, 5, 1))) is P13
    assert mp.decide(obs((0, 3, 1, 9))) is P24
    assert mp.decide(obs((2, 2, 2, 2), pending=(P24, P13))) is P13  # the last decided
    assert mp.decide(obs((0, 0, 0, 0), pending=())) is P13
    assert mp.decide(obs((0, 0, 0, 0), pending=(), previous=P24)) is P24


def test_max_pressure_runs_with_the_delay(tmp_path):
    simulate(scenario("hdv"), "maxpressure", seed=4, duration=300.0, out=tmp_path / "mp")
    b = pd.read_csv(tmp_path / "mp" / "blocks.csv")
    assert (b["applied"].iloc[2:].to_numpy() == b["decided"].iloc[:-2].to_numpy()).all()
    # in the loop: a pair's CZ counts minus its arms' exit-zone counts, the larger wins
    loop = ControlLoop(scenario("hdv"), 4, 300.0, tmp_path / "loop", outputs=False)
    mp, o, exits = MaxPressureController(), loop.reset(), 0
    try:
        while not loop.done:
            pair = mp.decide(o)
            p13, p24 = (sum(o.queues[j - 1] - o.outgoing[j - 1] for j in p.lanes)
                        for p in (P13, P24))
            assert p13 == p24 or pair is (P13 if p13 > p24 else P24)
            exits += sum(o.outgoing)
            o = loop.step_block(pair)
    finally:
        loop.close()
    assert exits > 0  # the exit zones hold the vehicles that just crossed


def test_actuated_runs_sumos_program_and_announces_nothing(tmp_path):
    simulate(scenario("50av"), "actuated", seed=4, duration=600.0, out=tmp_path / "act")
    s = json.loads((tmp_path / "act" / "summary.json").read_text())
    assert s["planner"] is None  # AVs get no announcement and drive as IDM
    assert s["safety"]["conflicting_green_steps"] == 0 and s["safety"]["amber_violations"] == 0
    assert s["safety"]["collisions"] == 0 and s["throughput"] > 0
    b = pd.read_csv(tmp_path / "act" / "blocks.csv")
    assert (b["decided"] == 0).all() and set(b["applied"]) == {13, 24}
    v = pd.read_csv(tmp_path / "act" / "vehicles.csv")
    assert (v["plans"] == 0).all()
    config = json.loads((tmp_path / "act" / "config.json").read_text())
    assert any("program.add.xml" in a for a in config["sumo_command"])
    logic = ET.parse(tmp_path / "act" / "program.add.xml").getroot().find("tlLogic")
    # the drivers' tau = 5 s + 1 s: SUMO's 3 s would end a green inside a platoon
    assert logic.find("param").attrib == {"key": "max-gap", "value": "6"}
    assert [(p.get("state"), p.get("minDur"), p.get("maxDur"), p.get("duration"))
            for p in logic.findall("phase")] == [
        ("GrGr", "5", "45", "5"), ("yryr", None, None, "3"),
        ("rGrG", "5", "45", "5"), ("ryry", None, None, "3")]


def test_actuated_max_gap_is_sumos_unless_the_headway_is_longer():
    assert actuated_max_gap(()) == 3.0  # SUMO's default vType: tau = 1 s
    assert actuated_max_gap((1.0, 1.5)) == 3.0
    assert actuated_max_gap((1.0, 5.0)) == 6.0


def test_program_runs_the_builtin_nets_own_program_and_announces_nothing(tmp_path):
    simulate(scenario("50av"), "program", seed=4, duration=120.0, out=tmp_path / "p")
    run = tmp_path / "p"
    s = json.loads((run / "summary.json").read_text())
    assert s["controller"] == "program" and s["planner"] is None and s["throughput"] > 0
    assert s["safety"]["conflicting_green_steps"] == 0 and s["safety"]["amber_violations"] == 0
    b = pd.read_csv(run / "blocks.csv")
    assert (b["decided"] == 0).all()
    assert (pd.read_csv(run / "vehicles.csv")["plans"] == 0).all()
    assert not (run / "program.add.xml").exists()  # nothing loaded beside the net
    # the net's program "0" as netconvert built it: offset 3 s, 12 s greens, 3 s ambers
    switches = [(float(e.get("time")), e.get("programID"), e.get("state"))
                for e in ET.parse(run / "tls_states.xml").getroot().iter("tlsState")]
    assert switches[:5] == [(0.0, "0", "ryry"), (3.0, "0", "GrGr"), (15.0, "0", "yryr"),
                            (18.0, "0", "rGrG"), (30.0, "0", "ryry")]
