"""Seeded Poisson demand and its SUMO route file (avsignal.demand)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from avsignal import demand as dm
from avsignal.config import Demand, Driver, Geometry, Timing, scenario

NET = Path(__file__).resolve().parents[1] / "sumo_net" / "avsignal.net.xml"
TIMING = Timing()
HOURS = 4
LONG = 3600.0 * HOURS  # [s]


def arrivals(seed: int, demand: Demand | None = None, duration: float = 600.0):
    return dm.generate(demand or Demand(), TIMING, duration, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def long_run():
    """Four simulated hours of the 50av demand, seed 1."""
    return arrivals(1, scenario("50av").demand, LONG)


def test_same_seed_same_bytes_different_seed_different_file(tmp_path):
    paths = [tmp_path / name for name in ("a.rou.xml", "b.rou.xml", "c.rou.xml")]
    for path, seed in zip(paths, (7, 7, 8), strict=True):
        dm.write_routes(path, arrivals(seed), Driver(), Geometry())
    a, b, c = (p.read_bytes() for p in paths)
    assert a == b
    assert a != c
    assert sorted(p.name for p in tmp_path.iterdir()) == [p.name for p in paths]  # no temp left


def test_route_file_round_trips(tmp_path):
    arr = arrivals(3)
    dm.write_routes(tmp_path / "r.rou.xml", arr, Driver(), Geometry())
    assert dm.read_routes(tmp_path / "r.rou.xml", TIMING) == arr


def test_route_file_carries_driver_and_geometry(tmp_path):
    driver = Driver(accel=1.25, tau=1.5, min_gap=2.5)
    dm.write_routes(tmp_path / "r.rou.xml", arrivals(3), driver, Geometry(v_max=12.5))
    root = ET.parse(tmp_path / "r.rou.xml").getroot()
    vtypes = {v.get("id"): v.attrib for v in root.iter("vType")}
    assert set(vtypes) == {"av", "hdv"}
    assert vtypes["av"]["color"] != vtypes["hdv"]["color"]
    for v in vtypes.values():
        assert v["carFollowModel"] == "IDM"
        assert float(v["accel"]) == 1.25 and float(v["tau"]) == 1.5 and float(v["minGap"]) == 2.5
        assert float(v["maxSpeed"]) == 12.5 and v["speedFactor"] == "1" and v["speedDev"] == "0"
    assert {r.get("id"): r.get("edges") for r in root.iter("route")} == {
        f"r{j}": f"in{j} out{j}" for j in (1, 2, 3, 4)
    }


def test_av_share_does_not_move_times_or_speeds():
    mixed = arrivals(11, scenario("50av").demand, 1800.0)
    human = arrivals(11, scenario("hdv").demand, 1800.0)
    assert [(a.lane, a.step, a.speed) for a in mixed] == [(a.lane, a.step, a.speed) for a in human]
    assert [a.vehicle for a in mixed] == [a.vehicle for a in human]
    assert {a.vtype for a in human} == {"hdv"}
    assert {a.vtype for a in mixed} == {"av", "hdv"}
    all_av = arrivals(11, dataclasses.replace(Demand(), av_share=1.0), 1800.0)
    assert {a.vtype for a in all_av} == {"av"}


def test_longer_duration_only_appends():
    short, long = arrivals(5, duration=300.0), arrivals(5, duration=900.0)
    assert short == tuple(a for a in long if a.time < 300.0)


def test_rate_zero_gives_nothing():
    assert arrivals(1, dataclasses.replace(Demand(), rate=0.0), LONG) == ()


def test_lane_factors_scale_each_lanes_rate_and_leave_the_others_alone():
    base = arrivals(4, duration=LONG)
    skewed = arrivals(4, dataclasses.replace(Demand(), lane_factors=(1.0, 0.0, 1.0, 0.5)), LONG)
    count = {j: sum(a.lane == j for a in skewed) for j in (1, 2, 3, 4)}
    assert count[2] == 0
    assert [a for a in skewed if a.lane in (1, 3)] == [a for a in base if a.lane in (1, 3)]
    expected = 450.0 * 0.5 * HOURS  # Poisson: sd = sqrt(900) = 30
    assert abs(count[4] - expected) < 4 * math.sqrt(expected)


def test_sorted_ids_steps_and_horizon():
    arr = arrivals(2, duration=300.0)
    assert [(a.step, a.lane) for a in arr] == sorted((a.step, a.lane) for a in arr)
    assert all(0 <= a.time < 300.0 and a.time == round(a.step * TIMING.step, 9) for a in arr)
    for lane in (1, 2, 3, 4):
        ids = [a.vehicle for a in arr if a.lane == lane]
        assert ids == [f"{lane}.{k:04d}" for k in range(len(ids))]


def continuous_times(seed: int, rate: float, duration: float) -> dict[int, np.ndarray]:
    """The unrounded times behind ``generate``, from the documented draw order."""
    lanes = dm.streams(np.random.default_rng(seed))
    return {j: dm.arrival_times(rate, duration, times) for j, (times, _, _) in lanes.items()}


def test_steps_are_the_continuous_times_rounded_up(long_run):
    exact = continuous_times(1, Demand().rate, LONG)
    for lane, t in exact.items():
        steps = np.array([a.step for a in long_run if a.lane == lane])
        t = t[: len(steps)]
        assert np.array_equal(steps, dm.to_steps(t, TIMING.step))
        lag = steps * TIMING.step - t
        assert lag.min() >= -1e-9 and lag.max() < TIMING.step


def test_four_hour_statistics(long_run):
    rate = Demand().rate
    mean = rate * HOURS
    for lane, t in continuous_times(1, rate, LONG).items():
        n = sum(a.lane == lane for a in long_run)
        assert abs(n - mean) < 3 * math.sqrt(mean), (lane, n)
        gaps = np.diff(t, prepend=0.0)
        # The continuous gaps are exponential; generate rounds them up to the 0.1 s grid.
        ks = stats.kstest(gaps, "expon", args=(0.0, 3600.0 / rate))
        assert ks.pvalue > 0.01, (lane, ks)
        # and the gaps generate emits, on the 0.1 s grid (8 s mean: the rounding is small)
        emitted = np.diff([a.time for a in long_run if a.lane == lane], prepend=0.0)
        ks = stats.kstest(emitted, "expon", args=(0.0, 3600.0 / rate))
        assert ks.pvalue > 0.01, (lane, ks)
    n = len(long_run)
    n_av = sum(a.vtype == "av" for a in long_run)
    assert abs(n_av - 0.5 * n) < 3 * math.sqrt(n * 0.25), (n_av, n)
    speeds = np.array([a.speed for a in long_run])
    assert speeds.min() >= 9.0 and speeds.max() <= 11.0
    assert stats.kstest(speeds, "uniform", args=(9.0, 2.0)).pvalue > 0.01


def sumo_binary() -> str:
    from avsignal.network import sumo_binary as binary

    return binary("sumo")


@pytest.mark.skipif(not NET.exists(), reason=f"{NET} not built yet (make net)")
def test_sumo_inserts_every_vehicle_as_written(tmp_path):
    horizon = 300.0
    arr = arrivals(4, scenario("50av").demand, horizon)
    routes, trips = tmp_path / "r.rou.xml", tmp_path / "tripinfo.xml"
    dm.write_routes(routes, arr, Driver(), Geometry())
    subprocess.run(
        [sumo_binary(), "-n", str(NET), "-r", str(routes), "--begin", "0", "--end", str(horizon),
         "--step-length", str(TIMING.step), "--tripinfo-output", str(trips),
         "--tripinfo-output.write-unfinished", "true", "--precision", "6",
         "--no-step-log", "true", "--seed", "1"],
        check=True, capture_output=True,
    )
    by_id = {a.vehicle: a for a in arr}
    infos = list(ET.parse(trips).getroot().iter("tripinfo"))
    assert len(infos) > len(arr) // 2
    for info in infos:
        a = by_id[info.get("id")]
        assert info.get("vType") == a.vtype
        assert abs(float(info.get("departSpeed")) - a.speed) <= 1e-3
        # SUMO may hold a vehicle back (insertion needs an IDM-safe gap), never early.
        assert float(info.get("departDelay")) >= 0
        assert abs(float(info.get("depart")) - float(info.get("departDelay")) - a.time) < 1e-6
    depart = {i.get("id"): float(i.get("depart")) for i in infos}
    for lane in (1, 2, 3, 4):  # each lane inserts first come, first served
        ids = sorted(v for v in depart if by_id[v].lane == lane)
        assert ids == [a.vehicle for a in arr if a.lane == lane][: len(ids)]
        assert ids == sorted(ids, key=depart.__getitem__)
