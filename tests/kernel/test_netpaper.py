"""The paper's driver world on a user's net (avsignal.kernel.netpaper) in the real SUMO, on
the test nets of nets.py: every vehicle commanded by the paper's IDM."""

from __future__ import annotations

import dataclasses
import json

import pytest

from avsignal.cli import main
from avsignal.config import ConfigError, Driver, DriverModel, scenario
from avsignal.controllers.netcontrollers import make_net_controllers
from avsignal.kernel.netloop import NetLoop, NetSignal
from avsignal.runs.netrun import run_net, setup_of, simulate_net
from avsignal.signals.netspec import read_signals
from nets import corridor, four_arm_protected_left, t_junction

BUILD = {"t": t_junction, "four": four_arm_protected_left, "corridor": corridor}
DURATION = 300.0


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    return {k: f(tmp_path_factory.mktemp(k)) for k, f in BUILD.items()}


def _setup(built, av_types=()):
    return setup_of(scenario("paper-hdv"), built.net, built.routes, av_types)


def _traced_run(built, work, av_types=()):
    """A fixed-time run (the greens in turn, announced) of the paper's world, traced step
    by step: per step the light the drivers drove by (all lights' states joined, read
    right before the step), the vehicles that entered each link's internal lanes in it
    and those within d_follow of their link's line before it (vehicle, link); and each
    planned AV's command with the speed sent to it in the same step."""
    setup = _setup(built, av_types)
    specs = read_signals(built.net)
    loop = NetLoop(setup, specs, 1001, DURATION, work)
    controllers = make_net_controllers(
        "fixed", setup, tuple(NetSignal.of(s, setup.control_zone) for s in specs), 1001,
        None)
    trace, pairs, planned = [], [], {}
    real_reset = loop.reset

    def reset():
        obs = real_reset()
        sim, links = loop.sim, loop.paper.links
        internal = sorted(links.internal)
        inside: dict[int, set[str]] = {}  # link -> the vehicles on its internal lanes
        step, set_speeds = sim.step, sim.set_speeds

        def traced_step():
            light = "".join(sim.tls_state(tl) for tl in links.lights)
            f = loop.paper.traffic()  # what the drivers read for this step (no SUMO change)
            near = {(v, int(k)) for v, k, d in zip(f.ids, f.link, f.to_line)
                    if k >= 0 and d <= setup.driver.d_follow}
            step()
            now: dict[int, set[str]] = {}
            for ln, vids in zip(internal, sim.lane_vehicles(internal)):
                now.setdefault(links.internal[ln], set()).update(vids)
            # from its first internal lane to its second is no entry
            entered = [(v, k) for k, vids in now.items() for v in vids - inside.get(k, set())]
            inside.clear()
            inside.update(now)
            snap = sim.snapshot(loop.paper.lanes.lanes)
            trace.append((light, entered, len(snap.ids) == sim.running(), near))

        def recorded(vids, speeds):
            vids, speeds = list(vids), list(speeds)
            sent = dict(zip(vids, speeds))
            pairs.extend((c, sent[v]) for v, c in planned.items() if v in sent)
            planned.clear()
            set_speeds(vids, speeds)

        sim.step, sim.set_speeds = traced_step, recorded
        if loop.avs is not None:
            commands = loop.avs.commands

            def recording_commands():
                out = commands()
                planned.update((v, c) for v, c in out.items() if c >= 0.0)
                return out

            loop.avs.commands = recording_commands
        return obs

    loop.reset = reset
    run_net(loop, controllers)
    return loop, trace, pairs


@pytest.mark.parametrize("name", sorted(BUILD))
def test_the_papers_drivers_move_stop_at_red_and_do_not_collide(nets, name, tmp_path):
    loop, trace, _ = _traced_run(nets[name], tmp_path / "run")
    assert all(complete for _, _, complete, _ in trace)  # every running vehicle was read
    entries = [(t, v, k) for t, (_, entered, _, _) in enumerate(trace) for v, k in entered]
    assert len(entries) > 50
    # a vehicle never enters a link's junction while the light it drove by is red (the
    # amber rule lets go only on amber: a red after it is seen a step later)
    on_red = [(t, v, k, trace[t][0][k]) for t, v, k in entries if trace[t][0][k] in "ru"]
    assert on_red == []
    # one that entered on amber was within d_follow of the line when that amber came on
    for t, v, k in entries:
        if trace[t][0][k] in "yY":
            onset = next(u for u in range(t, -1, -1) if trace[u - 1][0][k] not in "yY")
            assert (v, k) in trace[onset][3], (t, v, k, onset)
    assert loop.collisions == set()
    import sumolib

    arrived = [t for t in sumolib.xml.parse_fast(str(loop.tripinfo_path), "tripinfo",
                                                 ["id", "arrival"]) if float(t.arrival) >= 0]
    assert len(arrived) > 40
    if name != "four":  # permissive turns: the box rule held some at their line
        assert loop.box_yields > 0
        assert any(trace[t][0][k] in "yY" for t, _, k in entries)  # some went on amber


def test_planned_avs_keep_their_plans_under_the_papers_safe_speed(nets, tmp_path):
    loop, _, pairs = _traced_run(nets["t"], tmp_path / "run", ("av",))
    assert loop.avs is not None and loop.avs.summary()["av_plans"] > 0
    # a planned AV's command capped by the paper's IDM (its safe speed), mostly the plan
    assert len(pairs) > 100 and all(v <= c for c, v in pairs)
    assert sum(v == c for c, v in pairs) > 0.5 * len(pairs)


def test_a_paper_run_on_a_net_is_reproducible_and_reports_its_world(nets, tmp_path):
    setup = _setup(nets["corridor"])
    a = simulate_net(setup, "maxpressure", 7, 150.0, tmp_path / "a")
    b = simulate_net(setup, "maxpressure", 7, 150.0, tmp_path / "b")
    for f in ("blocks.csv", "vehicles.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    assert {k: v for k, v in a.items() if k != "wall_seconds"} == {
        k: v for k, v in b.items() if k != "wall_seconds"}
    assert a["driver_model"] == "paper" and a["collisions"] == 0
    assert a["safety"]["box_yield_steps"] > 0 and a["throughput"] > 10
    sumo = simulate_net(setup_of(scenario("hdv"), nets["corridor"].net,
                                 nets["corridor"].routes), "maxpressure", 7, 150.0,
                        tmp_path / "sumo")
    assert sumo["driver_model"] == "sumo" and sumo["safety"]["box_yield_steps"] == 0
    assert (tmp_path / "sumo" / "vehicles.csv").read_bytes() != (
        tmp_path / "a" / "vehicles.csv").read_bytes()


def test_the_cli_turns_the_papers_world_on_by_scenario_or_toml(nets, tmp_path, capsys):
    t = nets["t"]
    base = ["simulate", "--net", str(t.net), "--routes", str(t.routes), "--duration", "150",
            "--controller", "maxpressure"]
    assert main([*base, "--scenario", "paper-hdv", "--out", str(tmp_path / "a")]) == 0
    toml = t.net.parent / "paper.toml"
    toml.write_text(f'base = "hdv"\n[driver]\nmodel = "paper"\n[net]\nfile = "{t.net.name}"\n'
                    f'routes = "{t.routes.name}"\n')
    assert main(["simulate", "--config", str(toml), "--controller", "maxpressure",
                 "--duration", "150", "--out", str(tmp_path / "b")]) == 0
    for run in ("a", "b"):
        s = json.loads((tmp_path / run / "summary.json").read_text())
        cfg = json.loads((tmp_path / run / "config.json").read_text())
        assert s["driver_model"] == "paper" and cfg["setup"]["driver"]["model"] == "paper"
    assert (tmp_path / "a" / "vehicles.csv").read_bytes() == (
        tmp_path / "b" / "vehicles.csv").read_bytes()
    # a net whose approaches are shorter than the sensing range cannot carry the world
    toml.write_text(toml.read_text().replace('model = "paper"\n',
                                             'model = "paper"\nd_follow = 200.0\n'))
    assert main(["simulate", "--config", str(toml), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "driver.d_follow=200.0: the paper's world needs every signal's incoming lane" in err
    assert err.count("\n") == 1 and not (tmp_path / "bad").exists()


def test_the_world_is_the_setups_driver(nets):
    setup = _setup(nets["t"])
    assert setup.driver.paper
    with pytest.raises(ConfigError, match="driver=1, fixed=.*: must be an AVs, a "
                                          "PlannerConfig, a Driver and a FixedTime"):
        dataclasses.replace(setup, driver=1)
    from avsignal.learning.netpolicy import net_identity

    # a training's checkpoint knows its world; SUMO's as SUMO runs it adds nothing, so the
    # checkpoints of before the driver was part of the setup still resume
    sumo = dataclasses.replace(setup, driver=Driver(model=DriverModel.SUMO))
    assert "driver" not in net_identity(sumo)["setup"]
    assert net_identity(setup)["setup"]["driver"]["model"] == "paper"
