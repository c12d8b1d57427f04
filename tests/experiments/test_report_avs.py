"""The statistics of the report's "AVs in real queues" section, on hand-made tables."""

import math

import numpy as np
import pandas as pd
import pytest
from experiments.report import avs

from avsignal.config import NAME_PATTERN
from experiments import paper

NAN = math.nan


def _vehicles(new_columns: bool = True) -> pd.DataFrame:
    """Six vehicles: two AVs and three HDVs inserted, one HDV never inserted."""
    v = pd.DataFrame({
        "vtype": ["av", "av", "hdv", "hdv", "hdv", "hdv"],
        "depart": [0.0, 1.0, 2.0, 3.0, 4.0, NAN],
        "box_enter": [30.0, 31.0, 32.0, 33.0, NAN, NAN],
        "arrival": [60.0, NAN, 62.0, 63.0, NAN, NAN],  # the second AV is past the line only
        "fuel": [40.0, 35.0, 50.0, 60.0, 9.0, NAN],  # trip so far (NaN: never inserted)
        "co2": [120.0, 100.0, 150.0, 180.0, 30.0, NAN],
        "u2_cz": [1.0, 3.0, 10.0, 20.0, 5.0, NAN],
        "emergency_braking_events": [1, 0, 2, 0, 1, 0],
        "entered_on_red": [False, True, False, False, False, False],
    })
    if new_columns:
        v["fuel_cz"] = [20.0, 22.0, 25.0, 35.0, NAN, NAN]  # NaN until past the line
        v["co2_cz"] = [60.0, 66.0, 75.0, 105.0, NAN, NAN]
        v["stops"] = [0, 1, 1, 3, 2, 0]
        v["leader_vtype"] = ["", "av", "av", "hdv", "hdv", "hdv"]
        v["leader_vtype"] = v["leader_vtype"].replace("", NAN)  # as read_csv reads ""
    return v


def test_vehicle_means_count_only_complete_values_of_their_domain():
    v = _vehicles()
    assert avs.vehicle_mean(v, "fuel", "av") == 40.0  # completed trips only
    assert avs.vehicle_mean(v, "fuel", "hdv") == 55.0
    assert avs.vehicle_mean(v, "fuel_cz", "av") == 21.0  # past the line
    assert avs.vehicle_mean(v, "u2_cz", "hdv") == 15.0
    assert avs.vehicle_mean(v, "stops") == pytest.approx(4 / 3)  # completed trips
    assert avs.vehicle_mean(v, "stops", "hdv") == 2.0
    assert avs.vehicle_mean(v, "fuel", "hdv", leader="av") == 50.0
    assert avs.vehicle_mean(v, "u2_cz", "hdv", leader="hdv") == 20.0
    old = _vehicles(new_columns=False)
    assert math.isnan(avs.vehicle_mean(old, "fuel_cz", "av"))
    assert math.isnan(avs.vehicle_mean(old, "fuel", "hdv", leader="av"))
    assert math.isnan(avs.vehicle_mean(v[v["vtype"] == "hdv"], "fuel", "av"))


def test_saving_is_the_avs_percentage_below_the_hdvs():
    assert avs.saving(45.0, 50.0) == pytest.approx(10.0)
    assert avs.saving(55.0, 50.0) == pytest.approx(-10.0)
    assert math.isnan(avs.saving(NAN, 50.0))  # no AVs
    assert math.isnan(avs.saving(45.0, NAN))  # no HDVs (100 % AVs)
    assert math.isnan(avs.saving(45.0, 0.0))


def test_run_stats_by_vtype_and_counts():
    s = avs.run_stats(_vehicles())
    assert s["saving"] == pytest.approx(100 * (1 - 40 / 55))
    assert s["saving_cz"] == pytest.approx(100 * (1 - 21 / 30))
    assert s["co2_av"] == 120.0 and s["co2_cz_hdv"] == 90.0
    assert (s["emergency_braking_av"], s["emergency_braking_hdv"]) == (1, 3)
    assert (s["red_entries_av"], s["red_entries_hdv"]) == (1, 0)
    assert s["fuel_hdv_behind_av"] == 50.0 and s["fuel_hdv_behind_hdv"] == 60.0
    assert all(s[f"has_{c}"] for c in avs.NEW_COLUMNS)
    old = avs.run_stats(_vehicles(new_columns=False))
    assert not any(old[f"has_{c}"] for c in avs.NEW_COLUMNS)
    assert math.isnan(old["saving_cz"]) and math.isnan(old["stops"])
    assert old["saving"] == s["saving"]


def _seeds(saving_all, waiting_all, waiting_leaders, collisions=None) -> pd.DataFrame:
    """A seed frame for the decision's cell (DECISION) and one more SUMO-world cell."""
    world, share = avs.DECISION
    rows = []
    for i, seed in enumerate((1003, 1001, 1002)):  # out of order: pairing is by seed
        for behaviour, waiting in (("all", waiting_all[i]), ("leaders", waiting_leaders[i])):
            rows.append({"world": world, "share": share, "behaviour": behaviour, "seed": seed,
                         "saving": saving_all[i] if behaviour == "all" else 0.0,
                         "fuel_av": 45.0, "fuel_hdv": 50.0, "waiting": waiting,
                         "emergency_braking_av": 0, "red_entries_av": 0, "collisions": 0})
    for seed in (1001, 1002, 1003):
        rows.append({"world": "tau5", "share": 1.0, "behaviour": "all", "seed": seed,
                     "saving": NAN, "fuel_av": 45.0, "fuel_hdv": NAN, "waiting": 100.0,
                     "emergency_braking_av": 0, "red_entries_av": 0,
                     "collisions": (collisions or {}).get(seed, 0)})
        rows.append({"world": "paper", "share": 1.0, "behaviour": "all", "seed": seed,
                     "saving": NAN, "fuel_av": 45.0, "fuel_hdv": NAN, "waiting": 100.0,
                     "emergency_braking_av": 7, "red_entries_av": 0, "collisions": 0})
    return pd.DataFrame(rows)


def test_decision_met_with_its_numbers():
    d = avs.decision(_seeds([12.0, 11.0, 8.0], [101.5, 103.0, 99.0], [100.0] * 3),
                            ["tau1.5", "tau5"])
    assert d["fuel"]["mean"] == pytest.approx(31 / 3)
    assert d["fuel"]["half"] == pytest.approx(5.171145, abs=1e-5)  # t(0.975, 2) s / sqrt(3)
    assert (d["fuel"]["n_met"], d["fuel"]["n"], d["fuel"]["ok"]) == (2, 3, True)
    assert d["waiting"]["mean"] == pytest.approx((1.015 + 1.03 + 0.99) / 3)
    assert d["waiting"]["half"] == pytest.approx(0.0501976, abs=1e-6)
    assert (d["waiting"]["n_met"], d["waiting"]["ok"]) == (2, True)
    # the paper's world's 21 emergency-braking events are not SUMO's world's
    assert d["safety"]["ok"] is True and d["safety"]["shares"] == [0.5, 1.0]
    assert d["ok"] is True


def test_decision_not_met_on_any_part():
    fuel = avs.decision(_seeds([12.0, 9.0, 8.0], [100.0] * 3, [100.0] * 3),
                               ["tau1.5", "tau5"])
    assert fuel["fuel"]["mean"] == pytest.approx(29 / 3) and fuel["ok"] is False
    wait = avs.decision(_seeds([12.0] * 3, [103.0, 102.5, 101.0], [100.0] * 3),
                               ["tau1.5", "tau5"])
    assert wait["waiting"]["mean"] == pytest.approx(1.0216667) and wait["ok"] is False
    assert wait["waiting"]["n_met"] == 1
    crash = avs.decision(_seeds([12.0] * 3, [100.0] * 3, [100.0] * 3, {1002: 1}),
                                ["tau1.5", "tau5"])
    assert crash["safety"]["ok"] is False and crash["ok"] is False
    assert int(crash["safety"]["counts"].loc[("tau5", 1.0), "collisions"]) == 1
    text = avs.decision_text(crash, {"tau1.5": "T15", "tau5": "T5", "paper": "P"})
    assert "T5 at 100 %: 0 AV emergency braking, 0 AV red entries, 1 collisions" in text
    assert text.count("**not met**") == 1 and text.count("**met**") == 2


def test_decision_without_its_cell_is_undecided():
    seeds = _seeds([12.0] * 3, [100.0] * 3, [100.0] * 3)
    d = avs.decision(seeds[seeds["world"] != avs.DECISION[0]], ["tau5"])
    assert d["fuel"]["ok"] is None and d["waiting"]["ok"] is None and d["ok"] is None


def test_paired_ratio_pairs_by_seed():
    seeds = _seeds([10.0] * 3, [110.0, 120.0, 130.0], [100.0, 100.0, 200.0])
    r = avs.paired_ratio(seeds, *avs.DECISION, "all", "leaders", "waiting")
    assert list(r["ratios"].index) == [1001, 1002, 1003]
    assert list(r["ratios"]) == pytest.approx([1.2, 0.65, 1.1])  # seeds 1001, 1002, 1003
    assert r["mean"] == pytest.approx(2.95 / 3) and r["n"] == 3


def test_identical_arms():
    seeds = _seeds([10.0] * 3, [100.0] * 3, [100.0] * 3).assign(fuel_av=45.0, fuel_hdv=50.0)
    assert avs.identical_arms(seeds, "all", "leaders")
    seeds.loc[(seeds["behaviour"] == "all") & (seeds["seed"] == 1002), "waiting"] = 100.5
    assert not avs.identical_arms(seeds, "all", "leaders")
    assert not avs.identical_arms(seeds, "glosa", "leaders")  # nothing shared


def test_cells_print_ci_sums_and_na_for_missing_columns():
    r = pd.DataFrame({"x": [1.0, 2.0, 3.0], "n": [0, 2, 1], "has_stops": [True, False, True]})
    assert avs.cell_value(r, "x", 1, None) == "2.0 ± 2.5"  # t(0.975, 2) / sqrt(3)
    assert avs.cell_value(r, "n", 0, None, total=True) == "3"
    assert avs.cell_value(r, "x", 1, "stops") == "n/a"
    seeds = pd.DataFrame({"world": ["w"] * 2, "share": [0.25] * 2, "behaviour": ["all"] * 2,
                          "x": [1.0, 3.0], "has_stops": [True, True]})
    table = avs.grid_table(seeds, [("x", "X", 1, "stops")], {"w": "World"})
    assert table.splitlines()[2] == "| World | 25 % | all | 2.0 ± 12.7 |"


def test_seed_frame_reads_each_run_and_its_reference(tmp_path):
    cell = paper.AVCell("tau5", 0.5, "all", "avs-x", "hdv-x", True)
    rows = []
    for study, seed, v in (("avs-x", 1001, _vehicles()), ("avs-x", 1002,
                                                         _vehicles(new_columns=False)),
                           ("hdv-x", 1001, None), ("hdv-x", 1002, None)):
        d = tmp_path / study / str(seed)
        d.mkdir(parents=True)
        if v is not None:
            v.to_csv(d / "vehicles.csv", index=False)
        rows.append({"study": study, "controller": "fixed", "seed": seed, "dir": str(d),
                     "waiting [s]": 10.0 * seed, "delay [s]": 1.0, "throughput [veh/h]": 2.0,
                     "collisions": 0, "HDV fuel [g]": 80.0 if seed == 1001 else 40.0})
    s = avs.seed_frame(pd.DataFrame(rows), [cell])
    assert list(s["seed"]) == [1001, 1002] and list(s["waiting"]) == [10010.0, 10020.0]
    assert list(s["has_stops"]) == [True, False]  # the old run keeps its missing columns
    assert list(s["saving_reference"]) == pytest.approx([50.0, 0.0])  # AV fuel 40 g


def test_figure_is_a_png_written_atomically(tmp_path):
    seeds = pd.DataFrame({"world": ["a"] * 4 + ["b"] * 2, "behaviour": ["leaders", "all"] * 3,
                          "share": [0.5, 0.5, 0.5, 0.5, 1.0, 1.0],
                          "saving": [1.0, 12.0, 3.0, 14.0, NAN, NAN]})
    name = avs.saving_figure(seeds, {"a": "A", "b": "B"}, tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary file left
    assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- the grid in experiments/paper.py -------------------------------------------------------
def test_the_full_grid_and_its_names():
    cells = paper.av_cells(paper.FULL.av_shares)
    assert len(cells) == 4 * (3 * 2 + 2)  # shares x (worlds x leaders/all + SUMO's x glosa)
    assert not [c for c in cells if c.world == "paper" and c.behaviour == "glosa"]
    reused = {c.study: (c.world, c.share, c.behaviour) for c in cells if not c.own}
    assert reused == {"50av": ("tau5", 0.5, "leaders"),
                      "50av-tau1.5": ("tau1.5", 0.5, "leaders"),
                      "paper-50av": ("paper", 0.5, "leaders")}
    own = paper.av_studies(paper.FULL.av_shares)
    assert len(own) == 29 and len({s.name for s in own}) == 29
    assert all(NAME_PATTERN.fullmatch(s.name) for s in own)
    assert {"avs-tau5-share25-all", "avs-paper-share100-leaders",
            "avs-tau1.5-share75-glosa"} <= {s.name for s in own}
    assert len(paper.av_studies(paper.QUICK.av_shares)) == 5  # share 0.5 only


def test_a_grid_study_is_its_base_with_the_overrides():
    study = next(s for s in paper.av_studies((0.25,)) if s.name == "avs-tau1.5-share25-all")
    sc = paper.scenario_for(study, paper.FULL)
    base = paper.scenario_for(next(s for s in paper.STUDIES if s.name == "50av-tau1.5"),
                              paper.FULL)
    assert sc.name == study.name and sc.demand.av_share == 0.25
    assert sc.avs.planning.value == "all" and sc.driver.tau == base.driver.tau
    from dataclasses import replace
    assert sc == replace(base, name=sc.name, demand=replace(base.demand, av_share=0.25),
                         avs=replace(base.avs, planning=sc.avs.planning,
                                     follow_time_gap=2.0))  # paper.AV_FOLLOW["tau1.5"]
    glosa = next(s for s in paper.av_studies((1.0,)) if s.name == "avs-tau5-share100-glosa")
    assert paper.scenario_for(glosa, paper.QUICK).avs.mode.value == "glosa"


def test_existing_studies_are_unchanged():
    from avsignal.config import load_toml

    for s in paper.STUDIES:
        assert paper.scenario_for(s, paper.FULL) == load_toml(paper.CONFIGS / f"{s.name}.toml")
    assert paper.studies_for(paper.FULL)[:len(paper.STUDIES)] == paper.STUDIES
    assert np.isclose(sorted(paper.FULL.av_shares), [0.25, 0.5, 0.75, 1.0]).all()
