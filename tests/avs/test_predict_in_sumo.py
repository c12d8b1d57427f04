"""The queue-discharge prediction against SUMO's own discharge of a queue."""

from dataclasses import replace

import numpy as np
import pytest

from avsignal.avs import predict
from avsignal.config import Pair, scenario
from avsignal.kernel.loop import ControlLoop
from avsignal.world.demand import Arrival
from helpers import Scripted

RELEASE_BLOCK = 8  # lane 1 is red in blocks 0-7 (decisions 0-5 for P24, d_a = 2)


def discharge_errors(tmp_path, world: str, tau: float | None) -> np.ndarray:
    """Predicted minus SUMO's stop-line crossing times of the first 10 of a 12-vehicle
    queue on lane 1, predicted from the state at the start of the block it is released in."""
    sc = scenario(world)
    driver = sc.driver if tau is None else replace(sc.driver, tau=tau)
    sc = replace(sc, driver=driver, demand=replace(sc.demand, av_share=0.0))
    arrivals = tuple(Arrival(f"1.{i:04d}", 1, 6.0 * i, 60 * i, "hdv", 10.0)
                     for i in range(12))
    ctl = Scripted([Pair.P24] * 6 + [Pair.P13] * 12)
    loop = ControlLoop(sc, 1, 15.0 * 14, tmp_path, arrivals=arrivals, outputs=False)
    obs = loop.reset()
    state = None
    while not loop.done:
        if loop.block == RELEASE_BLOCK:
            f = loop._frame
            state = (loop.time, {v: (f.x[i], f.speed[i]) for i, v in enumerate(f.ids)})
        obs = loop.step_block(ctl.decide(obs))
    res = loop.result("scripted")
    t0, pos = state
    ids = sorted(pos, key=lambda v: -pos[v][0])  # from the front
    d = predict.Discharge.from_driver(sc.driver, sc.geometry.v_max)
    times = predict.grid(t0, 120.0, 0.1)
    light = predict.Light(((t0 - 100.0, t0 + sc.timing.amber),), horizon=1e9)
    line = sc.geometry.control_zone
    traj = predict.approach(times, [pos[v][0] for v in ids], [pos[v][1] for v in ids],
                            [None] * len(ids), light, line, d)
    pred = np.array([predict.crossing_time(times, row, line) for row in traj])
    real = np.array([res.vehicles[v].box_enter for v in ids])
    return (pred - real)[:10]


@pytest.mark.parametrize("world,tau,rmse", [("50av", 1.5, 0.8), ("50av", 5.0, 2.5),
                                            ("paper-50av", None, 0.5)])
def test_newell_fits_sumos_discharge(tmp_path, world, tau, rmse):
    err = discharge_errors(tmp_path, world, tau)
    assert np.sqrt(np.mean(err**2)) < rmse
