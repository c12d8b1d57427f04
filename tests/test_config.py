"""Configuration: validation messages, TOML mapping, named scenarios."""

import pytest

from avsignal.config import (
    ConfigError,
    Demand,
    Pair,
    Scenario,
    Timing,
    load_toml,
    scenario,
    scenario_from_dict,
)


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
    ({"timing": {"amber": 15.0}}, "timing.amber=15.0: must be shorter than timing.block"),
    ({"timing": {"delay_blocks": -1}}, "timing.delay_blocks=-1: must be an integer >= 0"),
    ({"timing": {"delay_blocks": 1.5}}, "timing.delay_blocks=1.5: must be an integer"),
    ({"timing": {"initial_pending": [13, 25]}}, "timing.initial_pending[1]=25: must be 13 or 24"),
    ({"timing": {"initial_pending": [13]}}, "timing.initial_pending=[13]: must be empty or"),
    ({"demand": {"av_share": 1.5}}, "demand.av_share=1.5: must be in [0, 1]"),
    ({"demand": {"rate": "fast"}}, "demand.rate='fast': must be a number"),
    ({"demand": {"entry_speed_max": 20.0}}, "demand.entry_speed_max=20.0: must be <="),
    ({"demnd": {}}, "demnd={}: must be a known key; known: name, geometry"),
    ({"driver": {"taux": 1}}, "driver.taux=1: must be a known key; known: model, accel"),
    ({"driver": {"tau": 0}}, "driver.tau=0.0: must be a finite number > 0"),
    ({"base": "cars"}, "scenario='cars': must be one of 50av, hdv"),
    ({"reward": {"weights": [1, 1, 1]}}, "reward.weights=[1, 1, 1]: must be a list of 4"),
    ({"demand": {"lane_factors": [1, -1, 1, 1]}},
     "demand.lane_factors=[1.0, -1.0, 1.0, 1.0]: must be 4 finite numbers >= 0"),
    ({"avs": {"mode": "glossa"}}, "avs.mode='glossa': must be one of planner, idm, glosa"),
    ({"avs": {"glosa_range": 0}}, "avs.glosa_range=0.0: must be a finite number > 0"),
])
def test_bad_values_name_field_value_and_allowed(data, message):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(data)
    assert str(exc.value).startswith(message)
    assert "\n" not in str(exc.value)


def test_a_dataclass_built_in_python_gives_the_same_one_line_error():
    with pytest.raises(ConfigError, match=r"^demand.lane_factors=5: must be 4 finite numbers"):
        Demand(lane_factors=5)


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


def test_configs_are_frozen():
    with pytest.raises(AttributeError):
        Timing().step = 1.0  # type: ignore[misc]
