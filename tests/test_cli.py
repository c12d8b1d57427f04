"""The avsignal command: exit status 2 and one line for bad input, nothing overwritten."""

import json
import subprocess
import sys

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


@pytest.mark.parametrize("args,message", [
    (["--duration", "100"], "--duration=100.0: must be a whole positive multiple"),
    (["--seed", "-3"], "--seed=-3: must be an integer in [0, 2^31 - 1]"),
    (["--seed", "4294967296"], "--seed=4294967296: must be an integer in [0, 2^31 - 1]"),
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
