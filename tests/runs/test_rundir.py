"""Run directories against the real SUMO: self-contained, and no leftovers from killed runs
or from environments never closed."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from avsignal.cli import main
from avsignal.config import scenario, scenario_from_dict
from avsignal.files import Staging
from avsignal.learning.env import TEMP_PREFIX, AVSignalEnv
from avsignal.learning.qlearning import QTable, save_policy
from avsignal.runs.rundir import RUN_FILES, SUMO_OUTPUTS, simulate
from avsignal.world.network import sumo_binary
from helpers import check_never_inserted_counted

REPO = Path(__file__).resolve().parents[2]


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_a_run_directory_is_self_contained_and_its_sumo_command_reruns_in_it(tmp_path):
    policy = tmp_path / "train" / "policy.json"
    policy.parent.mkdir()
    save_policy(policy, QTable({(0, 0, 0, 0, 0, 1): np.array([0.0, 1.0])}), scenario("50av"),
                {"seed": 1}, "SUMO 1.28.0")
    run = tmp_path / "eval" / "run"
    simulate(scenario("50av"), "qlearning", 1, 60.0, run, policy=policy)
    assert sorted(p.name for p in run.iterdir()) == sorted(RUN_FILES)
    # no path of the machine in any file: not the staging folder, tmp_path or the repository
    for name, data in _tree(run).items():
        text = data.decode()
        for needle in (str(tmp_path), ".staging-", str(REPO)):
            assert needle not in text, (name, needle)
    config = json.loads((run / "config.json").read_text())
    assert (run / config["policy"]["path"]).resolve() == policy.resolve()
    assert config["policy"]["path"] == os.path.join("..", "..", "train", "policy.json")
    # moved elsewhere, the run directory still runs SUMO's command from inside itself
    moved = tmp_path / "elsewhere" / "moved"
    shutil.copytree(run, moved)
    for name in SUMO_OUTPUTS:
        (moved / name).unlink()
    cmd = config["sumo_command"]
    assert cmd[0] == "sumo"
    env = dict(os.environ, PATH=f"{Path(sumo_binary('sumo')).parent}{os.pathsep}"
                                f"{os.environ['PATH']}")
    res = subprocess.run(cmd, cwd=moved, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    for name in SUMO_OUTPUTS:
        assert (moved / name).stat().st_size > 0, name
    assert "<tlsState " in (moved / "tls_states.xml").read_text()
    assert "tripinfo id=" in (moved / "tripinfo.xml").read_text()


def test_arrivals_held_back_by_n_max_count_in_the_measures_of_every_net(tmp_path):
    # 10 vehicles at most: the arrivals beyond wait in SUMO's insertion queue, the last of
    # them never inserted; vehicles.csv and summary.json have them as on a user's net
    sc = scenario_from_dict({"demand": {"n_max": 10}}, base=scenario("50av"))
    simulate(sc, "fixed", 1001, 150.0, tmp_path / "run")
    check_never_inserted_counted(tmp_path / "run", 150.0)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    # Eq. 2's measures beside them, under their own names
    assert s["eq2_waiting_s"]["all"] > 0 and s["eq2_delay_s"] > s["eq2_waiting_s"]["all"]
    assert "mean_waiting_time" not in s and "mean_total_delay" not in s


def _wait_for(predicate, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_the_next_run_removes_what_a_killed_run_left(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "avsignal.cli", "simulate", "--duration",
                             "3600", "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        started = _wait_for(lambda: any(tmp_path.glob(".run.staging-*/routes.rou.xml")))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert started
    left = sorted(p.name for p in tmp_path.iterdir())
    assert len(left) == 2 and not out.exists()  # the staging folder and its lock
    assert main(["simulate", "--duration", "15", "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert sorted(p.name for p in out.iterdir()) == sorted(RUN_FILES)


def test_a_run_killed_between_the_two_renames_gets_the_previous_run_back(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "15", "--seed", "2", "--out", str(out)]) == 0
    before = _tree(out)
    # what --overwrite leaves when killed after moving the old run aside: its lock (no
    # longer held), its staging folder and the old run as <staging>.old
    dead = Staging(out)
    (dead.path / "blocks.csv").write_text("half")
    os.replace(out, dead.path.with_name(dead.path.name + ".old"))
    os.close(dead._fd)  # the process dies: its lock is free, its files stay
    assert not out.exists()
    # a live run's staging folder beside it must survive the cleaning
    live = Staging(out)
    try:
        assert Staging.clean(out) == [dead.path]
        assert _tree(out) == before  # the previous run is back, whole
        assert live.path.is_dir() and live.lock.exists()
    finally:
        live.release()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


ENV_SCRIPT = """
import sys
from avsignal.config import scenario
from avsignal.learning.env import AVSignalEnv
env = AVSignalEnv(scenario("50av"), seed=1, episode_blocks=2)
env.reset()
env.step(0)
print(env.work_dir, flush=True)
if sys.argv[1] == "hang":
    import time
    time.sleep(600)
"""


def test_an_env_never_closed_leaves_no_temporary_folder(tmp_path, monkeypatch):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    res = subprocess.run([sys.executable, "-c", ENV_SCRIPT, "exit"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    work = Path(res.stdout.strip())
    assert work.parent == tmp_path and work.name.startswith(TEMP_PREFIX)
    assert not work.exists() and list(tmp_path.iterdir()) == []
    # killed (no exit handlers run): the next environment removes the folder
    proc = subprocess.Popen([sys.executable, "-c", ENV_SCRIPT, "hang"], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        work = Path(proc.stdout.readline().strip())
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    assert work.is_dir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    fresh = AVSignalEnv(scenario("50av"), seed=1, episode_blocks=2)
    try:
        assert not work.exists() and fresh.work_dir.is_dir()
    finally:
        fresh.close()
    assert list(tmp_path.iterdir()) == []
