"""Long checks kept out of `make test` (run with `make test-slow`)."""

import json
import re
from dataclasses import replace

import pytest

from avsignal.config import scenario
from avsignal.learning.training import train
from avsignal.runs.rundir import simulate

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["50av", "hdv"])
def test_a_full_hour_is_reproducible_and_safe(tmp_path, name):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        simulate(scenario(name), "fixed", seed=7, duration=3600.0, out=out)
    for f in ("blocks.csv", "vehicles.csv", "config.json"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    strip = re.compile(rb"<!--.*?-->", re.S)
    assert strip.sub(b"", (a / "tripinfo.xml").read_bytes()) == strip.sub(
        b"", (b / "tripinfo.xml").read_bytes())
    s = json.loads((a / "summary.json").read_text())["safety"]
    assert s["collisions"] == 0 and s["conflicting_green_steps"] == 0
    assert s["amber_violations"] == 0 and s["plan_mismatch_steps"] == 0
    assert s["entered_on_red"] == {"av": 0, "hdv": 0}


def test_the_default_budget_learns_to_beat_alternation_on_asymmetric_demand(tmp_path):
    """The agent learns when alternation is not already the answer: lanes 1 and 3 at the
    full rate, lanes 2 and 4 at 30 %; ~6 min (40 simulated hours of 1 h episodes)."""
    sc = replace(scenario("50av"), name="50av-asym",
                 demand=replace(scenario("50av").demand, lane_factors=(1.0, 0.3, 1.0, 0.3)))
    train(sc, 1, tmp_path / "train", progress=False)
    policy = tmp_path / "train" / "policy.json"
    waiting = {}
    for c in ("qlearning", "fixed"):
        waiting[c] = []
        for seed in (1001, 1002, 1003):
            out = tmp_path / c / str(seed)
            simulate(sc, c, seed, 3600.0, out, policy=policy if c == "qlearning" else None)
            waiting[c].append(json.loads((out / "summary.json").read_text())
                              ["eq2_waiting_s"]["all"])
    assert max(waiting["qlearning"]) < 0.8 * min(waiting["fixed"]), waiting
