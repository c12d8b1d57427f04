"""Configuration: validation messages, TOML mapping, named scenarios, run limits."""

import dataclasses
import enum
import math
import typing
from pathlib import Path

import pytest

from avsignal.config import (
    MAX_ARRIVALS,
    MAX_DURATION,
    ConfigError,
    Demand,
    Pair,
    Scenario,
    Timing,
    load_toml,
    run_blocks,
    scenario,
    scenario_from_dict,
    short,
)

PAPER_CONFIGS = Path(__file__).resolve().parents[1] / "experiments" / "paper"


def test_named_scenarios_carry_the_papers_parameters():
    s = scenario("50av")
    assert s.demand.av_share == 0.5 and scenario("hdv").demand.av_share == 0.0
    assert (s.geometry.control_zone, s.geometry.box, s.geometry.exit_zone) == (400, 30, 400)
    assert s.geometry.v_max == 13 and s.demand.rate == 450 and s.demand.n_max == 100
    assert (s.driver.min_gap, s.driver.tau) == (2.0, 5.0)
    assert (s.timing.block, s.timing.amber, s.timing.delay_blocks) == (15.0, 3.0, 2)
    assert s.timing.block_steps == 150 and s.timing.amber_steps == 30
    assert s.reward.weights == (1.0, 1.0, 1.0, 1.0)


@pytest.mark.parametrize("data,message", [
    ({"timing": {"block": 15.05}}, "timing.block=15.05: must be a whole positive multiple"),
    ({"timing": {"amber": 0.25}}, "timing.amber=0.25: must be a whole positive multiple"),
    ({"timing": {"amber": 10.0, "block": 10.0}},
     "timing.amber=10.0: must be shorter than timing.block"),
    ({"timing": {"delay_blocks": -1}},
     "timing.delay_blocks=-1: must be an integer in [0, 10] blocks"),
    ({"timing": {"delay_blocks": 1.5}}, "timing.delay_blocks=1.5: must be an integer"),
    ({"timing": {"delay_blocks": 2.0}}, "timing.delay_blocks=2.0: must be an integer"),
    ({"timing": {"initial_pending": [13, 25]}}, "timing.initial_pending[1]=25: must be 13 or 24"),
    # a float is refused, not truncated to 13
    ({"timing": {"initial_pending": [13.7, 24]}},
     "timing.initial_pending[0]=13.7: must be 13 or 24"),
    ({"timing": {"initial_pending": [13]}}, "timing.initial_pending=[13]: must be empty or"),
    ({"demand": {"av_share": 1.5}}, "demand.av_share=1.5: must be a finite number in [0, 1]"),
    ({"demand": {"rate": "fast"}}, "demand.rate='fast': must be a finite number in [0, 3600]"),
    ({"demand": {"rate": 1e9}}, "demand.rate=1000000000.0: must be a finite number in [0, 3600]"),
    ({"demand": {"rate": 2000, "lane_factors": [1, 2, 1, 1]}},
     "demand.rate=2000.0: must be at most 3600 veh/h per lane after demand.lane_factors"),
    ({"demand": {"entry_speed_max": 20.0}}, "demand.entry_speed_max=20.0: must be <="),
    # SUMO's --max-num-vehicles is a C int
    ({"demand": {"n_max": 2**40}},
     "demand.n_max=1099511627776: must be an integer in [1, 10000] veh"),
    ({"demnd": {}}, "demnd={}: must be a known key; known: name, geometry"),
    ({"driver": {"taux": 1}}, "driver.taux=1: must be a known key; known: model, accel"),
    ({"driver": {"tau": 0}}, "driver.tau=0: must be a finite number in [0.1, 10] s"),
    # a time gap or a zone length that would make the run meaningless
    ({"driver": {"tau": 1e300}}, "driver.tau=1e+300: must be a finite number in [0.1, 10] s"),
    ({"geometry": {"control_zone": 1e12}},
     "geometry.control_zone=1000000000000.0: must be a finite number in [20, 2000] m"),
    ({"driver": {"decel": 9.5}}, "driver.emergency_decel=9.0: must be >= driver.decel (9.5)"),
    ({"base": "cars"}, "base='cars': must be one of 50av, hdv"),
    ({"base": "av100"}, "base='av100': must be one of 50av, hdv, paper-50av, paper-hdv"),
    ({"base": ["50av"]}, "base=['50av']: must be one of 50av"),
    ({"name": ".."}, "name='..': must be a name of 1-64 letters, digits"),
    ({"name": "../../etc"}, "name='../../etc': must be a name of"),
    ({"name": "a" * 65}, "name='aaaa"),
    ({"reward": {"weights": [1, 1, 1]}}, "reward.weights=[1, 1, 1]: must be a list of 4"),
    ({"demand": {"lane_factors": [1, -1, 1, 1]}},
     "demand.lane_factors=[1, -1, 1, 1]: must be a list of 4 finite numbers in [0, 10]"),
    ({"avs": {"mode": "glossa"}}, "avs.mode='glossa': must be one of planner, idm, glosa"),
    ({"avs": {"glosa_range": 0}}, "avs.glosa_range=0: must be a finite number in [1, 2000] m"),
    ({"avs": {"price_regain": 1}}, "avs.price_regain=1: must be true or false"),
    ({"planner": {"stop_offset": 30.0}, "geometry": {"control_zone": 25.0}},
     "planner.stop_offset=30.0: must be < geometry.control_zone (25.0 m)"),
    ({"qlearning": {"count_edges": [0, 5, 3]}},
     "qlearning.count_edges=[0, 5, 3]: must be increasing integers starting at 0"),
    ({"training": {"blocks": 10**7}},
     "training.blocks=10000000: must be an integer in [1, 200000] blocks"),
    ({"geometry": []}, "geometry=[]: must be a table"),
])
def test_bad_values_name_field_value_and_allowed(data, message):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    assert str(exc.value).startswith(message)
    assert "\n" not in str(exc.value)


def test_a_dataclass_built_in_python_gives_the_same_one_line_error():
    with pytest.raises(ConfigError, match=r"^demand.lane_factors=5: must be a list of 4 finite"):
        Demand(lane_factors=5)
    with pytest.raises(ConfigError, match=r"^geometry=5: must be a Geometry"):
        Scenario(geometry=5)


# --- every field, walked from the dataclasses -------------------------------------------
def _fields():
    """(where, section class, section key, field) for every configuration field."""
    hints = typing.get_type_hints(Scenario)
    for top in dataclasses.fields(Scenario):
        hint = hints[top.name]
        if dataclasses.is_dataclass(hint):
            for f in dataclasses.fields(hint):
                yield f"{top.name}.{f.name}", hint, top.name, f
        else:
            yield top.name, Scenario, None, top


FIELDS = list(_fields())


def _bad_values(cls, f):
    """{kind: [values]}: of the wrong type, non-finite, out of range, from the field's
    annotation and its declared bounds (a number field without bounds fails here)."""
    hint = typing.get_type_hints(cls)[f.name]
    meta, nan, inf = f.metadata, math.nan, math.inf
    if meta.get("keyed"):  # a table of ids to numbers (reward.lane_weights)
        return {"wrong type": [5, "a_0", [["a_0"]], {"": 1.0}, {"a_0": "1"}, {"a_0": True}],
                "non-finite": [{"a_0": nan}, {"a_0": inf}],
                "out of range": [{"a_0": meta["bounds"].hi + 1}, {"a_0": meta["bounds"].lo - 1}]}
    if hint in (float, int) or typing.get_origin(hint) is tuple and typing.get_args(hint)[0] in (
            float, int):
        b = meta["bounds"]  # KeyError: the field declares no range
        high = b.hi * 2 + 1 if hint is not int and typing.get_args(hint)[:1] != (int,) \
            else int(b.hi) + 1
        low = b.lo if b.lo_open else b.lo - 1
    if hint is float:
        return {"wrong type": ["1.5", True, None, [1.0]], "non-finite": [nan, inf, -inf],
                "out of range": [high, low]}
    if hint is int:
        return {"wrong type": [float(f.default), "1", True, None],
                "non-finite": [nan, inf], "out of range": [high, low, 10**5000]}
    if hint is bool:
        return {"wrong type": [1, "true", None], "non-finite": [nan], "out of range": [2]}
    if hint is str:
        return {"wrong type": [5, None, ["50av"]], "non-finite": [nan],
                "out of range": ["..", "a/b", "x" * 65, "", " lead", "tab\tname"]}
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return {"wrong type": [1, None, [hint(list(hint)[0]).value]], "non-finite": [nan],
                "out of range": ["no-such-value", list(hint)[0].value.upper()]}
    assert typing.get_origin(hint) is tuple, f"{cls.__name__}.{f.name}: unhandled {hint}"
    item, default = typing.get_args(hint)[0], list(f.default)
    if item is Pair:  # as long as timing.delay_blocks (2)
        return {"wrong type": [[13.0, 24], ["13", "24"], "13,24", 13],
                "non-finite": [[nan, 24], [inf, 13]], "out of range": [[13, 25], [13, 24, 13]]}
    n = len(default)
    return {"wrong type": ["1,2", 5, [str(x) for x in default] or ["0"],
                           [float(x) + 0.5 for x in default] if item is int else [True] * n],
            "non-finite": [[nan] + default[1:], default[:-1] + [inf]],
            "out of range": [default[:-1] + [high], [low] + default[1:],
                             default[:-1] if item is float else [0] * 17]}


CASES = [(where, cls, section, f, kind, value)
         for where, cls, section, f in FIELDS
         for kind, values in _bad_values(cls, f).items() for value in values]


def test_the_walk_covers_every_field_and_kind():
    sections = {section for _, _, section, _ in FIELDS}
    assert {"geometry", "driver", "demand", "timing", "reward", "fixed", "avs", "planner",
            "qlearning", "deep", "training", None} == sections
    assert len(FIELDS) >= 60
    for where, *_ in FIELDS:
        kinds = {kind for w, _, _, _, kind, _ in CASES if w == where}
        assert kinds == {"wrong type", "non-finite", "out of range"}, where


@pytest.mark.parametrize("where,cls,section,f,kind,value", CASES,
                         ids=[f"{c[0]}-{c[4]}-{i}" for i, c in enumerate(CASES)])
def test_every_field_refuses_wrong_types_non_finite_and_out_of_range(where, cls, section, f,
                                                                     kind, value):
    def check(exc):
        msg = str(exc.value)
        assert msg.startswith((f"{where}=", f"{where}[")), msg
        assert ": must be " in msg and "\n" not in msg and len(msg) < 400, msg

    with pytest.raises(ConfigError) as exc:  # the Python API
        cls(**{f.name: value})
    check(exc)
    data = {f.name: value} if section is None else {section: {f.name: value}}
    with pytest.raises(ConfigError) as exc:  # TOML / config.json
        scenario_from_dict(data)
    check(exc)


def test_every_default_and_every_paper_scenario_is_accepted():
    assert Scenario() == scenario_from_dict(Scenario().to_dict(), base=Scenario())
    for where, _cls, _, f in FIELDS:
        b = f.metadata.get("bounds")
        default = f.default if f.default is not dataclasses.MISSING else None
        if b is not None and default is not None:
            for x in default if isinstance(default, tuple) else (default,):
                assert x in b, where
    tomls = sorted(PAPER_CONFIGS.glob("*.toml"))
    assert tomls
    for path in tomls:
        sc = load_toml(path)
        run_blocks(sc, 3600.0)  # an evaluation hour
        run_blocks(sc, sc.training.episode_blocks * sc.timing.block or 3600.0)
    coarse = load_toml(PAPER_CONFIGS / "paper-50av-coarse.toml")
    assert coarse.timing.step == 0.375 and coarse.timing.block_steps == 40


def test_runs_are_bounded_in_time_and_in_the_demand_built_up_front():
    sc = scenario("50av")
    assert run_blocks(sc, 3600.0) == 240
    with pytest.raises(ConfigError, match=r"^--duration=1000000000000.0: must be at most 604800 s"):
        run_blocks(sc, 1e12)
    with pytest.raises(ConfigError, match=r"^--duration=<an integer of \d+ bits>: must be"):
        run_blocks(sc, 10**400)
    with pytest.raises(ConfigError, match=r"^--duration=inf: must be a whole positive"):
        run_blocks(sc, math.inf)
    busy = Scenario(demand=Demand(rate=3600.0))  # 14,400 veh/h in all
    limit = MAX_ARRIVALS * 3600 // 14_400
    assert run_blocks(busy, limit - limit % 15) > 0
    with pytest.raises(ConfigError, match=rf"^--duration=300000.0: must be at most {limit} s "
                                          r"at 14400 veh/h in all"):
        run_blocks(busy, 300_000.0)
    assert MAX_DURATION == 7 * 86400


def test_messages_stay_short_whatever_the_value():
    assert short(10**5000) == f"<an integer of {(10**5000).bit_length()} bits>"
    assert len(short(list(range(10**5)))) < 80
    nested = []
    for _ in range(900):
        nested = [nested]
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({"reward": {"weights": nested}})
    assert len(str(exc.value)) < 200


def test_toml_maps_onto_the_dataclasses(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('base = "hdv"\nname = "hdv-tau15"\n[driver]\ntau = 1.5\n'
                 '[timing]\ndelay_blocks = 3\ninitial_pending = [24, 13, 24]\n')
    s = load_toml(f)
    assert s.name == "hdv-tau15" and s.demand.av_share == 0.0 and s.driver.tau == 1.5
    assert s.timing.pending_at_start() == (Pair.P24, Pair.P13, Pair.P24)
    assert scenario_from_dict(s.to_dict(), base=Scenario()) == s  # config.json round trip
    (tmp_path / "bad.toml").write_text("[timing\n")
    with pytest.raises(ConfigError, match="--config=.*valid TOML"):
        load_toml(tmp_path / "bad.toml")
    (tmp_path / "huge.toml").write_text(f"[demand]\nn_max = {'9' * 5000}\n")
    with pytest.raises(ConfigError, match=r"--config=.*must be valid TOML \(Exceeds the limit"):
        load_toml(tmp_path / "huge.toml")
    (tmp_path / "big.toml").write_text("#" * (1 << 21))
    with pytest.raises(ConfigError, match=r"must be a readable TOML file of at most 1048576 "):
        load_toml(tmp_path / "big.toml")
    (tmp_path / "my run.toml").write_text("[driver]\ntau = 1.5\n")
    with pytest.raises(ConfigError, match=r"^name='my run': must be .* it is the file's name"):
        load_toml(tmp_path / "my run.toml")


def test_configs_are_frozen():
    with pytest.raises(AttributeError):
        Timing().step = 1.0  # type: ignore[misc]


# --- demand profiles and the named scenarios beyond the paper ------------------------------
@pytest.mark.parametrize("demand,message", [
    ({"profile_times": [60.0, 120.0], "profile_factors": [1] * 8},
     "demand.profile_times=[60.0, 120.0]: must be increasing times [s] starting at 0"),
    ({"profile_times": [0, 600, 600], "profile_factors": [1] * 12},
     "demand.profile_times=[0.0, 600.0, 600.0]: must be increasing times [s] starting at 0"),
    ({"profile_times": [0, 900, 300], "profile_factors": [1] * 12},
     "demand.profile_times=[0.0, 900.0, 300.0]: must be increasing"),
    ({"profile_times": [0, 3600]},
     "demand.profile_factors=[1.0, 1.0, 1.0, 1.0]: must be 4 factors (lanes 1-4) per knot of "
     "demand.profile_times: 8 numbers for its 2 knots"),
    ({"profile_times": [0, 3600], "profile_factors": [1, 1, 1, 1, 1, 1, 1]},
     "demand.profile_factors=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]: must be 4 factors (lanes"),
    ({"profile_times": [0, 3600], "profile_factors": [1, 1, 1, 1, 1, -0.5, 1, 1]},
     "demand.profile_factors=[1, 1, 1, 1, 1, -0.5, 1, 1]: must be a list of 4 to 4000 finite "
     "numbers in [0, 10]"),
    ({"profile_times": [0, 3600], "profile_factors": [1, 1, 1, 1, 1, math.nan, 1, 1]},
     "demand.profile_factors=[1, 1, 1, 1, 1, nan, 1, 1]: must be a list of 4 to 4000 finite"),
    ({"profile_times": [0, math.inf], "profile_factors": [1] * 8},
     "demand.profile_times=[0, inf]: must be a list of 1 to 1000 finite numbers in [0, 604800] s"),
    ({"profile_times": [0, 1e9], "profile_factors": [1] * 8},
     "demand.profile_times=[0, 1000000000.0]: must be a list of 1 to 1000 finite numbers"),
    ({"profile_times": [], "profile_factors": []}, "demand.profile_times=[]: must be a list of"),
    ({"profile_times": list(range(1001)), "profile_factors": [1] * 4004},
     "demand.profile_times=[0, 1, 2, 3, 4, 5, 6, 7, ...]: must be a list of 1 to 1000"),
    ({"profile_times": "0, 3600"}, "demand.profile_times='0, 3600': must be a list of"),
    ({"profile_times": [0, 3600], "profile_factors": [[1, 1, 1, 1], [1, 1, 1, 1]]},
     "demand.profile_factors=[[1, 1, 1, 1], [1, 1, 1, 1]]: must be a list of 4 to 4000 finite"),
    # the busiest lane at the busiest knot is what must stay within one arrival a second
    ({"rate": 600, "profile_times": [0, 3600], "profile_factors": [1, 1, 1, 1, 1, 6.5, 1, 1]},
     "demand.rate=600.0: must be at most 3600 veh/h per lane after demand.lane_factors x "
     "demand.profile_factors (here up to 6.5 x the rate)"),
    ({"rate": 600, "lane_factors": [1, 2, 1, 1], "profile_times": [0, 3600],
      "profile_factors": [1, 1, 1, 1, 1, 3.5, 1, 1]},
     "demand.rate=600.0: must be at most 3600 veh/h per lane after demand.lane_factors x "
     "demand.profile_factors (here up to 7 x the rate)"),
])
def test_bad_profiles_name_field_value_and_allowed(demand, message):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict({"demand": demand})
    assert str(exc.value).startswith(message), str(exc.value)
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 400
    with pytest.raises(ConfigError) as exc:  # the Python API says the same
        Demand(**demand)
    assert str(exc.value).startswith(message)


def test_the_default_profile_is_todays_constant_demand():
    d = Demand()
    assert d.profile_times == (0.0,) and d.profile_factors == (1.0, 1.0, 1.0, 1.0)
    assert not d.varies and d.lane_rates(1) == (450.0,) and d.total_rate == 1800.0
    asym = Demand(lane_factors=(1.0, 0.3, 1.0, 0.3))
    assert asym.total_rate == 450.0 * sum((1.0, 0.3, 1.0, 0.3))  # as before, to the bit
    # a config.json written before profiles existed reads back as the same scenario, so
    # runs.run_is_complete still reuses its run
    old = scenario("50av").to_dict()
    for key in ("profile_times", "profile_factors"):
        del old["demand"][key]
    assert scenario_from_dict(old, base=Scenario()) == scenario("50av")


def test_a_profile_maps_from_toml_and_round_trips(tmp_path):
    f = tmp_path / "tide.toml"
    f.write_text('base = "paper-50av"\n[demand]\nrate = 600.0\n'
                 'profile_times = [0, 1800, 3600]          # [s]\n'
                 'profile_factors = [0.25, 1.0, 0.25, 1.0,  # t = 0: lanes 1-4\n'
                 '                   0.5, 0.5, 0.5, 0.5,\n'
                 '                   1, 0.25, 1, 0.25]\n')
    s = load_toml(f)
    assert s.name == "tide" and s.driver.paper
    d = s.demand
    assert d.profile_times == (0.0, 1800.0, 3600.0) and d.varies
    assert d.lane_rates(1) == (150.0, 300.0, 600.0) and d.lane_rates(2) == (600.0, 300.0, 150.0)
    assert d.total_rate == 1500.0  # the busiest knot
    assert scenario_from_dict(s.to_dict(), base=Scenario()) == s  # config.json round trip
    # the expected arrivals of a run are bounded at the profile's peak
    busy = scenario_from_dict({"demand": {"rate": 3600, "lane_factors": [1, 1, 1, 1],
                                          "profile_times": [0, 60],
                                          "profile_factors": [0.1] * 4 + [1.0] * 4}})
    assert busy.demand.total_rate == 14_400.0
    with pytest.raises(ConfigError, match=r"^--duration=300000.0: must be at most 125000 s"):
        run_blocks(busy, 300_000.0)


def test_named_scenarios_beyond_the_paper_in_both_worlds():
    from avsignal.config import SCENARIOS

    for name in ("asym", "tidal", "peak"):
        sumo, paper = scenario(name), scenario(f"paper-{name}")
        assert (sumo.name, paper.name) == (name, f"paper-{name}")
        assert not sumo.driver.paper and paper.driver.paper
        assert sumo.demand == paper.demand and sumo.demand.av_share == 0.5
        # everything else is the paper's scenario 1 in its world
        assert dataclasses.replace(sumo, name="50av", demand=Demand()) == scenario("50av")
        assert (dataclasses.replace(paper, name="paper-50av", demand=Demand())
                == scenario("paper-50av"))
    assert scenario("asym") == dataclasses.replace(load_toml(PAPER_CONFIGS / "50av-asym.toml"),
                                                   name="asym")
    assert scenario("paper-asym") == dataclasses.replace(
        load_toml(PAPER_CONFIGS / "paper-50av-asym.toml"), name="paper-asym")
    tidal, peak = scenario("tidal").demand, scenario("peak").demand
    assert tidal.lane_rates(1) == tidal.lane_rates(3) == (150.0, 600.0)
    assert tidal.lane_rates(2) == tidal.lane_rates(4) == (600.0, 150.0)
    assert tidal.profile_times == (0.0, 3600.0)
    assert peak.profile_times == (0.0, 1800.0, 3600.0)
    assert all(peak.lane_rates(j) == (225.0, 675.0, 225.0) for j in (1, 2, 3, 4))
    # under alternation a lane of the paper's world passes ~720 veh/h (12 s of ~1800 veh/h
    # green in each 30 s cycle): no lane of any of them asks for more at any time
    for name in ("asym", "tidal", "peak"):
        d = scenario(name).demand
        assert max(max(d.lane_rates(j)) for j in (1, 2, 3, 4)) < 720.0
        run_blocks(scenario(name), 3600.0)
    # the CLI offers every named scenario; old names keep their place
    assert list(SCENARIOS)[:4] == ["50av", "hdv", "paper-50av", "paper-hdv"]
    assert {"asym", "paper-asym", "tidal", "paper-tidal", "peak", "paper-peak"} <= set(SCENARIOS)
