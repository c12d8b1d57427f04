"""The paper's world in the real SUMO: the loop commands every vehicle's speed."""

import json

import numpy as np
import pandas as pd
import pytest

from avsignal.config import ConfigError, scenario, scenario_from_dict
from avsignal.controllers import make_controller
from avsignal.kernel.loop import ControlLoop, run
from avsignal.runs.rundir import simulate
from helpers import drive_to_end

DURATION = 900.0


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "paper-50av-fixed"
    simulate(scenario("paper-50av"), "fixed", seed=2, duration=DURATION, out=out)
    return out


def test_sumo_realises_the_commanded_speeds(tmp_path):
    loop = ControlLoop(scenario("paper-50av"), seed=4, duration=150.0, work_dir=tmp_path)
    loop.reset()
    sent: dict[str, float] = {}
    real = loop.sim.set_speeds

    def recording(vids, speeds):
        vids, speeds = list(vids), list(speeds)
        sent.clear()
        sent.update(zip(vids, speeds))
        real(vids, speeds)

    loop.sim.set_speeds = recording
    checked = 0
    orig_step = loop.sim.step

    def step_and_compare():
        orig_step()
        snap = loop.sim.snapshot(loop._lanes.lanes)
        for vid, v in zip(snap.ids, snap.speed):
            if vid in sent:
                assert v == pytest.approx(sent[vid], abs=1e-9), vid
                nonlocal checked
                checked += 1

    loop.sim.step = step_and_compare
    drive_to_end(loop, make_controller("fixed", scenario("paper-50av")))
    assert checked > 5000


def test_paper_world_is_undersaturated_and_safe(paper_run):
    s = json.loads((paper_run / "summary.json").read_text())
    v = pd.read_csv(paper_run / "vehicles.csv")
    assert s["driver_model"] == "paper"
    assert s["blocked_arrivals"] == 0 and s["max_in_system"] < 100
    # every arrival due a minute before the end has left the box
    due = v[v["scheduled_depart"] < DURATION - 60]
    assert due["box_exit"].notna().mean() >= 0.95
    assert s["mean_depart_delay"] < 0.5  # the paper's insertion: no IDM gap check
    assert s["safety"]["collisions"] == 0
    assert s["safety"]["entered_on_red"] == {"av": 0, "hdv": 0}
    # the paper's model stops within a step: far beyond emergencyDecel, and counted
    assert s["plausibility"]["hdv"]["peak_decel"] > 50
    assert s["plausibility"]["hdv"]["steps_beyond_emergency_decel"] > 0
    assert s["plausibility"]["hdv"]["min_gap"] > 0


def test_control_zone_integral_is_part_of_the_trip(paper_run):
    v = pd.read_csv(paper_run / "vehicles.csv").dropna(subset=["u2_cz"])
    assert (v["u2_cz"] <= v["u2_integral"] + 1e-9).all()
    done = v[v["arrival"].notna() & (v["vtype"] == "av")]
    # an AV's jump to v_max past the line is outside the control zone only: a plan that
    # crosses at (13 - 3) m/s adds 10^2 / 0.1 = 1000 to the trip's integral
    assert (done["u2_integral"] - done["u2_cz"]).max() > 100.0


def test_paper_world_runs_twice_identically(tmp_path):
    a = run(ControlLoop(scenario("paper-50av"), 7, 150.0, tmp_path / "a"),
            make_controller("fixed", scenario("paper-50av")))
    b = run(ControlLoop(scenario("paper-50av"), 7, 150.0, tmp_path / "b"),
            make_controller("fixed", scenario("paper-50av")))
    ua = np.array([r.u2_integral for r in a.vehicles.values()])
    ub = np.array([r.u2_integral for r in b.vehicles.values()])
    assert np.array_equal(ua, ub)
    assert [x.queues for x in a.blocks] == [x.queues for x in b.blocks]


def test_paper_only_choices_are_refused_in_sumos_world():
    with pytest.raises(ConfigError, match="avs.after_line='jump'"):
        scenario_from_dict({"avs": {"after_line": "jump"}})
    with pytest.raises(ConfigError, match="driver.model='papr'"):
        scenario_from_dict({"driver": {"model": "papr"}})
    with pytest.raises(ConfigError, match="avs.mode='glosa'"):
        scenario_from_dict({"base": "paper-50av", "avs": {"mode": "glosa"}})
