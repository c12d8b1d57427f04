"""One simulation run into a run directory, written atomically.

Everything is produced in a staging folder beside the run directory and moved in only
when the run has finished, so a failed or interrupted run overwrites nothing.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import avsignal
from avsignal import metrics
from avsignal.config import ConfigError, Scenario
from avsignal.controllers import make_controller
from avsignal.loop import ControlLoop, RunResult, run
from avsignal.sumo import sumo_version

RUN_FILES = ("config.json", "blocks.csv", "vehicles.csv", "summary.json", "tripinfo.xml",
             "tls_states.xml", "statistics.xml", "routes.rou.xml", "tls_output.add.xml")


def check_out_dir(out: Path, overwrite: bool) -> None:
    """A ConfigError unless ``out`` is new, empty, or may be overwritten."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out={str(out)!r}: must be a directory, not a file")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"--out={str(out)!r}: must be a new or empty directory "
                          "(or pass --overwrite)")


def run_config(scenario: Scenario, controller: str, seed: int, duration: float,
               sumo_command: list[str]) -> dict:
    """config.json: the whole resolved configuration and the versions that produced it."""
    return {
        "schema_version": 1,
        "scenario": scenario.to_dict(),
        "controller": controller,
        "seed": seed,
        "duration": duration,
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()},
        "sumo_command": sumo_command,
    }


def _relative_command(command: list[str], staging: Path) -> list[str]:
    """SUMO's command with the staging folder's paths relative to the run directory."""
    prefix = str(staging.resolve()) + os.sep
    return [arg.replace(prefix, "") for arg in command]


def write_run_dir(result: RunResult, loop: ControlLoop, staging: Path, out: Path) -> None:
    """Tables and summary into ``staging``, then ``staging`` swapped in as ``out``.

    An existing ``out`` (``--overwrite``) is renamed aside first and removed only once the
    new run is in place, so no run is ever a mix of two.
    """
    blocks = metrics.blocks_frame(result)
    vehicles = metrics.vehicles_frame(result)
    metrics.write_csv(staging / "blocks.csv", blocks)
    metrics.write_csv(staging / "vehicles.csv", vehicles)
    metrics.write_json(staging / "summary.json", metrics.summary(result, blocks, vehicles))
    metrics.write_json(staging / "config.json", run_config(
        result.scenario, result.controller, result.seed, result.duration,
        _relative_command(loop.sumo_run.command(), staging)))
    staging.chmod(0o755)  # mkdtemp makes it private
    backup = None
    if out.exists():
        backup = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, backup)
    os.replace(staging, out)
    if backup is not None:
        shutil.rmtree(backup)


def simulate(scenario: Scenario, controller_name: str, seed: int, duration: float, out: Path,
             overwrite: bool = False, progress: bool = False,
             policy: Path | None = None) -> RunResult:
    """Run ``controller_name`` on ``scenario`` headless and write the run directory ``out``."""
    out = Path(out)
    check_out_dir(out, overwrite)
    controller = make_controller(controller_name, scenario, policy=policy)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.staging-", dir=out.parent))
    try:
        loop = ControlLoop(scenario, seed, duration, staging)
        result = run(loop, controller, progress=progress)
        write_run_dir(result, loop, staging, out)
        return result
    finally:
        shutil.rmtree(staging, ignore_errors=True)
