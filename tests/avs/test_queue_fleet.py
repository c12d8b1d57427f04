"""Every AV planning (avs.planning = "all") in SUMO, both worlds, on short horizons."""

from dataclasses import replace

import pytest

from avsignal.avs.queue_fleet import QueueFleet
from avsignal.config import Planning, scenario
from avsignal.controllers import make_controller
from avsignal.kernel.loop import ControlLoop, run
from avsignal.measures import metrics


def all_planning(world: str):
    sc = scenario(world)
    avs = replace(sc.avs, planning=Planning.ALL)
    if world == "50av":
        sc = replace(sc, driver=replace(sc.driver, tau=1.5))
        avs = replace(avs, follow_time_gap=2.0)
    return replace(sc, avs=avs)


def one_run(tmp_path, sc, seed=1001, duration=300.0):
    loop = ControlLoop(sc, seed, duration, tmp_path, outputs=True)
    res = run(loop, make_controller("fixed", sc))
    return res, metrics.vehicles_frame(res)


@pytest.mark.parametrize("world", ["50av", "paper-50av"])
def test_every_av_plans_safely_and_reproducibly(tmp_path, world):
    sc = all_planning(world)
    res, vehicles = one_run(tmp_path / "a", sc)
    assert isinstance(res.fleet, QueueFleet)
    avs = vehicles[vehicles["vtype"] == "av"]
    planned = avs[avs["plans"] > 0]
    assert len(planned) >= 0.9 * avs["depart"].notna().sum()  # not only the leaders
    assert not avs["fell_back"].any()  # nobody drops its plan for a close leader
    assert not res.collisions
    assert not avs["entered_on_red"].any()
    counts = res.fleet.override_summary()
    assert set(counts) == {"override_steps", "override_events", "avs_overridden", "replans",
                           "closure_stops"}
    _, again = one_run(tmp_path / "b", sc)
    assert vehicles.equals(again)  # run twice, compare exactly
