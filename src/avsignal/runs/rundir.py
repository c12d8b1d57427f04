"""One simulation run into a run directory, written atomically; the sumo-gui replay.

Everything is produced in a staging folder beside the run directory and moved in only
when the run has finished, so a failed or interrupted run overwrites nothing; the staging
folders of killed runs are removed by the next run on the same ``--out``. A run directory
is self-contained: every path in its files is relative to it (``config.json``'s
``sumo_command`` runs from inside it with SUMO on PATH).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import avsignal
from avsignal.config import (
    ConfigError,
    PathError,
    Scenario,
    check_seed,
    path_error,
    reason,
    run_blocks,
    scenario_from_dict,
)
from avsignal.controllers import check_policy_arg, make_controller
from avsignal.files import Staging, check_out_dir, file_sha256, out_path
from avsignal.kernel.gui import LightPainter, check_display, check_gui_args, gui_options
from avsignal.kernel.loop import ControlLoop, RunResult, run
from avsignal.kernel.sumo import sumo_version
from avsignal.measures import metrics

RUN_FILES = ("config.json", "blocks.csv", "vehicles.csv", "summary.json", "tripinfo.xml",
             "tls_states.xml", "statistics.xml", "routes.rou.xml", "tls_output.add.xml",
             "avsignal.net.xml")
SUMO_OUTPUTS = ("tripinfo.xml", "tls_states.xml", "statistics.xml")


def _policy_ref(policy: Path, out: Path) -> str:
    """The policy's path relative to the run directory (which it is read from later)."""
    return os.path.relpath(Path(policy).resolve(), Path(out).resolve())


def run_config(scenario: Scenario, controller: str, seed: int, duration: float,
               sumo_command: list[str], policy: Path | None = None,
               out: Path | None = None) -> dict:
    """config.json: the whole resolved configuration and the versions that produced it
    (``policy.path`` relative to ``out``, the run directory)."""
    return {
        "schema_version": 1,
        "scenario": scenario.to_dict(),
        "controller": controller,
        "seed": seed,
        "duration": duration,
        "policy": None if policy is None else {
            "path": _policy_ref(policy, out) if out is not None else str(policy),
            "sha256": file_sha256(policy, "--policy", "a readable policy file")},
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
    except (OSError, ValueError):
        return False
    want = run_config(scenario, controller, seed, duration, [], policy)
    keys = ("controller", "seed", "duration", "versions")
    try:  # read back with today's defaults: a field added since, at its default, is the same
        same = isinstance(cfg, dict) and scenario_from_dict(cfg.get("scenario"),
                                                            base=Scenario()) == scenario
    except ConfigError:
        same = False
    return (same and all(cfg.get(k) == want[k] for k in keys)
            and (cfg.get("policy") or {}).get("sha256") == (want["policy"] or {}).get("sha256")
            and (Path(out) / "summary.json").exists())


def _relative_command(command: list[str], staging: Path) -> list[str]:
    """SUMO's command with the staging folder's paths relative to the run directory, and
    the program by its name (``sumo``: the one on PATH, SUMO of ``versions.sumo``)."""
    prefix = str(staging.resolve()) + os.sep
    return [Path(command[0]).name] + [arg.replace(prefix, "") for arg in command[1:]]


def _relative_header(path: Path, staging: Path) -> None:
    """SUMO's XML output opens with a comment holding its options, the staging folder's
    absolute paths among them: rewrite that comment with the paths relative to the run
    directory (the data after it is copied unchanged)."""
    prefix = (str(staging.resolve()) + os.sep).encode()
    if not path.exists():
        return
    with open(path, "rb") as src:
        head = src.read(1 << 16)
        end = head.find(b"-->")
        if end < 0 or prefix not in head[:end]:
            return
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as dst:
                dst.write(head[:end].replace(prefix, b"") + head[end:])
                shutil.copyfileobj(src, dst, 1 << 20)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def write_run_dir(result: RunResult, loop: ControlLoop, staging: Staging,
                  policy: Path | None = None) -> None:
    """Tables and summary into the staging folder, then the folder swapped in as ``out``
    (:meth:`Staging.swap_into`: no run is ever a mix of two)."""
    folder = staging.path
    blocks = metrics.blocks_frame(result)
    vehicles = metrics.vehicles_frame(result)
    metrics.write_csv(folder / "blocks.csv", blocks)
    metrics.write_csv(folder / "vehicles.csv", vehicles)
    metrics.write_json(folder / "summary.json", metrics.summary(result, blocks, vehicles))
    metrics.write_json(folder / "config.json", run_config(
        result.scenario, result.controller, result.seed, result.duration,
        _relative_command(loop.sumo_run.command(), folder), policy, staging.out))
    for name in SUMO_OUTPUTS:
        _relative_header(folder / name, folder)
    staging.swap_into()


def _staging(out: Path) -> Staging:
    """The staging folder of a run into ``out`` (its parents made as needed)."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise path_error("--out", out, "in a writable directory", exc) from None
    try:
        return Staging(out)
    except OSError as exc:
        raise PathError(f"--out={str(out)!r}: must be in a writable directory (cannot create "
                        f"files in {str(out.parent)!r}: {exc.strerror})") from None


def simulate(scenario: Scenario, controller_name: str, seed: int, duration: float, out: Path,
             overwrite: bool = False, progress: bool = False,
             policy: Path | None = None) -> RunResult:
    """Run ``controller_name`` on ``scenario`` headless and write the run directory ``out``.

    Every bad input, including an unwritable ``out``, is a ConfigError before SUMO starts;
    a file-system error during the run is a :class:`PathError` naming the path."""
    out = out_path(out)
    try:  # first: a killed run's previous run, put aside by --overwrite, comes back here
        Staging.clean(out)
    except OSError:
        pass  # an unreadable folder: check_out_dir says what is wrong with it
    check_out_dir(out, overwrite)
    check_policy_arg(policy, controller_name)
    check_seed(seed)
    run_blocks(scenario, duration)
    controller = make_controller(controller_name, scenario, policy=policy)
    staging = _staging(out)
    try:
        loop = ControlLoop(scenario, seed, duration, staging.path,
                           program=controller.program)
        result = run(loop, controller, progress=progress)
        write_run_dir(result, loop, staging, policy)
        return result
    except OSError as exc:
        raise PathError(f"--out={str(out)!r}: the run could not be written ({reason(exc)})"
                        ) from None
    finally:
        staging.release()


def replay(scenario: Scenario, controller_name: str, seed: int, duration: float,
           policy: Path | None = None, screenshot: Path | None = None,
           delay_ms: int = 20) -> RunResult:
    """The same run in sumo-gui, driven through traci: the lights, the AVs (blue) and the
    HDVs (yellow) around the junction. ``screenshot`` saves the view at the end.

    Checks the display first (:func:`check_display`), then every argument, before
    sumo-gui starts."""
    check_display()
    check_policy_arg(policy, controller_name)
    check_gui_args(delay_ms, screenshot)
    check_seed(seed)
    run_blocks(scenario, duration)
    controller = make_controller(controller_name, scenario, policy=policy)
    with tempfile.TemporaryDirectory(prefix="avsignal-replay-") as tmp:
        g = scenario.geometry
        zoom = 100.0 * 2000.0 / (2 * g.control_zone + g.box)  # the box and ~250 m of CZ
        extra = gui_options(Path(tmp), zoom, (0.0, 0.0), delay_ms)
        lights = LightPainter(scenario)
        loop = ControlLoop(scenario, seed, duration, Path(tmp) / "run", gui=True,
                           sumo_extra=extra, on_step=lights,
                           program=controller.program)
        try:
            obs = loop.reset()
            while not loop.done:
                if screenshot is not None and loop.block == loop.n_blocks - 1:
                    assert loop.sim is not None, "reset() started SUMO"
                    loop.sim.screenshot(Path(screenshot).resolve())  # taken at the next step
                obs = loop.step_block(controller.decide(obs))
            return loop.result(controller.name)
        finally:
            loop.close()
