"""AVs on a user's net: the fleet per signal, pure (a real planner, no SUMO); then on the
T-junction of nets.py in the real SUMO."""

from __future__ import annotations

import math

import pytest

from avsignal.config import AVs, ConfigError, PlannerConfig, scenario, scenario_from_dict
from avsignal.fleet import Mode
from avsignal.netavs import Approach, NetAVs, Window, green_links, longest_transition
from avsignal.netspec import GreenPhase, Link, ProgramPhase, SignalSpec, is_green_state
from avsignal.planner import PlanKind

INF = math.inf

# a 3-link signal: link 0 green in both greens (a free right turn), 1 and 2 alternate;
# its own yellows between the greens: 3 + 2 s one way, 3 s the other
PHASES = (ProgramPhase("GGr", 20.0), ProgramPhase("Gyr", 3.0), ProgramPhase("Gyr", 2.0),
          ProgramPhase("GrG", 20.0), ProgramPhase("Gry", 3.0))


def _spec() -> SignalSpec:
    greens = tuple(GreenPhase(i, p.state, p.duration) for i, p in enumerate(PHASES)
                   if is_green_state(p.state))
    links = tuple(Link(i, f"in{i}_0", f"out{i}_0") for i in range(3))
    return SignalSpec("X", "0", 3, greens, links, tuple(k.from_lane for k in links),
                      (300.0,) * 3, PHASES, (13.89,) * 3)


def _avs(delay_blocks: int = 2) -> NetAVs:
    return NetAVs([_spec()], AVs(), PlannerConfig(), 400.0, 15.0, delay_blocks, 3.0,
                  {"X": 13.89})


def test_the_links_of_a_green_and_the_longest_transition():
    spec = _spec()
    assert green_links(spec, 0) == {0, 1} and green_links(spec, 1) == {0, 2}
    # 0 -> 1 runs both yellows (5 s); 1 -> 0 one (3 s)
    assert longest_transition(spec, 3.0) == 5.0


def test_an_av_plans_for_the_first_green_of_its_link_it_can_reach():
    avs = _avs()
    fleet = avs.fleets["X"]
    # the planner's T_alert is the longest transition, its v_max the lowest lane limit
    assert fleet.planner.T_alert == 5.0 and fleet.planner.v_max == 13.89
    # announced at t_k = 15 s, block k: greens 0, 1, 1 for blocks k .. k + 2, after green 0
    approaching = [Approach("stay", 0, 100.0, 12.0, INF), Approach("turns", 2, 100.0, 12.0, INF),
                   Approach("stops", 1, 300.0, 12.0, INF)]
    avs.announce("X", 15.0, committed=(0, 1, 1), before=0, approaching=approaching)
    st = fleet.avs
    assert st["stay"].mode is Mode.GREEN and st["turns"].mode is Mode.GREEN
    # link 0 is green all along: it cruises through (100 m at 12 m/s)
    assert st["stay"].plan.t_cross == pytest.approx(15.0 + 100.0 / 12.0, abs=0.2)
    # link 2 turns green at block k + 1: its window opens after the 5 s transition
    assert st["turns"].plan.t_cross >= 15.0 + 15.0 + 5.0
    # link 1's green (block k) ends before the AV 300 m away can cross (less the 3 s end
    # margin), and it would reach the line within the horizon, on red: it stops
    assert st["stops"].mode is Mode.RED and st["stops"].plan.kind is PlanKind.P2
    assert [w for w in fleet.windows[1]] == [Window(0, 1, False)]
    assert fleet.windows[2] == (Window(1, 2, True),) and fleet.windows[0] == (Window(0, 3, False),)


def test_an_av_that_cannot_cross_within_the_horizon_has_no_plan():
    avs = _avs(delay_blocks=0)  # the horizon is the current block
    avs.announce("X", 15.0, committed=(1,), before=0, approaching=[
        Approach("far", 2, 300.0, 12.0, INF), Approach("near", 2, 50.0, 12.0, INF)])
    st = avs.fleets["X"].avs
    assert st["far"].mode is Mode.FREE and st["far"].plan is None  # SUMO drives it
    assert st["near"].mode is Mode.GREEN
    # the red guard's light: link 2 is red in the transition, green after it, red beyond
    light = avs.fleets["X"].light
    assert (light(2, 16.0), light(2, 21.0), light(2, 31.0), light(1, 21.0)) == (
        "r", "G", "r", "r")


def test_an_av_joins_holds_its_speed_and_is_handed_back_past_the_line():
    avs = _avs()
    a = Approach("a", 1, 250.0, 11.0, INF)
    assert avs.speeds("X", 0.1, {"a": a}, 0.1) == {"a": 11.0}  # entered mid-block: holds
    avs.announce("X", 15.0, committed=(0, 0, 0), before=0, approaching=[a])
    v = avs.speeds("X", 15.1, {"a": Approach("a", 1, 240.0, 11.0, INF)}, 0.1)["a"]
    assert 0.0 <= v <= 13.89
    # gone from the signal's lanes (past its line): back to SUMO, and it stays so
    assert avs.speeds("X", 15.2, {}, 0.1) == {"a": -1.0}
    assert avs.fleets["X"].avs["a"].mode is Mode.CROSSED and avs.speeds("X", 15.3, {}, 0.1) == {}
    s = avs.summary()
    assert s["av_approaches"] == 1 and s["av_planned"] == 1 and s["av_plans"] == 1


def test_an_av_let_go_at_an_announcement_is_handed_back_to_sumo():
    avs = _avs()
    a = Approach("a", 1, 250.0, 11.0, INF)
    assert avs.speeds("X", 0.1, {"a": a}, 0.1) == {"a": 11.0}  # holds its entry speed
    # at the announcement it is a follower (within d_follow of its leader): FREE, so the
    # speed SUMO was given is taken back once, then it is left alone
    avs.announce("X", 15.0, committed=(0, 0, 0), before=0,
                 approaching=[Approach("a", 1, 240.0, 11.0, 3.0)])
    assert avs.fleets["X"].avs["a"].mode is Mode.FREE
    follower = {"a": Approach("a", 1, 239.0, 11.0, 3.0)}
    assert avs.speeds("X", 15.1, follower, 0.1) == {"a": -1.0}
    assert avs.speeds("X", 15.2, follower, 0.1) == {}


def test_a_transition_longer_than_the_block_is_refused():
    with pytest.raises(ConfigError, match="signal 'X': its longest transition between greens "
                                          r"\(5 s\) must be shorter than the block \(5 s\)"):
        NetAVs([_spec()], AVs(), PlannerConfig(), 400.0, 5.0, 2, 3.0, {"X": 13.89})


# --- in the real SUMO ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def t_net(tmp_path_factory):
    from nets import t_junction

    return t_junction(tmp_path_factory.mktemp("t"))


def test_avs_plan_on_a_users_net_and_the_run_repeats(t_net, tmp_path):
    from avsignal.netrun import setup_of, simulate_net

    setup = setup_of(scenario("50av"), t_net.net, t_net.routes, ("av",))
    a = simulate_net(setup, "maxpressure", 1001, 600.0, tmp_path / "a")
    b = simulate_net(setup, "maxpressure", 1001, 600.0, tmp_path / "b")
    assert (tmp_path / "a" / "vehicles.csv").read_bytes() == (
        tmp_path / "b" / "vehicles.csv").read_bytes()
    assert {k: v for k, v in a.items() if k != "wall_seconds"} == {
        k: v for k, v in b.items() if k != "wall_seconds"}
    assert a["av_types"] == ["av"] and a["av_approaches"] > 10 and a["collisions"] == 0
    assert 0 < a["av_planned"] <= a["av_approaches"] and a["av_solver_failed"] == 0
    # the same traffic without AVs planning: other trajectories, the same vehicles
    plain = simulate_net(setup_of(scenario("50av"), t_net.net, t_net.routes), "maxpressure",
                         1001, 600.0, tmp_path / "c")
    assert "av_plans" not in plain and plain["vehicles_scheduled"] == a["vehicles_scheduled"]
    assert (tmp_path / "c" / "vehicles.csv").read_bytes() != (
        tmp_path / "a" / "vehicles.csv").read_bytes()
    # under a program SUMO runs nothing is announced: the AVs drive as SUMO drives them
    program = simulate_net(setup, "program", 1001, 150.0, tmp_path / "p")
    assert "av_plans" not in program


def test_fixed_is_announced_to_the_avs_on_a_users_net(t_net, tmp_path):
    from avsignal.netrun import setup_of, simulate_net

    setup = setup_of(scenario("50av"), t_net.net, t_net.routes, ("av",))
    fixed = simulate_net(setup, "fixed", 1001, 600.0, tmp_path / "f")
    # its decisions reach the AV fleet, which plans on them as on any decided plan
    assert fixed["av_approaches"] > 10 and 0 < fixed["av_planned"] <= fixed["av_approaches"]
    assert fixed["av_solver_failed"] == 0 and fixed["collisions"] == 0
    program = simulate_net(setup, "program", 1001, 600.0, tmp_path / "p")
    assert "av_planned" not in program


@pytest.mark.parametrize("change, message", [
    ({"avs": {"planning": "all"}}, "avs.planning='all': must be leaders on a user's net"),
    ({"avs": {"v2i_loss": 0.1}}, "avs.v2i_loss=0.1: must be 0 on a user's net"),
    ({"driver": {"model": "paper"}}, "driver.model='paper': must be sumo on a user's net"),
])
def test_what_a_users_net_does_not_run_is_refused(t_net, change, message):
    from avsignal.netrun import setup_of

    sc = scenario_from_dict(change, base=scenario("50av"))
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        setup_of(sc, t_net.net, t_net.routes, ("av",))


def test_the_cli_and_the_toml_name_the_av_types(t_net, tmp_path, capsys):
    import json

    from avsignal.cli import main

    toml = t_net.net.parent / "avs.toml"
    toml.write_text(f'base = "50av"\n[net]\nfile = "{t_net.net.name}"\n'
                    f'routes = "{t_net.routes.name}"\nav_types = ["av"]\n')
    args = ["simulate", "--controller", "maxpressure", "--duration", "150", "--out"]
    assert main([*args, str(tmp_path / "toml"), "--config", str(toml)]) == 0
    assert main([*args, str(tmp_path / "cli"), "--net", str(t_net.net), "--routes",
                 str(t_net.routes), "--av-type", "av"]) == 0
    for run in ("toml", "cli"):
        s = json.loads((tmp_path / run / "summary.json").read_text())
        assert s["av_types"] == ["av"] and s["av_approaches"] > 0
    toml.write_text(f'base = "50av"\n[net]\nfile = "{t_net.net.name}"\n'
                    f'routes = "{t_net.routes.name}"\nav_types = "av"\n')
    capsys.readouterr()
    assert main([*args, str(tmp_path / "bad"), "--config", str(toml)]) == 2
    err = capsys.readouterr().err
    assert "net.av_types='av': must be a list of vType ids" in err and err.count("\n") == 1
    # the built-in net's AVs are the scenario's: --av-type there is refused, not ignored
    assert main(["simulate", "--duration", "150", "--av-type", "av", "--out",
                 str(tmp_path / "builtin")]) == 2
    err = capsys.readouterr().err
    assert "--av-type='av': is read only on a user's net" in err and err.count("\n") == 1
