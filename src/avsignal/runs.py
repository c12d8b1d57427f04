"""One simulation run into a run directory, written atomically.

Everything is produced in a staging folder beside the run directory and moved in only
when the run has finished, so a failed or interrupted run overwrites nothing.
"""

from __future__ import annotations

import hashlib
import json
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
               sumo_command: list[str], policy: Path | None = None) -> dict:
    """config.json: the whole resolved configuration and the versions that produced it."""
    return {
        "schema_version": 1,
        "scenario": scenario.to_dict(),
        "controller": controller,
        "seed": seed,
        "duration": duration,
        "policy": None if policy is None else {
            "path": str(policy), "sha256": hashlib.sha256(Path(policy).read_bytes()).hexdigest()},
        "versions": {"avsignal": avsignal.__version__, "sumo": sumo_version()},
        "sumo_command": sumo_command,
    }


def run_is_complete(out: Path, scenario: Scenario, controller: str, seed: int,
                    duration: float, policy: Path | None = None) -> bool:
    """``out`` holds a finished run of this very configuration (and policy file), made by the
    same avsignal and SUMO versions, so a pipeline may reuse it instead of running it again.
    (The source itself is not compared: after changing the simulation code, clear the runs.)"""
    try:
        cfg = json.loads((Path(out) / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    want = run_config(scenario, controller, seed, duration, [], policy)
    keys = ("scenario", "controller", "seed", "duration", "versions")
    return (all(cfg.get(k) == want[k] for k in keys)
            and (cfg.get("policy") or {}).get("sha256") == (want["policy"] or {}).get("sha256")
            and (Path(out) / "summary.json").exists())


def _relative_command(command: list[str], staging: Path) -> list[str]:
    """SUMO's command with the staging folder's paths relative to the run directory."""
    prefix = str(staging.resolve()) + os.sep
    return [arg.replace(prefix, "") for arg in command]


def write_run_dir(result: RunResult, loop: ControlLoop, staging: Path, out: Path,
                  policy: Path | None = None) -> None:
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
        _relative_command(loop.sumo_run.command(), staging), policy))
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
        loop = ControlLoop(scenario, seed, duration, staging,
                           program=getattr(controller, "program", None))
        result = run(loop, controller, progress=progress)
        write_run_dir(result, loop, staging, out, policy)
        return result
    finally:
        shutil.rmtree(staging, ignore_errors=True)


GUI_SETTINGS = """<viewsettings>
    <scheme name="avsignal">
        <background backgroundColor="white" showGrid="0"/>
        <edges laneEdgeMode="0" laneShowBorders="1" showLinkDecals="1"
               laneWidthExaggeration="3"/>
        <vehicles vehicleMode="0" vehicleQuality="2" vehicle_exaggeration="2" vehicle_minSize="2"
                  showBlinker="1"/>
        <pois poiSize="6" poi_exaggeration="1"/>
        <junctions junctionMode="0" drawLinkTLIndex="0" drawLinkJunctionIndex="0"
                   junction_exaggeration="1"/>
    </scheme>
    <viewport zoom="{zoom}" x="0" y="0"/>
    <delay value="{delay}"/>
</viewsettings>
"""


class _LightPainter:
    """Four big lamps beside the stop lines in sumo-gui, painted with the light's state."""

    COLORS = {"G": (0, 200, 0, 255), "g": (0, 200, 0, 255), "y": (255, 190, 0, 255),
              "r": (230, 0, 0, 255)}
    HEADING = {1: (1, 0), 2: (0, 1), 3: (-1, 0), 4: (0, -1)}  # arm j's direction of travel

    def __init__(self, scenario: Scenario) -> None:
        self.box = scenario.geometry.box
        self.last: str | None = None

    def __call__(self, sim, state: str) -> None:
        if self.last is None:
            for j, (hx, hy) in self.HEADING.items():
                back, right = self.box / 2 + 8.0, 9.0  # before the line, right of the lane
                sim.add_poi(f"lamp{j}", -back * hx + right * hy, -back * hy - right * hx,
                            self.COLORS[state[j - 1]])
        elif state != self.last:
            for j in self.HEADING:
                if state[j - 1] != self.last[j - 1]:
                    sim.set_poi_color(f"lamp{j}", self.COLORS[state[j - 1]])
        self.last = state


def replay(scenario: Scenario, controller_name: str, seed: int, duration: float,
           policy: Path | None = None, screenshot: Path | None = None,
           delay_ms: int = 20) -> RunResult:
    """The same run in sumo-gui, driven through traci: the lights, the AVs (blue) and the
    HDVs (yellow) around the junction. ``screenshot`` saves the view at the end."""
    controller = make_controller(controller_name, scenario, policy=policy)
    with tempfile.TemporaryDirectory(prefix="avsignal-replay-") as tmp:
        settings = Path(tmp) / "view.xml"
        g = scenario.geometry
        zoom = 100.0 * 2000.0 / (2 * g.control_zone + g.box)  # the box and ~250 m of CZ
        settings.write_text(GUI_SETTINGS.format(zoom=f"{zoom:.0f}", delay=delay_ms))
        extra = ("--gui-settings-file", str(settings), "--start", "true",
                 "--quit-on-end", "true", "--window-size", "1000,1000")
        lights = _LightPainter(scenario)
        loop = ControlLoop(scenario, seed, duration, Path(tmp) / "run", gui=True,
                           sumo_extra=extra, on_step=lights,
                           program=getattr(controller, "program", None))
        try:
            obs = loop.reset()
            while not loop.done:
                if screenshot is not None and loop.block == loop.n_blocks - 1:
                    loop.sim.screenshot(Path(screenshot).resolve())  # taken at the next step
                obs = loop.step_block(controller.decide(obs))
            return loop.result(controller.name)
        finally:
            loop.close()
