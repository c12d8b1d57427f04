"""A user's net: the delayed loop per signal, its baselines and its run directory, on the
test nets of nets.py in the real SUMO."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from avsignal.cli import main
from avsignal.config import scenario
from avsignal.netrun import setup_of, simulate_net
from nets import corridor, four_arm_protected_left, t_junction

BUILD = {"t": t_junction, "four": four_arm_protected_left, "corridor": corridor}


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    return {k: f(tmp_path_factory.mktemp(k)) for k, f in BUILD.items()}


def _setup(built):
    return setup_of(scenario("50av"), built.net, built.routes)


@pytest.mark.parametrize("name", sorted(BUILD))
def test_every_signal_decides_its_green_phases_and_the_run_is_written(nets, name, tmp_path):
    built = nets[name]
    s = simulate_net(_setup(built), "maxpressure", 1001, 600.0, tmp_path / "run")
    assert s["signals"] == list(built.tl_ids) and s["vehicles_inserted"] > 50
    blocks = pd.read_csv(tmp_path / "run" / "blocks.csv")
    assert len(blocks) == 40 * len(built.tl_ids)  # 600 s of 15 s blocks, per signal
    assert set(blocks["signal"]) == set(built.tl_ids)
    # d_a = 2: the green applied at block k is the one decided at k - 2
    for _, g in blocks.groupby("signal"):
        assert list(g["applied"])[2:] == list(g["decided"])[:-2]
    assert all(v > 0 for v in s["switches"].values()) and s["collisions"] == 0
    # the net's own foes: no two open with neither yielding, the program's yellows, the plan
    assert s["safety"] == {"collisions": 0, "conflicting_green_steps": 0,
                           "amber_violations": 0, "plan_mismatch_steps": 0}
    vehicles = pd.read_csv(tmp_path / "run" / "vehicles.csv")
    assert len(vehicles) == s["vehicles_inserted"]
    assert s["mean_total_delay"] >= s["mean_time_loss"] * len(vehicles) / s[
        "vehicles_scheduled"] - 1e-9
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["setup"]["delay_blocks"] == 2 and cfg["controller"] == "maxpressure"


def test_a_net_run_is_reproducible_and_its_own_program_is_the_fixed_baseline(nets, tmp_path):
    setup = _setup(nets["t"])
    a = simulate_net(setup, "fixed", 1002, 900.0, tmp_path / "a")
    b = simulate_net(setup, "fixed", 1002, 900.0, tmp_path / "b")
    assert {k: v for k, v in a.items() if k != "wall_seconds"} == {
        k: v for k, v in b.items() if k != "wall_seconds"}
    for f in ("blocks.csv", "vehicles.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    assert a["switches"] == {"C": None}  # SUMO ran the net's program: nothing decided
    # the T-junction's program gives its 42 s greens whatever the traffic; delayed
    # max-pressure serves what is there (seed 1001, 1800 s: 42.3 against 125.7 s delay)
    m = simulate_net(setup, "maxpressure", 1002, 900.0, tmp_path / "m")
    assert m["mean_total_delay"] < a["mean_total_delay"]


def test_the_cli_runs_a_users_net_and_refuses_what_it_cannot_read(nets, tmp_path, capsys):
    t = nets["t"]
    base = ["simulate", "--net", str(t.net), "--routes", str(t.routes), "--duration", "150"]
    assert main([*base, "--controller", "maxpressure", "--out", str(tmp_path / "ok")]) == 0
    assert "1 signals, waiting " in capsys.readouterr().out
    for args, message in (
            (["--controller", "cyclic"], "--controller='cyclic': must be one of actuated, "
                                         "dqn, fixed, maxpressure, ppo, qlearning on a "
                                         "user's net"),
            (["--controller", "qlearning"], "--policy='None': must name the policy.json of "
                                            "avsignal train --net"),
            (["--policy", str(t.net)], "is read only by --controller dqn | ppo | qlearning, "
                                       "not fixed"),
            (["--cyclic-best", str(t.net)], "is not read on a user's net"),
            (["--duration", "151"], "--duration=151.0: must be a whole positive multiple"),
    ):
        assert main([*base, *args, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    assert main(["simulate", "--net", str(t.net), "--out", str(tmp_path / "bad")]) == 2
    assert "--routes='None': must be given with --net and --routes" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_the_never_inserted_count_in_the_waiting_and_the_delay(nets, tmp_path):
    # the corridor's flows oversaturate it: vehicles wait for insertion at the run's end
    s = simulate_net(_setup(nets["corridor"]), "fixed", 1001, 900.0, tmp_path / "run")
    v = pd.read_csv(tmp_path / "run" / "vehicles.csv")
    waiting = s["vehicles_never_inserted"]
    assert waiting > 0 and s["vehicles_scheduled"] == len(v) + waiting
    inserted_only = (v["depart_delay"] + v["time_loss"]).mean()
    # the never-inserted's depart delay so far (SUMO's departDelayWaiting) adds to the mean
    held = s["mean_total_delay"] * s["vehicles_scheduled"] - (
        v["depart_delay"] + v["time_loss"]).sum()
    assert held > 0 and s["mean_total_delay"] != pytest.approx(inserted_only)


@pytest.mark.parametrize("field, value, message", [
    ("delay_blocks", -1, "delay_blocks=-1: must be an integer >= 0"),
    ("step", 0.0, "step=0.0: must be a finite number > 0"),
    ("block_steps", 1.5, "block_steps=1.5: must be an integer >= 1"),
    ("control_zone", float("nan"), "control_zone=nan: must be a finite number > 0"),
])
def test_a_bad_net_setup_is_a_config_error(nets, field, value, message):
    import dataclasses

    from avsignal.config import ConfigError

    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        dataclasses.replace(_setup(nets["t"]), **{field: value})
    with pytest.raises(ConfigError, match="routes='nowhere.rou.xml': must be an existing file"):
        dataclasses.replace(_setup(nets["t"]), routes="nowhere.rou.xml")


def test_a_config_toml_names_the_net_in_its_net_table(nets, tmp_path, capsys):
    t = nets["t"]
    toml = t.net.parent / "mine.toml"
    toml.write_text(f'base = "50av"\n[timing]\ndelay_blocks = 1\n[net]\nfile = "{t.net.name}"\n'
                    f'routes = "{t.routes.name}"\n')
    args = ["simulate", "--config", str(toml), "--controller", "maxpressure", "--duration",
            "150", "--out"]
    assert main([*args, str(tmp_path / "run")]) == 0, capsys.readouterr().err
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["setup"]["delay_blocks"] == 1 and cfg["setup"]["net"] == str(t.net)
    toml.write_text('base = "50av"\n[net]\nfile = "x.net.xml"\n')
    assert main([*args, str(tmp_path / "bad")]) == 2
    assert "net={'file': 'x.net.xml'}: must be a table of file = " in capsys.readouterr().err


def test_sumos_actuated_logic_runs_over_the_nets_own_program(nets, tmp_path):
    import xml.etree.ElementTree as ET

    from avsignal.netcontrollers import actuated_program
    from avsignal.netspec import read_signals

    built = nets["four"]
    specs = read_signals(built.net)
    program = actuated_program(specs)
    logics = ET.fromstring(f"<additional>{program.xml}</additional>").findall("tlLogic")
    assert [t.get("id") for t in logics] == [s.tl_id for s in specs]
    for spec, logic in zip(specs, logics):
        assert logic.get("type") == "actuated"
        phases = logic.findall("phase")
        # the program's phases in its order; its greens extended 5..50 s, its
        # transitions kept
        assert [p.get("state") for p in phases] == [p.state for p in spec.phases]
        greens = {g.index for g in spec.greens}
        for i, (p, own) in enumerate(zip(phases, spec.phases)):
            if i in greens:
                assert (p.get("minDur"), p.get("maxDur")) == ("5", "50")
            else:
                assert p.get("minDur") is None and float(p.get("duration")) == own.duration
    setup = _setup(built)
    a = simulate_net(setup, "actuated", 1001, 900.0, tmp_path / "a")
    f = simulate_net(setup, "fixed", 1001, 900.0, tmp_path / "f")
    assert a["switches"] == {tl: None for tl in built.tl_ids} and a["collisions"] == 0
    for run in (a, f):  # SUMO's programs: their own yellows, no plan to differ from
        assert run["safety"]["conflicting_green_steps"] == run["safety"][
            "amber_violations"] == run["safety"]["plan_mismatch_steps"] == 0
    # SUMO ran its actuated logic, not the net's fixed times: the lights differ
    assert (tmp_path / "a" / "vehicles.csv").read_bytes() != (
        tmp_path / "f" / "vehicles.csv").read_bytes()
    assert a["vehicles_inserted"] > 50 and a["mean_total_delay"] != f["mean_total_delay"]
