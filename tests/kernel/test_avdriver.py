"""avsignal.kernel.avdriver without SUMO: who plans, the channel, the fleet's entries and exits."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from avsignal.avs.queue_fleet import QueueFleet
from avsignal.config import AVMode, scenario, scenario_from_dict
from avsignal.kernel.avdriver import AVDriver
from avsignal.kernel.sumo import Snapshot
from avsignal.world import demand, network
from avsignal.world import frame as frame_mod


def _arrivals(sc):
    return demand.generate(sc.demand, sc.timing, 120.0, np.random.default_rng(3))


def test_only_planning_avs_get_a_driver_and_lossy_v2i_a_channel():
    sc = scenario("50av")
    rng = np.random.default_rng(0)
    avs = AVDriver.of(sc, _arrivals(sc), program=False, v2i_rng=rng)
    assert avs is not None and avs.v2i is None and type(avs.fleet).__name__ == "Fleet"
    assert AVDriver.of(sc, _arrivals(sc), program=True, v2i_rng=rng) is None
    hdv = scenario("hdv")
    assert AVDriver.of(hdv, _arrivals(hdv), program=False, v2i_rng=rng) is None
    glosa = scenario_from_dict({"avs": {"mode": AVMode.GLOSA.value}}, base=sc)
    assert AVDriver.of(glosa, _arrivals(glosa), program=False, v2i_rng=rng) is None
    lossy = scenario_from_dict({"avs": {"v2i_loss": 0.2, "planning": "all"}}, base=sc)
    avs = AVDriver.of(lossy, _arrivals(lossy), program=False, v2i_rng=rng)
    assert isinstance(avs.fleet, QueueFleet)
    assert avs.v2i is not None and avs.fleet.v2i is avs.v2i and avs.v2i.loss == 0.2


def test_an_inserted_av_joins_the_fleet_and_leaves_it_when_it_exits():
    sc = scenario("50av")
    arrivals = _arrivals(sc)
    avs = AVDriver.of(sc, arrivals, program=False, v2i_rng=np.random.default_rng(0))
    net = network.read_net(network.DEFAULT_NET_DIR / network.NET_FILE)
    empty = frame_mod.Frames(frame_mod.LaneMap.from_net(net), sc.driver.length).build(
        Snapshot.empty())
    av = next(a for a in arrivals if a.vtype == "av")
    hdv = next(a for a in arrivals if a.vtype != "av")
    vehicles = {a.vehicle: SimpleNamespace(lane=a.lane) for a in arrivals}
    avs.stepped([av.vehicle, hdv.vehicle], [], vehicles, empty)
    assert list(avs.fleet.avs) == [av.vehicle]  # an HDV is no fleet's
    assert avs.commands(0.1, empty) == {}  # nothing announced: nothing driven
    avs.stepped([], [av.vehicle, hdv.vehicle], vehicles, empty)
    assert av.vehicle not in avs.fleet.listening and av.vehicle not in avs.fleet.driven
    with pytest.raises(AssertionError, match="with a channel only"):
        avs.deliver(None, empty)
