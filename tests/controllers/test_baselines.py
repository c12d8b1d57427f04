"""The baselines on the same protocol: max-pressure (pure) and SUMO's actuated program."""

import json

import pandas as pd

from avsignal.config import Pair, scenario
from avsignal.controllers.maxpressure import MaxPressureController
from avsignal.runs.rundir import simulate
from avsignal.signals.protocol import Observation

P13, P24 = Pair.P13, Pair.P24


def obs(queues, pending=(P13, P24), previous=None):
    return Observation(0, 0.0, queues, (0, 0, 0, 0), pending, previous)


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
    q13 = b["queue_1"] + b["queue_3"]
    q24 = b["queue_2"] + b["queue_4"]
    strict = q13 != q24
    assert ((q13 > q24)[strict] == (b["decided"] == 13)[strict]).all()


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
    assert (tmp_path / "act" / "program.add.xml").exists()
