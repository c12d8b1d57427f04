"""Seeded Poisson demand and its SUMO route file (avsignal.world.demand)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from avsignal.config import Demand, Driver, Geometry, Timing, scenario
from avsignal.world import demand as dm

NET = Path(__file__).resolve().parents[2] / "sumo_net" / "avsignal.net.xml"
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
    from avsignal.world.network import sumo_binary as binary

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


# --- demand that moves: piecewise-linear profiles, a non-homogeneous Poisson process ------
def _fingerprint(arr) -> tuple[int, str]:
    fields = [(a.vehicle, a.lane, a.time, a.step, a.vtype, a.speed) for a in arr]
    return len(arr), hashlib.sha256(repr(fields).encode()).hexdigest()


# Recorded with the code before profiles existed (commit 777ff5f, src/avsignal/demand.py):
# constant-rate demand must stay the same to the bit, so a run made then is the same run now.
BEFORE_PROFILES = [
    ("50av", scenario("50av").demand, Timing(), 3600.0, 1,
     1862, "8ad08abfbd698fffc0c00509523d873d42413dc9b18d88217ab4183fd3f984fa"),
    ("hdv", scenario("hdv").demand, Timing(), 3600.0, 1001,
     1834, "d47e961f44f4dab02235e48ce82a4852ab8db53f71cf021034e59ebead874968"),
    ("asym", Demand(lane_factors=(1.0, 0.3, 1.0, 0.3)), Timing(), 3600.0, 7,
     1182, "2ae8f9f1e8d0b61b8a59c95de2fb9fa39a56d99a2cbdb57cb407e24eb865670a"),
    ("coarse step", Demand(), Timing(step=0.375), 1800.0, 3,
     937, "db81c5746dd73903ccdd770513a9e7eafa0a03030900fb76ada548d15abded9b"),
    ("busy", Demand(rate=3600.0, av_share=0.25), Timing(), 600.0, 2**32 - 1,
     2420, "99d0120b9584f30b547bd16c3d851d2f39b313687f5dbd86d98099b657bc00ae"),
]


@pytest.mark.parametrize("name,demand,timing,duration,seed,count,digest", BEFORE_PROFILES,
                         ids=[c[0] for c in BEFORE_PROFILES])
def test_constant_demand_is_what_it_was_before_profiles(name, demand, timing, duration, seed,
                                                        count, digest):
    arr = dm.generate(demand, timing, duration, np.random.default_rng(seed))
    assert _fingerprint(arr) == (count, digest)
    # a profile that is constant on every lane (any knots, every factor 1) is the same demand
    flat = dataclasses.replace(demand, profile_times=(0.0, 600.0, 1234.5),
                               profile_factors=(1.0,) * 12)
    assert dm.generate(flat, timing, duration, np.random.default_rng(seed)) == arr


def test_the_route_file_of_the_default_scenario_is_byte_identical():
    sc = scenario("50av")
    arr = dm.generate(sc.demand, sc.timing, 3600.0, np.random.default_rng(1))
    text = dm.route_xml(arr, sc.driver, sc.geometry)
    assert hashlib.sha256(text.encode()).hexdigest() == (
        "6e59608d32013fe18d3abce0e7e7c6058610597df5a83af6322125924598fee1")


def test_the_inversion_of_a_constant_profile_is_the_constant_rate_process():
    # same draws, Lambda^-1(s) = 3600 s / rate: the general sampler, not its shortcut
    for seed, rate in ((5, 450.0), (6, 135.0), (7, 3600.0)):
        const = dm.arrival_times(rate, LONG, np.random.default_rng(seed))
        inv = dm.profile_arrival_times((0.0, 977.0), (rate, rate), LONG,
                                       np.random.default_rng(seed))
        assert len(inv) == len(const)
        assert np.max(np.abs(inv - const)) < 1e-6


TIDE = ((0.0, 900.0, 1500.0, 2400.0, 3600.0), (600.0, 0.0, 0.0, 900.0, 300.0))  # [s], [veh/h]


def test_integrated_rate_and_its_inverse():
    times, rates = TIDE
    t = np.array([0.0, 450.0, 900.0, 1200.0, 1500.0, 2400.0, 3600.0, 4000.0])
    big = dm.integrated_rate(times, rates, t)
    # trapezoids: 600 veh/h falling to 0 over 900 s is 75 veh, flat, 900 veh/h from 0 over
    # 900 s 112.5, down to 300 over 1200 s 200; then 300 veh/h
    want = [0.0, 56.25, 75.0, 75.0, 75.0, 187.5, 387.5, 387.5 + 400 / 12]
    assert np.allclose(big, want, rtol=0, atol=1e-9)
    back = dm.invert_integrated_rate(times, rates, big)
    keep = ~np.isin(t, (1200.0, 1500.0))  # Lambda is flat on [900, 1500]: its first time is 900
    assert np.allclose(back[keep], t[keep], atol=1e-9)
    assert np.allclose(back[~keep], 900.0)
    s = np.linspace(0.0, 500.0, 2001)
    assert np.allclose(dm.integrated_rate(times, rates, dm.invert_integrated_rate(times, rates, s)),
                       s, atol=1e-8)
    # a profile that ends at rate 0 reaches no count beyond its total
    assert np.isinf(dm.invert_integrated_rate((0.0, 100.0), (360.0, 0.0), np.array([5.01])))[0]


def test_profile_counts_per_bin_match_the_integrated_rate_over_many_seeds():
    times, rates = TIDE
    edges = np.arange(0.0, 4201.0, 300.0)  # 14 bins of 5 min, the last two past the last knot
    expected = np.diff(dm.integrated_rate(times, rates, edges))
    seeds = 400
    counts = np.array([np.histogram(dm.profile_arrival_times(times, rates, edges[-1],
                                                             np.random.default_rng(s)),
                                    edges)[0] for s in range(seeds)])
    mean = counts.mean(axis=0)
    # Poisson: the mean of 400 counts has sd sqrt(Lambda_bin / 400); 4 sd, or nothing at all
    # in the bins where the rate is 0 (900-1500 s)
    for b, (m, e) in enumerate(zip(mean, expected, strict=True)):
        if e == 0:
            assert counts[:, b].sum() == 0, b
        else:
            assert abs(m - e) < 4 * math.sqrt(e / seeds), (b, m, e)
    busy = expected > 5
    dispersion = counts.var(axis=0, ddof=1)[busy] / expected[busy]  # Poisson: variance = mean
    assert np.all(np.abs(dispersion - 1) < 0.35), dispersion
    # time rescaling: Lambda(t_k) - Lambda(t_k-1) are standard exponential
    t = dm.profile_arrival_times(times, rates, 40 * 3600.0, np.random.default_rng(99))
    gaps = np.diff(dm.integrated_rate(times, rates, t), prepend=0.0)
    assert stats.kstest(gaps, "expon").pvalue > 0.01


def _tidal_demand(**kw) -> Demand:
    return dataclasses.replace(scenario("tidal").demand, **kw)


def test_profiled_demand_is_deterministic_and_a_longer_run_only_appends():
    d = _tidal_demand()
    a, b = arrivals(21, d, 3600.0), arrivals(21, d, 3600.0)
    assert a == b and a != arrivals(22, d, 3600.0)
    assert a == tuple(x for x in arrivals(21, d, 7200.0) if x.time < 3600.0)
    # types and speeds keep their own streams: av_share moves no time or speed
    human = arrivals(21, dataclasses.replace(d, av_share=0.0), 3600.0)
    assert [(x.lane, x.step, x.speed) for x in human] == [(x.lane, x.step, x.speed) for x in a]


def test_profiled_steps_are_the_continuous_times_rounded_up():
    d = _tidal_demand()
    arr = arrivals(3, d, 3600.0)
    for lane, (t_rng, _, _) in dm.streams(np.random.default_rng(3)).items():
        t = dm.profile_arrival_times(d.profile_times, d.lane_rates(lane), 3600.0, t_rng)
        steps = np.array([a.step for a in arr if a.lane == lane])
        assert np.array_equal(steps, dm.to_steps(t, TIMING.step)[: len(steps)])
        assert len(t) - len(steps) <= 1  # at most the last time, rounded up onto 3600 s


def test_a_lanes_profile_leaves_the_other_lanes_alone():
    d = _tidal_demand()
    other = dataclasses.replace(d, profile_factors=d.profile_factors[:1] + (0.0,)
                                + d.profile_factors[2:5] + (3.0,) + d.profile_factors[6:])
    a, b = arrivals(8, d, 3600.0), arrivals(8, other, 3600.0)
    assert [x for x in a if x.lane != 2] == [x for x in b if x.lane != 2]
    assert [x for x in a if x.lane == 2] != [x for x in b if x.lane == 2]


def test_a_zero_rate_segment_gives_no_arrivals():
    # lane 1: 450 veh/h falling to 0 at 600 s, 0 until 1200 s, rising to 450 at 1800 s;
    # lane 2: 0 from 900 s on (held after the last knot); lane 3: 0 throughout
    d = Demand(profile_times=(0.0, 600.0, 900.0, 1200.0, 1800.0),
               profile_factors=(1, 1, 0, 1, 0, 1, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 0, 1))
    for seed in range(20):
        arr = arrivals(seed, d, 3600.0)
        t1 = np.array([a.time for a in arr if a.lane == 1])
        # a time just before 600 s may round up onto 600.0, none is due after it until 1200
        assert not np.any((t1 > 600.0) & (t1 <= 1200.0)), seed
        assert np.all(np.array([a.time for a in arr if a.lane == 2]) <= 900.0)
        assert not any(a.lane == 3 for a in arr)
        assert sum(a.lane == 4 for a in arr) > 0


def test_named_profiles_move_as_described():
    for name in ("tidal", "peak"):
        d = scenario(name).demand
        n = {lane: np.zeros(4) for lane in dm.LANES}
        for seed in range(10):
            for a in arrivals(seed, d, 3600.0):
                n[a.lane][int(a.time // 900)] += 1
        big = {lane: np.diff(dm.integrated_rate(d.profile_times, d.lane_rates(lane),
                                                np.arange(0.0, 3601.0, 900.0))) * 10
               for lane in dm.LANES}
        for lane in dm.LANES:
            assert np.all(np.abs(n[lane] - big[lane]) < 4 * np.sqrt(big[lane])), (name, lane)
    tidal = scenario("tidal").demand
    assert [tidal.lane_rates(j) for j in dm.LANES] == [(150.0, 600.0), (600.0, 150.0)] * 2
    peak = scenario("peak").demand
    assert all(peak.lane_rates(j) == (225.0, 675.0, 225.0) for j in dm.LANES)
    assert float(dm.integrated_rate(peak.profile_times, peak.lane_rates(1), 3600.0)) == 450.0


@pytest.mark.skipif(not NET.exists(), reason=f"{NET} not built yet (make net)")
@pytest.mark.parametrize("base", ["tidal", "paper-tidal"])
def test_sumo_inserts_the_tide_in_both_worlds(tmp_path, base):
    """The tidal hour pressed into 10 min (a TOML on the named scenario), fixed time: the
    route file SUMO ran and SUMO's own insertion times both carry the tide."""
    import pandas as pd

    from avsignal.cli import main

    toml = tmp_path / f"{base}-10min.toml"
    toml.write_text(f'base = "{base}"\n[demand]\nprofile_times = [0.0, 600.0]\n')
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(toml), "--controller", "fixed", "--seed", "1",
                 "--duration", "600", "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())["scenario"]
    assert cfg["driver"]["model"] == ("paper" if base.startswith("paper") else "sumo")
    assert cfg["demand"]["profile_times"] == [0.0, 600.0]
    routes = dm.read_routes(out / "routes.rou.xml")
    v = pd.read_csv(out / "vehicles.csv", dtype={"vehicle": str})
    assert sorted(v.vehicle) == sorted(a.vehicle for a in routes)
    inserted = v[v.depart.notna()]

    def count(times, lanes, first):
        times, lanes = np.asarray(times), np.asarray(lanes)
        window = times < 150.0 if first else times >= 450.0
        return int(np.sum(window & np.isin(lanes, (1, 3)))), int(np.sum(window & np.isin(
            lanes, (2, 4))))

    for times, lanes in (([a.time for a in routes], [a.lane for a in routes]),
                         (inserted.depart, inserted.lane)):
        (early13, early24), (late13, late24) = count(times, lanes, True), count(times, lanes, False)
        assert late13 > 1.5 * early13 and early24 > 1.5 * late24, (early13, late13, early24, late24)
