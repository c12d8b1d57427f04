"""AVs on a user's net: the fleet per signal, pure (a real planner, no SUMO); then on the
T-junction of nets.py in the real SUMO."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from avsignal.avs.fleet import Mode
from avsignal.avs.netavs import Approach, NetAVs, Window, green_links, longest_transition
from avsignal.avs.planner import PlanKind
from avsignal.config import AVs, ConfigError, PlannerConfig, scenario, scenario_from_dict
from avsignal.signals.netspec import GreenPhase, Link, ProgramPhase, SignalSpec, is_green_state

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


def _avs(delay_blocks: int = 2, avs: AVs | None = None) -> NetAVs:
    return NetAVs([_spec()], avs or AVs(), PlannerConfig(), 400.0, 15.0, delay_blocks, 3.0,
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


def test_a_late_broadcast_is_planned_from_its_arrival_and_the_guard_reads_the_commit():
    avs = _avs()
    fleet = avs.fleets["X"]
    # block k at t_k = 15 s commits link 2 green in block k only (green 1, then 0, 0)
    windows = avs.commit("X", 15.0, committed=(1, 0, 0), before=1)
    # the guard reads the commit at once; the AVs plan against what they heard (nothing)
    assert fleet.light(2, 20.0) == "G" and fleet.windows == {}
    # heard 10 s late, 100 m before the line: from t_k it could cross in block k
    # (7.2 s at v_max), from its arrival not (block k ends, less the 3 s margin, at 27 s);
    # it would reach the line within the horizon, on red: it stops there
    avs.hear("X", 15.0, windows, [Approach("late", 2, 100.0, 12.0, INF)], t_now=25.0)
    st = fleet.avs["late"]
    assert st.mode is Mode.RED and st.plan.kind is PlanKind.P2 and st.plan.t0 == 25.0
    # heard in time, the same AV crosses in block k
    avs.hear("X", 15.0, windows, [Approach("now", 2, 100.0, 12.0, INF)])
    assert fleet.avs["now"].mode is Mode.GREEN and fleet.avs["now"].plan.t0 == 15.0


def test_an_av_that_misses_the_broadcast_keeps_its_plan_or_is_left_to_sumo():
    avs = _avs()
    fleet = avs.fleets["X"]
    a = Approach("a", 1, 300.0, 12.0, INF)
    entered = {"a": a, "b": Approach("b", 1, 250.0, 12.0, INF)}
    assert avs.speeds("X", 0.1, entered, 0.1) == {"a": 12.0, "b": 12.0}  # both hold
    w = avs.commit("X", 15.0, committed=(0, 1, 1), before=0)
    avs.hear("X", 15.0, w, [a], heard={"a"})  # b not on the approach then: not drawn
    assert fleet.avs["a"].mode is Mode.RED  # its link's green ends before it can cross
    w = avs.commit("X", 30.0, committed=(1, 1, 1), before=0)
    near = [Approach("a", 1, 200.0, 8.0, INF), Approach("b", 1, 150.0, 12.0, INF)]
    avs.hear("X", 30.0, w, near, heard=set())  # lost for both
    # a keeps its stop plan; b, holding none, is handed to SUMO (unplanned)
    assert fleet.avs["a"].mode is Mode.RED and fleet.avs["a"].plans == 1
    assert fleet.avs["b"].mode is Mode.FREE and fleet.avs["b"].unplanned
    assert (fleet.v2i_kept, fleet.v2i_unplanned) == (1, 1)


def test_price_regain_reaches_the_nets_planners():
    """avs.price_regain prices regaining v_max after the line in P1 (planner.py): the
    same AV on the same announcement plans other speeds."""
    plans = []
    for price in (False, True):
        avs = _avs(avs=AVs(regain_accel=1.0, price_regain=price))
        assert avs.fleets["X"].planners(0, 1).reward == (0.5 if price else 0.0)
        avs.announce("X", 15.0, committed=(0, 0, 0), before=0,
                     approaching=[Approach("a", 0, 200.0, 8.0, INF)])
        plans.append(avs.fleets["X"].avs["a"].plan)
    free, priced = plans
    assert free.kind is priced.kind is PlanKind.P1
    # priced, it crosses sooner and faster (the regain after the line costs less)
    assert priced.t_cross < free.t_cross and priced.v[-1] > free.v[-1]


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
    from avsignal.runs.netrun import setup_of, simulate_net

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
    from avsignal.runs.netrun import setup_of, simulate_net

    setup = setup_of(scenario("50av"), t_net.net, t_net.routes, ("av",))
    fixed = simulate_net(setup, "fixed", 1001, 600.0, tmp_path / "f")
    # its decisions reach the AV fleet, which plans on them as on any decided plan
    assert fixed["av_approaches"] > 10 and 0 < fixed["av_planned"] <= fixed["av_approaches"]
    assert fixed["av_solver_failed"] == 0 and fixed["collisions"] == 0
    program = simulate_net(setup, "program", 1001, 600.0, tmp_path / "p")
    assert "av_planned" not in program


@pytest.mark.parametrize("change, message", [
    ({"avs": {"planning": "all"}}, "avs.planning='all': must be leaders on a user's net"),
    ({"avs": {"after_line": "idm"}}, "avs.after_line='idm': must be world on a user's net"),
])
def test_what_a_users_net_does_not_run_is_refused(t_net, change, message):
    from avsignal.runs.netrun import setup_of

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


# --- lossy, late V2I on a user's net (real SUMO) -------------------------------------------

def _setup(net, **avs):
    from avsignal.runs.netrun import setup_of

    return setup_of(scenario_from_dict({"avs": avs}, base=scenario("50av")), net.net,
                    net.routes, ("av",))


def _run(setup, net, seed, duration, work, on_reset=None):
    """A maxpressure run of ``setup`` on ``net`` by NetLoop: (the AVs' summary, the
    (AV, broadcast) pairs: the AVs on each signal's approaches at each block start)."""
    from avsignal.controllers.netcontrollers import make_net_controllers
    from avsignal.kernel.netloop import NetLoop
    from avsignal.signals.netspec import read_signals

    loop = NetLoop(setup, read_signals(net.net), seed, duration, work)
    controllers = make_net_controllers("maxpressure", setup, loop.signals, seed)
    assert controllers is not None
    pairs = 0
    try:
        obs = loop.reset()
        if on_reset is not None:
            on_reset(loop)
        while not loop.done:
            pairs += sum(len(loop.avs.approaching(s)) for s in loop.signals)
            obs = loop.step_block({tl: c.decide(obs[tl]) for tl, c in controllers.items()})
    finally:
        loop.close()
    return loop.avs.summary(), pairs


def test_with_every_broadcast_lost_no_av_on_the_net_plans(t_net, tmp_path):
    from avsignal.runs.netrun import simulate_net

    s = simulate_net(_setup(t_net, v2i_loss=1.0), "maxpressure", 1001, 300.0, tmp_path / "r")
    assert s == json.loads((tmp_path / "r" / "summary.json").read_text())
    c = s["v2i"]
    assert c["loss"] == 1.0 and c["latency_steps"] == 0
    assert c["broadcasts_sent"] == c["broadcasts_arrived"] == 20
    assert c["receptions"] == 0 and c["missed"] > 10 and c["avs_heard_any"] == 0
    assert s["av_plans"] == 0 and s["av_planned"] == 0 and c["plans_kept"] == 0
    # one signal: an AV is one approach; some entered after the last broadcast
    assert c["avs_never_heard"] == s["av_approaches"] >= c["avs_missed_any"] > 0
    assert 0 < c["avs_unplanned"] <= c["unplanned"] and s["collisions"] == 0


@pytest.fixture(scope="module")
def corridor2(tmp_path_factory):
    from nets import corridor

    return corridor(tmp_path_factory.mktemp("c"), n=2)


def test_seeded_losses_on_two_signals_count_every_av_broadcast_pair(corridor2, tmp_path):
    setup = _setup(corridor2, v2i_loss=0.5)
    a, pairs = _run(setup, corridor2, 1001, 300.0, tmp_path / "a")
    b, again = _run(setup, corridor2, 1001, 300.0, tmp_path / "b")
    assert a == b and pairs == again
    c = a["v2i"]
    assert c["broadcasts_sent"] == c["broadcasts_arrived"] == 2 * 20
    # every AV on a signal's approaches at its broadcast drew once
    assert c["receptions"] + c["missed"] == pairs > 20
    assert c["missed"] / pairs == pytest.approx(0.5, abs=0.15) and a["av_plans"] > 0
    other, _ = _run(setup, corridor2, 1002, 300.0, tmp_path / "c")
    assert other["v2i"] != c


def _first_plan(setup, net, work):
    """(simulation step, plan start t0) of the first plan any AV makes."""
    seen = []

    def spy(loop):
        drv, drive = loop.avs, loop.avs.drive

        def drive_and_look():
            drive()  # a broadcast arriving now is heard in it, before the step
            if not seen:
                t0 = [st.plan.t0 for f in drv.fleets.fleets.values()
                      for st in f.avs.values() if st.plan is not None]
                if t0:
                    seen.append((loop.sim.steps, min(t0)))

        drv.drive = drive_and_look

    summary, _ = _run(setup, net, 1001, 90.0, work, on_reset=spy)
    assert seen, "no AV planned"
    return seen[0], summary


def test_a_latency_of_one_second_delays_the_first_plan_by_ten_steps(t_net, tmp_path):
    (step0, t0), ideal = _first_plan(_setup(t_net), t_net, tmp_path / "now")
    (step1, t1), late = _first_plan(_setup(t_net, v2i_latency=1.0), t_net, tmp_path / "late")
    assert step0 % 150 == 0 and t0 == pytest.approx(step0 * 0.1)  # at a block start
    assert step1 - step0 == 10 and t1 == pytest.approx(t0 + 1.0)
    assert "v2i" not in ideal
    c = late["v2i"]
    assert c["latency_steps"] == 10 and c["broadcasts_sent"] == c["broadcasts_arrived"] == 6
    assert c["missed"] == 0 and c["receptions"] > 0 and c["broadcasts_in_flight"] == 0


def test_an_ideal_channel_on_the_net_changes_nothing(t_net, tmp_path):
    from avsignal.avs.v2i import Channel
    from avsignal.runs.netrun import tripinfo_frame

    setup = _setup(t_net)
    plain, _ = _run(setup, t_net, 1001, 300.0, tmp_path / "plain")

    def use_channel(loop):
        loop.avs.v2i = Channel(0.0, 0)

    channel, _ = _run(setup, t_net, 1001, 300.0, tmp_path / "channel", on_reset=use_channel)
    pd.testing.assert_frame_equal(tripinfo_frame(tmp_path / "plain" / "tripinfo.xml", 300.0),
                                  tripinfo_frame(tmp_path / "channel" / "tripinfo.xml", 300.0))
    assert {k: v for k, v in channel.items() if k != "v2i"} == plain and plain["av_plans"] > 0
    assert channel["v2i"]["missed"] == 0 and channel["v2i"]["broadcasts_arrived"] == 20


def test_price_regain_changes_the_planned_avs_on_a_net(t_net, tmp_path):
    from avsignal.runs.netrun import simulate_net

    for price in ("free", "priced"):
        setup = _setup(t_net, regain_accel=1.0, price_regain=price == "priced")
        s = simulate_net(setup, "maxpressure", 1001, 300.0, tmp_path / price)
        assert s["av_plans"] > 0
    free, priced = (pd.read_csv(tmp_path / p / "vehicles.csv") for p in ("free", "priced"))
    avs = free["vtype"] == "av"
    assert not free[avs].equals(priced[priced["vtype"] == "av"])


@pytest.mark.parametrize("latency", [0.05, 15.1])
def test_a_latency_of_part_steps_or_over_a_block_is_refused_on_a_net(t_net, latency):
    from avsignal.kernel.netloop import NetSetup

    # the built-in net's message (config.v2i_latency_steps): the part step or the block
    why = (r"and a whole number of timing.step \(0.1 s\)" if latency < 1
           else r": at most one block \(timing.block\)")
    with pytest.raises(ConfigError, match=rf"^avs.v2i_latency={latency}: must be in \[0, 15\] "
                                          rf"s ?{why}$"):
        NetSetup(net=t_net.net, routes=t_net.routes, avs=AVs(v2i_latency=latency))
