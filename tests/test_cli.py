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
