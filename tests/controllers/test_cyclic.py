"""The cyclic fixed-time baseline: the controller, the pattern search, its best.json."""

import itertools
import json
import subprocess
import sys
from dataclasses import replace

import pandas as pd
import pytest

from avsignal.config import ConfigError, FixedTime, Pair, load_toml, scenario
from avsignal.controllers import make_controller
from avsignal.controllers.cyclic import CyclicController
from avsignal.runs.cyclic_search import (
    EVALUATION_SEEDS,
    SearchFailed,
    canonical,
    label,
    load_best,
    patterns,
    search,
    with_pattern,
)
from avsignal.runs.rundir import simulate
from avsignal.signals.protocol import Observation

P13, P24 = Pair.P13, Pair.P24
ASYM = scenario("asym")


def avsignal(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "avsignal.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def rotations(p):
    return {p[i:] + p[:i] for i in range(len(p))}


# --- the enumeration ---------------------------------------------------------------------
def test_the_enumeration_has_one_pattern_per_cycle_and_alternation_first():
    assert [len(patterns(n)) for n in (2, 3, 4, 5)] == [1, 3, 6, 12]
    assert [label(p) for p in patterns(4)] == [
        "13-24", "13-13-24", "13-24-24", "13-13-13-24", "13-13-24-24", "13-24-24-24"]
    for n in range(2, 7):
        found = patterns(n)
        assert found[0] == (P13, P24)  # strict alternation is always tried
        assert len(set(found)) == len(found)
        for a, b in itertools.combinations(found, 2):  # no rotation of another
            assert b not in rotations(a)
        for p in found:  # none that never switches, none a repetition of a shorter one
            assert set(p) == {P13, P24} and canonical(p) == p
        # complete: every switching pattern up to n blocks is a kept one, rotated or repeated
        for k in range(2, n + 1):
            for p in itertools.product((P13, P24), repeat=k):
                if len(set(p)) == 2:
                    assert canonical(p) in found, p
    assert canonical((P24, P13, P24, P13)) == (P13, P24)
    assert canonical((P24, P13, P13)) == (P13, P13, P24)


# --- the controller ----------------------------------------------------------------------
def obs(block):
    return Observation(block, 15.0 * block, (0, 0, 0, 0), (0, 0, 0, 0), (), None)


def test_the_controller_decides_the_pattern_entry_of_the_block_it_is_for():
    c = CyclicController(2, (13, 13, 24, 24, 24))
    assert c.pattern == (P13, P13, P24, P24, P24) and c.name == "cyclic"
    assert [c.decide(obs(k)) for k in range(8)] == [P24, P24, P24, P13, P13, P24, P24, P24]
    # (13, 24) is strict alternation: the fixed controller with m = 1, at every delay
    for d in (0, 1, 2, 3):
        sc = replace(ASYM, timing=replace(ASYM.timing, delay_blocks=d))
        fixed, cyc = make_controller("fixed", sc), make_controller("cyclic", sc)
        assert [cyc.decide(obs(k)) for k in range(12)] == [fixed.decide(obs(k))
                                                          for k in range(12)]
    assert make_controller("cyclic", with_pattern(ASYM, [24, 13, 13])).pattern == (P24, P13, P13)


@pytest.mark.parametrize("pattern", [
    [13], [13, 13], [24, 24, 24], [13, 25], [12, 24], [14, 24], [13.0, 24], ["13", "24"],
    [True, 24], "13,24", 13, None, [], [13, 24] * 101, [[13], 24]])
def test_bad_patterns_are_one_line_errors(pattern, tmp_path):
    for make in (lambda: FixedTime(pattern=pattern), lambda: CyclicController(2, pattern),
                 lambda: with_pattern(ASYM, pattern)):
        with pytest.raises(ConfigError) as exc:
            make()
        msg = str(exc.value)
        assert msg.startswith("fixed.pattern=") and "\n" not in msg and len(msg) < 400, msg
        assert "each 13 or 24, with both pairs in it" in msg


def test_a_bad_pattern_in_a_toml_is_one_line_on_the_cli(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('base = "asym"\n[fixed]\npattern = [13, 13, 13]\n')
    with pytest.raises(ConfigError, match=r"^fixed\.pattern=\[13, 13, 13\]: must be "):
        load_toml(f)
    res = avsignal("simulate", "--config", f, "--controller", "cyclic", "--out",
                   tmp_path / "run")
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.startswith("avsignal: error: fixed.pattern=[13, 13, 13]: must be ")
    assert res.stderr.count("\n") == 1 and not (tmp_path / "run").exists()
    f.write_text('base = "asym"\n[fixed]\npattern = [13, 24, 24]\n')
    assert load_toml(f).fixed.pattern == (13, 24, 24)


def test_the_controller_replays_the_pattern_exactly_in_sumo(tmp_path):
    pattern = (13, 13, 24, 24, 24)
    simulate(with_pattern(ASYM, pattern), "cyclic", seed=3, duration=300.0,
             out=tmp_path / "c")
    b = pd.read_csv(tmp_path / "c" / "blocks.csv")
    n, d = len(b), ASYM.timing.delay_blocks
    assert n == 20
    assert b["decided"].tolist() == [pattern[(k + d) % 5] for k in range(n)]
    assert b["applied"].tolist() == [13, 24] + [pattern[k % 5] for k in range(d, n)]
    config = json.loads((tmp_path / "c" / "config.json").read_text())
    assert config["controller"] == "cyclic"
    assert config["scenario"]["fixed"]["pattern"] == list(pattern)  # the run says which
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert s["controller"] == "cyclic" and s["safety"]["amber_violations"] == 0
    assert s["safety"]["plan_mismatch_steps"] == 0 and s["safety"]["conflicting_green_steps"] == 0


def test_alternation_is_fixed_time_to_the_bit(tmp_path):
    simulate(ASYM, "fixed", seed=2, duration=150.0, out=tmp_path / "f")
    simulate(ASYM, "cyclic", seed=2, duration=150.0, out=tmp_path / "c")
    for name in ("blocks.csv", "vehicles.csv"):
        assert (tmp_path / "f" / name).read_text() == (tmp_path / "c" / name).read_text()


# --- the search --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    out = tmp_path_factory.mktemp("search") / "asym"
    best = search(ASYM, [1, 2], 300.0, out, max_length=3)
    return out, best


def test_the_search_is_not_worse_than_alternation_on_its_seeds(searched):
    out, best = searched
    table = pd.read_csv(out / "cyclic_search.csv")
    assert len(table) == 3 * 2 and list(table["seed"]) == [1, 2] * 3
    assert list(dict.fromkeys(table["pattern"])) == ["13-24", "13-13-24", "13-24-24"]
    means = table.groupby("pattern")[["eq2_waiting_s", "eq2_delay_s"]].mean()
    on_disk = json.loads((out / "best.json").read_text())
    assert on_disk["schema_version"] == 1 and on_disk["schema"] == "avsignal-cyclic-best"
    assert on_disk["seeds"] == [1, 2] and on_disk["duration"] == 300.0
    assert on_disk["max_length"] == 3 and on_disk["scenario"]["name"] == "asym"
    assert on_disk["scenario"]["fixed"]["pattern"] == on_disk["pattern"]
    p = label(on_disk["pattern"])
    score = on_disk["score"]
    assert score["eq2_waiting_s"] == pytest.approx(means.loc[p, "eq2_waiting_s"])
    assert score["eq2_delay_s"] == pytest.approx(means.loc[p, "eq2_delay_s"])
    # (the csv keeps 9 digits, best.json every one)
    assert score["eq2_waiting_s"] == pytest.approx(means["eq2_waiting_s"].min())
    alternation = on_disk["alternation"]["eq2_waiting_s"]
    assert score["eq2_waiting_s"] <= alternation
    assert min(r["eq2_waiting_s"] for r in on_disk["ranking"]) == score["eq2_waiting_s"]
    assert on_disk["alternation"]["pattern"] == [13, 24]
    assert on_disk["alternation"]["eq2_waiting_s"] == pytest.approx(
        means.loc["13-24", "eq2_waiting_s"])
    assert [r["pattern"] for r in on_disk["ranking"]][0] == on_disk["pattern"]
    assert on_disk["pattern"] == best["pattern"]
    # each row is a run directory of that pattern on that seed (summary.json's scores)
    for row in table.itertuples():
        run = out / row.run
        s = json.loads((run / "summary.json").read_text())
        assert s["seed"] == row.seed and s["eq2_waiting_s"]["all"] == pytest.approx(
            row.eq2_waiting_s)
        cfg = json.loads((run / "config.json").read_text())
        assert label(cfg["scenario"]["fixed"]["pattern"]) == row.pattern
    assert not [f for f in out.iterdir() if f.name.endswith(".tmp")]


def test_a_search_is_replaced_only_with_overwrite_and_reuses_its_runs(searched):
    out, best = searched
    with pytest.raises(ConfigError, match="must be a new or empty directory"):
        search(ASYM, [1, 2], 300.0, out, max_length=3)
    summary = out / "runs" / "13-24" / "seed1" / "summary.json"
    before = summary.stat().st_mtime_ns
    again = search(ASYM, [1, 2], 300.0, out, max_length=3, overwrite=True)
    assert summary.stat().st_mtime_ns == before  # reused, not rerun
    assert again["ranking"] == best["ranking"]


def test_evaluation_seeds_are_refused_before_anything_runs(tmp_path):
    for seeds in ([1, 1003], [1001], list(EVALUATION_SEEDS)):
        with pytest.raises(ConfigError) as exc:
            search(ASYM, seeds, 300.0, tmp_path / "s", max_length=2)
        msg = str(exc.value)
        assert msg.startswith("--seeds=") and "not the evaluation seeds 1001-1005" in msg
        assert "\n" not in msg
    for seeds, match in (([], "1 to 100 seeds"), ([1, 1], "distinct"), ([-1], r"2\^32")):
        with pytest.raises(ConfigError, match=match):
            search(ASYM, seeds, 300.0, tmp_path / "s", max_length=2)
    for kw, match in ((dict(max_length=1), "--max-length=1"), (dict(max_length=11), "11"),
                      (dict(jobs=0), "--jobs=0")):
        with pytest.raises(ConfigError, match=match):
            search(ASYM, [1], 300.0, tmp_path / "s", **{"max_length": 2, **kw})
    with pytest.raises(ConfigError, match="--duration"):
        search(ASYM, [1], 100.0, tmp_path / "s", max_length=2)
    assert not (tmp_path / "s").exists()
    res = avsignal("search-cyclic", "--scenario", "asym", "--seeds", "2", "1005",
                   "--out", tmp_path / "s")
    assert res.returncode == 2 and res.stderr.count("\n") == 1
    assert res.stderr.startswith("avsignal: error: --seeds=[2, 1005]: must be training seeds")
    assert not (tmp_path / "s").exists()


def test_the_best_pattern_is_evaluated_on_held_out_seeds(searched, tmp_path):
    out, best = searched
    res = avsignal("simulate", "--scenario", "asym", "--controller", "cyclic", "--cyclic-best",
                   out / "best.json", "--seed", "1001", "--duration", "150",
                   "--out", tmp_path / "eval")
    assert res.returncode == 0, res.stderr
    pattern = best["pattern"]
    cfg = json.loads((tmp_path / "eval" / "config.json").read_text())
    assert cfg["scenario"]["fixed"]["pattern"] == pattern and cfg["seed"] == 1001
    b = pd.read_csv(tmp_path / "eval" / "blocks.csv")
    assert b["decided"].tolist() == [pattern[(k + 2) % len(pattern)] for k in range(len(b))]
    assert load_best(out / "best.json", ASYM).fixed.pattern == tuple(pattern)


def test_a_best_json_is_read_only_for_its_scenario_and_the_cyclic_controller(searched,
                                                                               tmp_path):
    out, _ = searched
    path = out / "best.json"
    for sc, match in ((scenario("hdv"), "was searched on scenario 'asym', not 'hdv'"),
                      (replace(ASYM, driver=replace(ASYM.driver, tau=1.5)),
                       "another configuration of scenario 'asym'")):
        with pytest.raises(ConfigError, match=match):
            load_best(path, sc)
    data = json.loads(path.read_text())
    for change, match in (({"schema_version": 2}, "schema_version=2"),
                          ({"pattern": [13, 13, 13]}, r"fixed\.pattern=\[13, 13, 13\]"),
                          ({"pattern": [24, 13]}, r"pattern=\[24, 13\] must be its scenario's")):
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**data, **change}))
        with pytest.raises(ConfigError, match=match) as exc:
            load_best(bad, ASYM)
        assert str(exc.value).startswith(f"--cyclic-best={str(bad)!r}: ")
        assert "\n" not in str(exc.value)
    res = avsignal("simulate", "--scenario", "asym", "--controller", "fixed", "--cyclic-best",
                   path, "--out", tmp_path / "f")
    assert res.returncode == 2 and "is read only by --controller cyclic, not fixed" in res.stderr
    assert res.stderr.count("\n") == 1 and not (tmp_path / "f").exists()


def test_ray_gives_the_same_search_and_a_failed_run_writes_no_best(ray_local, tmp_path):
    one = search(ASYM, [1, 2], 60.0, tmp_path / "one", max_length=2)
    two = search(ASYM, [1, 2], 60.0, tmp_path / "two", max_length=2, jobs=2)
    assert one["ranking"] == two["ranking"]
    assert ((tmp_path / "one" / "cyclic_search.csv").read_text()
            == (tmp_path / "two" / "cyclic_search.csv").read_text())
    blocked = tmp_path / "three" / "runs" / "13-24" / "seed2"  # a file where a run goes
    blocked.parent.mkdir(parents=True)
    blocked.write_text("in the way\n")
    with pytest.raises(SearchFailed, match=r"^1 of 2 runs failed \(best.json not written\); "
                       r"the first: 13-24 seed2: .*must be a directory, not a file"):
        search(ASYM, [1, 2], 60.0, tmp_path / "three", max_length=2, jobs=2, overwrite=True)
    assert not (tmp_path / "three" / "best.json").exists()


def test_the_cli_searches_and_prints_the_winner(tmp_path):
    res = avsignal("search-cyclic", "--scenario", "asym", "--seeds", "4", "--duration", "60",
                   "--max-length", "2", "--out", tmp_path / "s", "--no-progress")
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"wrote {tmp_path / 's'}: best 13-24, Eq. 2 waiting ")
    assert json.loads((tmp_path / "s" / "best.json").read_text())["seeds"] == [4]
