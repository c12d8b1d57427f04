"""The avsignal command: exit status 2 and one line for bad input, nothing overwritten."""

import json
import os
import subprocess
import sys
import time

import pytest

from avsignal.cli import main


def avsignal(*args):
    return subprocess.run([sys.executable, "-m", "avsignal.cli", *args],
                          capture_output=True, text=True)


def test_simulate_runs_headless_and_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    res = avsignal("simulate", "--scenario", "hdv", "--controller", "fixed", "--seed", "1",
                   "--duration", "60", "--out", str(out))
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "hdv" and summary["controller"] == "fixed"
    assert summary["vtypes"]["av"]["u2_integral"]["count"] == 0


def test_controller_program_runs_on_the_builtin_net_and_on_a_users_net(tmp_path, capsys):
    from nets import t_junction

    assert main(["simulate", "--scenario", "50av", "--controller", "program", "--duration",
                 "60", "--out", str(tmp_path / "builtin")]) == 0
    summary = json.loads((tmp_path / "builtin" / "summary.json").read_text())
    assert summary["controller"] == "program" and summary["planner"] is None
    t = t_junction(tmp_path / "net")
    assert main(["simulate", "--net", str(t.net), "--routes", str(t.routes), "--controller",
                 "program", "--duration", "60", "--out", str(tmp_path / "mine")]) == 0
    summary = json.loads((tmp_path / "mine" / "summary.json").read_text())
    assert summary["controller"] == "program" and summary["switches"] == {"C": None}
    assert "1 signals, waiting " in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--duration", "100"], "--duration=100.0: must be a whole positive multiple"),
    (["--seed", "-3"], "--seed=-3: must be an integer in [0, 2^32 - 1]"),
    (["--seed", "4294967296"], "--seed=4294967296: must be an integer in [0, 2^32 - 1]"),
    (["--duration", "nan"], "--duration=nan: must be a whole positive multiple of timing.block"),
    (["--config", "/"], "--config='/': must be a readable TOML file"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code = main(["simulate", *args, "--out", str(out), "--overwrite"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and message in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]  # nothing overwritten
    assert (out / "keep.txt").read_text() == "mine"


def test_bad_toml_value_exits_2_naming_the_field(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[timing]\namber = 2.55\n")
    res = avsignal("simulate", "--config", str(cfg), "--out", str(tmp_path / "run"))
    assert res.returncode == 2
    assert res.stderr.strip() == ("avsignal: error: timing.amber=2.55: must be a whole positive "
                                  "multiple of the step (0.1 s)")
    assert not (tmp_path / "run").exists()


def test_existing_run_is_not_overwritten_without_the_flag(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    assert main(["simulate", "--duration", "15", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "summary.json").read_text() == "{}"


def test_unknown_controller_is_refused_by_argparse():
    res = avsignal("simulate", "--controller", "fixd", "--out", "x")
    assert res.returncode == 2 and "invalid choice: 'fixd'" in res.stderr


def _snapshot(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


BAD_TOML = {  # file -> (content, message)
    "rate.toml": ("[demand]\nrate = 1e9\n", "demand.rate=1000000000.0: must be a finite number"),
    "nmax.toml": (f"[demand]\nn_max = {2**40}\n", "demand.n_max=1099511627776: must be an"),
    "tau.toml": ("[driver]\ntau = 1e300\n", "driver.tau=1e+300: must be a finite number in"),
    "cz.toml": ("[geometry]\ncontrol_zone = 1e12\n", "geometry.control_zone=1000000000000.0"),
    "name.toml": ('name = ".."\n', "name='..': must be a name of"),
    "base.toml": ('base = "av100"\n', "base='av100': must be one of 50av, hdv"),
    "pending.toml": ("[timing]\ninitial_pending = [13.7, 24]\n",
                     "timing.initial_pending[0]=13.7: must be 13 or 24"),
    "nan.toml": ("[avs]\nend_margin = nan\n", "avs.end_margin=nan: must be a finite number"),
    "digits.toml": (f"[demand]\nn_max = {'9' * 5000}\n", "must be valid TOML (Exceeds the limit"),
    "busy.toml": ("[demand]\nrate = 3600\n",  # with --duration 6 days: too many arrivals
                  "--duration=518400.0: must be at most 125000 s at 14400 veh/h in all"),
}


@pytest.mark.parametrize("args,message", [
    (["--out", ""], "--out='': must name a run directory"),
    (["--out", "."], "--out='.': must name a run directory"),
    (["--out", ".."], "--out='..': must name a run directory"),
    (["--out", "/"], "--out='/': must name a run directory"),
    (["--out", "{tmp}"], "must not be the current directory or one of its parents"),
    (["--out", "{tmp}/file"], "--out='{tmp}/file': must be a directory, not a file"),
    (["--out", "{tmp}/file/run"], "must be inside a directory ('{tmp}/file' is a file)"),
    (["--out", "/proc/avsignal-run"], "--out='/proc/avsignal-run': must be in a writable "
                                      "directory (cannot create files in '/proc'"),
    (["--out", "/proc/a/b"], "--out='/proc/a/b': must be in a writable directory"),
    (["--out", "/proc", "--overwrite"], "--out='/proc': must not be a mount point"),
    (["--out", "{tmp}/a=0,b=1"], "--out='{tmp}/a=0,b=1': must hold no ',' (SUMO reads a "
                                 "comma in a file name as a list of files)"),
    (["--duration", "1e12"], "--duration=1000000000000.0: must be at most 604800 s"),
    (["--duration", "1e400"], "--duration=inf: must be a whole positive multiple"),
    (["--seed", "99999999999999999999"], "--seed=99999999999999999999: must be an integer"),
    (["--policy", "{tmp}/file"], "--policy='{tmp}/file': is read only by --controller "
                                 "qlearning | dqn | ppo, not fixed"),
    (["--controller", "qlearning", "--policy", "{tmp}/file"],
     "--policy='{tmp}/file': must be a complete JSON policy file (Expecting value"),
    (["--controller", "qlearning", "--policy", "/dev/zero"],
     "--policy='/dev/zero': must be a complete JSON policy file (it is not a regular file)"),
    (["--config", "{tmp}"], "--config='{tmp}': must be a readable TOML file (it is a directory)"),
    *[(["--config", f"{{tmp}}/{name}"] + (["--duration", "518400"] if name == "busy.toml" else []),
       message) for name, (_, message) in BAD_TOML.items()],
])
def test_hostile_inputs_exit_2_with_one_line_and_write_nothing(tmp_path, args, message, capsys,
                                                                monkeypatch):
    (tmp_path / "file").write_text("not a policy")
    for name, (content, _) in BAD_TOML.items():
        (tmp_path / name).write_text(content)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    full = ["simulate", "--duration", "15", *args]
    if "--out" not in args:
        full += ["--out", str(tmp_path / "run")]
    code = main(full)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("avsignal: error: "), err
    assert message.replace("{tmp}", str(tmp_path)) in err, err
    assert _snapshot(tmp_path) == before  # nothing written, nothing left


@pytest.mark.parametrize("args,message", [
    (["--out", "{tmp}/file"], "--out='{tmp}/file': must be a directory, not a file"),
    (["--out", ""], "--out='': must name a run directory"),
    (["--out", "/proc/avsignal-train"], "--out='/proc/avsignal-train': the training could not"),
    (["--blocks", "10000000"], "training.blocks=10000000: must be an integer in [1, 200000]"),
    (["--blocks", "0"], "training.blocks=0: must be an integer in [1, 200000]"),
    (["--config", "{tmp}/name.toml"], "name='..': must be a name of"),  # runs/../seed1
    (["--config", "{tmp}/infinite.toml", "--blocks", "50000"],
     "training.blocks=50000: must keep one run (50000 x timing.block = 750000 s) at most"),
])
def test_train_refuses_hostile_inputs_in_one_line(tmp_path, args, message, capsys, monkeypatch):
    (tmp_path / "file").write_text("")
    (tmp_path / "name.toml").write_text('name = ".."\n')
    (tmp_path / "infinite.toml").write_text("[training]\nepisode_blocks = 0\n")
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code = main(["train", "--no-progress", "--blocks", "2", *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert message.replace("{tmp}", str(tmp_path)) in err, err
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("display,message", [
    (None, "DISPLAY='': must name a display for sumo-gui (none is set)"),
    (":93", "DISPLAY=':93': must name a display for sumo-gui (no X server answers there)"),
])
def test_replay_without_a_display_says_what_to_do_at_once(tmp_path, display, message):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    if display is not None:
        env["DISPLAY"] = display
    start = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "avsignal.cli", "replay", "--duration", "30"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert time.monotonic() - start < 20  # not traci's minute of retries
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and message in res.stderr, res.stderr
    assert "xvfb-run -a avsignal replay" in res.stderr
    assert list(tmp_path.iterdir()) == []


# --- a user's net: every bad file or value refused in one line before SUMO starts --------
@pytest.fixture(scope="module")
def t_net(tmp_path_factory):
    from nets import t_junction

    return t_junction(tmp_path_factory.mktemp("t_net"))


VTYPES = '<vType id="hdv"/><vType id="av"/>'
ROUTE = '<route id="r0" edges="W_C C_E"/>'


def _routes(*rows):
    return "<routes>" + "".join(rows) + "</routes>\n"


# name -> (the file written as {tmp}/name, or "DIR" / "FIFO"; its content)
NET_FILES = {
    "prose.xml": "this is not XML\n",
    "cut.net.xml": None,  # the T-junction's net cut short (below)
    "cut.rou.xml": _routes(VTYPES, ROUTE, '<vehicle id="v" route="r0" depart="0"/>')[:80],
    "empty.xml": "",
    "dir": "DIR",
    "fifo": "FIFO",
    "edge.rou.xml": _routes(VTYPES, '<route id="r0" edges="W_C C_X"/>',
                            '<vehicle id="v" type="hdv" route="r0" depart="0"/>'),
    "inline.rou.xml": _routes('<vehicle id="v" depart="0"><route edges="W_C X_C"/></vehicle>'),
    "route.rou.xml": _routes(VTYPES, ROUTE, '<flow id="f" route="rX" begin="0" end="60" '
                             'period="5"/>'),
    "type.rou.xml": _routes(VTYPES, ROUTE, '<vehicle id="v" type="car" route="r0" depart="0"/>'),
    "dist.rou.xml": _routes('<vTypeDistribution id="mix" vTypes="hdv car"/>', VTYPES, ROUTE,
                            '<vehicle id="v" type="mix" route="r0" depart="0"/>'),
    "from.rou.xml": _routes('<trip id="t" from="N_C" to="C_E" depart="0"/>'),
    "to.rou.xml": _routes('<trip id="t" from="W_C" to="C_N" depart="0"/>'),
    "via.rou.xml": _routes('<flow id="f" from="W_C" to="C_E" via="C_N" begin="0" end="60" '
                           'number="3"/>'),
    "negative.rou.xml": _routes(ROUTE, '<vehicle id="v" route="r0" depart="-5"/>'),
    "when.rou.xml": _routes(ROUTE, '<vehicle id="v" route="r0" depart="soon"/>'),
    "backwards.rou.xml": _routes(ROUTE, '<flow id="f" route="r0" begin="60" end="30" '
                                 'period="5"/>'),
    "norate.rou.xml": _routes(ROUTE, '<flow id="f" route="r0" begin="0" end="60"/>'),
    "prob.rou.xml": _routes(ROUTE, '<flow id="f" route="r0" begin="0" end="60" '
                            'probability="1.5"/>'),
    "number.rou.xml": _routes(ROUTE, '<flow id="f" route="r0" begin="0" end="60" '
                              'number="2.5"/>'),
    "twice.rou.xml": _routes(VTYPES, '<vType id="av"/>', ROUTE,
                             '<vehicle id="v" route="r0" depart="0"/>'),
    "twins.rou.xml": _routes(ROUTE, '<vehicle id="v" route="r0" depart="0"/>',
                             '<trip id="v" from="W_C" to="C_E" depart="1"/>'),
    "anonymous.rou.xml": _routes(ROUTE, '<vehicle route="r0" depart="0"/>'),
    "nodepart.rou.xml": _routes(ROUTE, '<vehicle id="v" route="r0"/>'),
    "noway.rou.xml": _routes('<vehicle id="v" depart="0"/>'),
    "none.rou.xml": "<routes/>\n",
    "vtypes.rou.xml": _routes(VTYPES, ROUTE),
    "zero.rou.xml": _routes(ROUTE, '<flow id="f" route="r0" begin="0" end="60" number="0"/>',
                            '<flow id="g" route="r0" begin="30" end="30" period="5"/>'),
    "late.rou.xml": _routes(ROUTE, '<vehicle id="v" route="r0" depart="5000"/>',
                            '<flow id="f" route="r0" begin="1:00:00" period="5"/>'),
}
N, R = "{net}", "{routes}"
NET_CASES = {  # name -> (arguments of simulate, part of the one-line message)
    "net not XML": (["--net", "{tmp}/prose.xml"],
                    "net='{tmp}/prose.xml': must be an existing SUMO .net.xml file (not "
                    "readable XML: syntax error: line 1, column 0)"),
    "net cut short": (["--net", "{tmp}/cut.net.xml"],
                      "net='{tmp}/cut.net.xml': must be an existing SUMO .net.xml file (not "
                      "readable XML: "),
    "routes as the net": (["--net", R], f"net='{R}': must be an existing SUMO .net.xml file "
                          "(its root element is <routes>, a routes file's, not <net>)"),
    "net empty": (["--net", "{tmp}/empty.xml"], "net='{tmp}/empty.xml': must be an existing "
                  "SUMO .net.xml file (it is empty)"),
    "net a directory": (["--net", "{tmp}/dir"], "net='{tmp}/dir': must be an existing SUMO "
                        ".net.xml file (it is a directory)"),
    "net a fifo": (["--net", "{tmp}/fifo"], "net='{tmp}/fifo': must be an existing SUMO "
                   ".net.xml file (it is not a regular file)"),
    "net missing": (["--net", "{tmp}/nowhere.net.xml"], "net='{tmp}/nowhere.net.xml': must "
                    "be an existing SUMO .net.xml file (No such file or directory"),
    "routes not XML": (["--routes", "{tmp}/prose.xml"], "routes='{tmp}/prose.xml': must be "
                       "an existing SUMO routes file (.rou.xml) (not readable XML: syntax"),
    "routes cut short": (["--routes", "{tmp}/cut.rou.xml"], "routes='{tmp}/cut.rou.xml': "
                         "must be an existing SUMO routes file (.rou.xml) (not readable XML: "
                         "unclosed token: line 1, column"),
    "net as the routes": (["--routes", N], f"routes='{N}': must be an existing SUMO routes "
                          "file (.rou.xml) (its root element is <net>, a SUMO net's, not "
                          "<routes>)"),
    "routes empty": (["--routes", "{tmp}/empty.xml"], "routes='{tmp}/empty.xml': must be an "
                     "existing SUMO routes file (.rou.xml) (it is empty)"),
    "routes a directory": (["--routes", "{tmp}/dir"], "(it is a directory)"),
    "routes missing": (["--routes", "{tmp}/nowhere.rou.xml"], "routes='{tmp}/nowhere.rou.xml"
                       "': must be an existing SUMO routes file (.rou.xml) (No such file"),
    "unknown edge": (["--routes", "{tmp}/edge.rou.xml"], "routes='{tmp}/edge.rou.xml': route "
                     "'r0' edges='W_C C_X': must be edges of the net 't_junction.net.xml' "
                     "('C_X' is not one of its 6 edges)"),
    "unknown edge inline": (["--routes", "{tmp}/inline.rou.xml"], "the route of vehicle 'v' "
                            "edges='W_C X_C': must be edges of the net"),
    "unknown route": (["--routes", "{tmp}/route.rou.xml"], "routes='{tmp}/route.rou.xml': "
                      "flow 'f' route='rX': must be one of the file's routes (['r0'])"),
    "unknown vType": (["--routes", "{tmp}/type.rou.xml"], "routes='{tmp}/type.rou.xml': "
                      "vehicle 'v' type='car': must be one of the file's vTypes or "
                      "DEFAULT_VEHTYPE (['av', 'hdv'])"),
    "unknown vType of a distribution": (["--routes", "{tmp}/dist.rou.xml"],
                                        "vTypeDistribution 'mix' type='car': must be one of"),
    "trip from": (["--routes", "{tmp}/from.rou.xml"], "trip 't' from='N_C': must be an edge "
                  "of the net 't_junction.net.xml'"),
    "trip to": (["--routes", "{tmp}/to.rou.xml"], "trip 't' to='C_N': must be an edge of"),
    "flow via": (["--routes", "{tmp}/via.rou.xml"], "flow 'f' via='C_N': must be edges of"),
    "negative depart": (["--routes", "{tmp}/negative.rou.xml"], "vehicle 'v' depart='-5': "
                        "must be a time >= 0 [s] or one of begin, containerTriggered, now"),
    "depart no time": (["--routes", "{tmp}/when.rou.xml"], "vehicle 'v' depart='soon': must "
                       "be a time >= 0 [s]"),
    "flow ends first": (["--routes", "{tmp}/backwards.rou.xml"], "flow 'f' end='30': must be "
                        ">= its begin (60 s)"),
    "flow of no rate": (["--routes", "{tmp}/norate.rou.xml"], "flow 'f' attributes=['end']: "
                        "must be one of period, vehsPerHour, perHour, probability with end "
                        "or number, or number"),
    "flow probability": (["--routes", "{tmp}/prob.rou.xml"], "flow 'f' probability='1.5': "
                         "must be a number in (0, 1]"),
    "flow number": (["--routes", "{tmp}/number.rou.xml"], "flow 'f' number='2.5': must be an "
                    "integer >= 0"),
    "a vType twice": (["--routes", "{tmp}/twice.rou.xml"], "routes='{tmp}/twice.rou.xml': a "
                      "second <vType> id='av': must be unique among the file's vTypes and "
                      "vTypeDistributions"),
    "a vehicle id twice": (["--routes", "{tmp}/twins.rou.xml"], "a second <trip> id='v': "
                           "must be unique among the file's vehicles and trips"),
    "a vehicle of no id": (["--routes", "{tmp}/anonymous.rou.xml"], "a <vehicle> id=None: "
                           "must be given (SUMO needs one for each vehicle)"),
    "a vehicle of no depart": (["--routes", "{tmp}/nodepart.rou.xml"], "vehicle 'v' "
                               "depart=None: must be a time >= 0 [s]"),
    "a vehicle of no route": (["--routes", "{tmp}/noway.rou.xml"], "vehicle 'v' route=None: "
                              "must be a route of the file, or the vehicle hold a <route>, "
                              "or name its from and to edges"),
    "--av-type of no vType": (["--av-type", "bus"], f"av_types='bus': must be a vType of "
                              f"routes='{R}' (its vTypes: av, hdv)"),
    "no vehicle": (["--routes", "{tmp}/none.rou.xml"], "routes='{tmp}/none.rou.xml': must "
                   "hold a vehicle, trip or flow (it has none)"),
    "only vTypes": (["--routes", "{tmp}/vtypes.rou.xml"], "must hold a vehicle, trip or flow "
                    "(it has none)"),
    "flows of no vehicle": (["--routes", "{tmp}/zero.rou.xml"], "routes='{tmp}/zero.rou.xml'"
                            ": must hold a vehicle, trip or flow that inserts a vehicle (none "
                            "of its 2 flows does"),
    "every departure after the end": (["--routes", "{tmp}/late.rou.xml", "--duration", "600"],
                                      "routes='{tmp}/late.rou.xml': must have a vehicle "
                                      "departing before the run ends (--duration=600 s); its "
                                      "first departs at 3600 s"),
    "--duration nan": (["--duration", "nan"], "--duration=nan: must be a whole positive "
                       "multiple of timing.block (15.0 s)"),
    "--duration inf": (["--duration", "inf"], "--duration=inf: must be a whole positive"),
    "--duration negative": (["--duration", "-15"], "--duration=-15.0: must be a whole "
                            "positive multiple of timing.block"),
    "--duration zero": (["--duration", "0"], "--duration=0.0: must be a whole positive"),
    "--duration over 7 days": (["--duration", "604815"], "--duration=604815.0: must be at "
                               "most 604800 s (7 days of simulated time)"),
    "--duration 1.5e9": (["--duration", "1.5e9"], "--duration=1500000000.0: must be at most"),
    "--duration not whole blocks": (["--duration", "20"], "--duration=20.0: must be a whole "
                                    "positive multiple of timing.block (15.0 s)"),
}


def _net_case(tmp_path, t_net, args):
    """The files of NET_FILES in ``tmp_path`` and ``args`` with its placeholders filled."""
    for name, content in NET_FILES.items():
        path = tmp_path / name
        if content == "DIR":
            path.mkdir()
        elif content == "FIFO":
            os.mkfifo(path)
        else:
            path.write_text(content if content is not None
                            else t_net.net.read_text()[:3000])
    return [a.replace("{tmp}", str(tmp_path)).replace(N, str(t_net.net)).replace(
        R, str(t_net.routes)) for a in args]


def _refused(code, err, message, tmp_path, t_net, before):
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("avsignal: error: "), err
    message = message.replace("{tmp}", str(tmp_path)).replace(N, str(t_net.net)).replace(
        R, str(t_net.routes))
    assert message in err, err
    assert _snapshot(tmp_path) == before  # nothing written: no --out, nothing beside it


@pytest.mark.parametrize("args,message", list(NET_CASES.values()), ids=list(NET_CASES))
def test_simulate_on_a_bad_net_exits_2_in_one_line_and_writes_nothing(
        t_net, tmp_path, args, message, capsys, monkeypatch):
    args = _net_case(tmp_path, t_net, args)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    code = main(["simulate", "--net", str(t_net.net), "--routes", str(t_net.routes),
                 "--duration", "30", *args, "--out", str(tmp_path / "run")])
    _refused(code, capsys.readouterr().err, message, tmp_path, t_net, before)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file of mode 000")
def test_an_unreadable_net_exits_2_in_one_line(t_net, tmp_path, capsys):
    net = tmp_path / "locked.net.xml"
    net.write_text(t_net.net.read_text())
    net.chmod(0)
    code = main(["simulate", "--net", str(net), "--routes", str(t_net.routes), "--out",
                 str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"net='{net}': must be an existing SUMO .net.xml file (Permission denied" in err
    assert not (tmp_path / "run").exists()


TRAIN_CASES = {  # name -> (arguments of train --net, part of the one-line message)
    "net not XML": (["--net", "{tmp}/prose.xml"], "net='{tmp}/prose.xml': must be an "
                    "existing SUMO .net.xml file (not readable XML"),
    "net as the routes": (["--routes", N], "(its root element is <net>, a SUMO net's, not "
                          "<routes>)"),
    "unknown edge": (["--routes", "{tmp}/edge.rou.xml"], "route 'r0' edges='W_C C_X': must "
                     "be edges of the net"),
    "unknown vType": (["--routes", "{tmp}/type.rou.xml"], "vehicle 'v' type='car': must be"),
    "--av-type of no vType": (["--av-type", "bus"], "av_types='bus': must be a vType of"),
    "no vehicle": (["--routes", "{tmp}/none.rou.xml"], "must hold a vehicle, trip or flow"),
    "no departure in an episode": (["--routes", "{tmp}/late.rou.xml"], "routes='{tmp}/late."
                                   "rou.xml': must have a vehicle departing before the run "
                                   "ends (training.blocks=8 blocks, 120 s); its first departs "
                                   "at 3600 s"),
    "--blocks out of range": (["--blocks", "10000000"], "training.blocks=10000000: must be "
                              "an integer in [1, 200000]"),
    "--blocks 0": (["--blocks", "0"], "training.blocks=0: must be an integer in [1, 200000]"),
    "one run over 7 days": (["--config", "{tmp}/endless.toml", "--blocks", "50000"],
                            "training.blocks=50000: must keep one run (50000 x timing.block "
                            "= 750000 s) at most 604800 s"),
    "deep: no departure": (["--config", "{tmp}/count.toml", "--agent", "dqn", "--routes",
                            "{tmp}/late.rou.xml", "--blocks", "480"],
                           "must have a vehicle departing before the run ends "
                           "(training.episode_blocks=240 blocks"),
}


@pytest.mark.parametrize("args,message", list(TRAIN_CASES.values()), ids=list(TRAIN_CASES))
def test_train_on_a_bad_net_exits_2_in_one_line_and_writes_nothing(
        t_net, tmp_path, args, message, capsys, monkeypatch):
    args = _net_case(tmp_path, t_net, args)
    (tmp_path / "endless.toml").write_text("[training]\nepisode_blocks = 0\n")
    (tmp_path / "count.toml").write_text('[reward]\nkind = "count"\n')
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    code = main(["train", "--no-progress", "--net", str(t_net.net), "--routes",
                 str(t_net.routes), "--blocks", "8", *args, "--out", str(tmp_path / "run")])
    _refused(code, capsys.readouterr().err, message, tmp_path, t_net, before)


@pytest.mark.parametrize("table,message", [
    ('file = "{net}"\nroutes = "edge.rou.xml"', "routes='{tmp}/edge.rou.xml': route 'r0' "
     "edges='W_C C_X': must be edges of the net"),
    ('file = "prose.xml"\nroutes = "{routes}"', "net='{tmp}/prose.xml': must be an existing "
     "SUMO .net.xml file (not readable XML"),
    ('file = "{net}"\nroutes = "{routes}"\nav_types = ["bus"]', "av_types='bus': must be a "
     "vType of"),
    ('file = "{net}"\nroutes = "late.rou.xml"', "routes='{tmp}/late.rou.xml': must have a "
     "vehicle departing before the run ends (duration=600 s)"),
])
def test_a_sweep_whose_net_fails_exits_2_in_one_line_and_writes_nothing(
        t_net, tmp_path, table, message, capsys, monkeypatch):
    _net_case(tmp_path, t_net, [])
    table = table.replace(N, str(t_net.net)).replace(R, str(t_net.routes))
    sweep = tmp_path / "mine.toml"
    sweep.write_text('controllers = ["maxpressure", "fixed"]\neval_seeds = [1001]\n'
                     f"duration = 600.0\n[scenario]\nbase = \"50av\"\n[net]\n{table}\n")
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    code = main(["sweep", str(sweep), "--no-progress", "--out", str(tmp_path / "out")])
    _refused(code, capsys.readouterr().err, message, tmp_path, t_net, before)


def test_a_config_and_replay_on_a_bad_net_exit_2_in_one_line(t_net, tmp_path, capsys,
                                                            monkeypatch):
    _net_case(tmp_path, t_net, [])
    toml = tmp_path / "mine.toml"
    toml.write_text(f'[net]\nfile = "{t_net.net}"\nroutes = "type.rou.xml"\n')
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    code = main(["simulate", "--config", str(toml), "--out", str(tmp_path / "run")])
    _refused(code, capsys.readouterr().err, "routes='{tmp}/type.rou.xml': vehicle 'v' "
             "type='car': must be one of the file's vTypes", tmp_path, t_net, before)
    # replay reads the files before it looks for a display
    code = main(["replay", "--net", str(t_net.net), "--routes", str(tmp_path / "none.rou.xml")])
    _refused(code, capsys.readouterr().err, "routes='{tmp}/none.rou.xml': must hold a "
             "vehicle, trip or flow (it has none)", tmp_path, t_net, before)
