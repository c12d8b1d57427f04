"""Long checks kept out of `make test` (run with `make test-slow`)."""

import json
import re

import pytest

from avsignal.config import scenario
from avsignal.runs import simulate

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
