"""avsignal.kernel.inputs: what a run on the built-in net writes before SUMO starts."""

from __future__ import annotations

import numpy as np

from avsignal.config import scenario, scenario_from_dict
from avsignal.kernel.inputs import stage_inputs
from avsignal.world import network


def test_the_inputs_of_a_run_and_of_a_training_without_outputs(tmp_path):
    sc = scenario("50av")
    a = stage_inputs(sc, 7, 300.0, tmp_path / "a", np.random.default_rng(7))
    assert a.net.tl_id and (tmp_path / "a" / network.NET_FILE).is_file()  # self-contained
    assert a.routes.read_text().count("<vehicle ") == len(a.arrivals) > 0
    assert a.tripinfo == tmp_path / "a" / "tripinfo.xml"
    assert "--statistic-output" in a.sumo_run.extra
    assert "--waiting-time-memory" not in a.sumo_run.extra
    assert [p.name for p in a.sumo_run.additional] == ["tls_output.add.xml"]
    # the same seed's generator draws the same demand; a scripted one replaces it
    b = stage_inputs(sc, 7, 300.0, tmp_path / "b", np.random.default_rng(7), outputs=False)
    assert b.arrivals == a.arrivals and b.tripinfo is None and b.sumo_run.extra == ()
    assert not (tmp_path / "b" / network.NET_FILE).exists()  # the committed net is read
    c = stage_inputs(sc, 7, 300.0, tmp_path / "c", np.random.default_rng(8),
                     arrivals=a.arrivals[:3])
    assert c.arrivals == a.arrivals[:3]
    w = scenario_from_dict({"reward": {"kind": "waiting"}}, base=sc)
    d = stage_inputs(w, 7, 300.0, tmp_path / "d", np.random.default_rng(7), outputs=False,
                     sumo_extra=("--no-warnings", "true"))
    assert d.sumo_run.extra == ("--waiting-time-memory", "300.0", "--no-warnings", "true")
