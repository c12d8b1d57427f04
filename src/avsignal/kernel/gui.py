"""sumo-gui, for the replays and the environment's rendering: its view settings, the check
that a display answers, the arguments a replay takes, and lamps that paint the light.

Only sumo-gui's side: the run itself goes through :mod:`avsignal.kernel.sumo` (traci).
"""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path

from avsignal.config import ConfigError, Scenario, short
from avsignal.world import network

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
    <viewport zoom="{zoom}" x="{x}" y="{y}"/>
    <delay value="{delay}"/>
</viewsettings>
"""


class LightPainter:
    """Four big lamps beside the stop lines in sumo-gui, painted with the light's state."""

    COLORS = {"G": (0, 200, 0, 255), "g": (0, 200, 0, 255), "y": (255, 190, 0, 255),
              "r": (230, 0, 0, 255)}
    HEADING = network.HEADING  # arm j's direction of travel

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


XVFB_HINT = "headless, run it under a virtual display: xvfb-run -a avsignal replay ..."


def _x_server_answers(display: str, timeout: float) -> bool:
    """Whether an X server accepts a connection for ``display`` ('[host]:N[.screen]')."""
    host, _, rest = display.rpartition(":")
    number = rest.split(".")[0]
    if not number.isdigit() or host.startswith("/"):
        return True  # a form this check does not know (e.g. a launchd socket path): let it be
    n = int(number)
    if host in ("", "unix"):
        addresses: list[tuple[socket.AddressFamily, str | tuple[str, int]]] = [
            (socket.AF_UNIX, f"\0/tmp/.X11-unix/X{n}"),  # Linux's abstract socket
                     (socket.AF_UNIX, f"/tmp/.X11-unix/X{n}")]
    else:
        addresses = [(socket.AF_INET6 if ":" in host else socket.AF_INET, (host, 6000 + n))]
    for family, address in addresses:
        try:
            with socket.socket(family, socket.SOCK_STREAM) as sock:
                sock.settimeout(timeout)
                sock.connect(address)
                return True
        except OSError:
            continue
    return False


def check_display(environ: dict[str, str] | None = None, timeout: float = 2.0) -> None:
    """A ConfigError, within ``timeout`` seconds, unless sumo-gui can open its window: on
    X11 systems ``DISPLAY`` must name an X server that answers (Windows needs nothing)."""
    if sys.platform == "win32":
        return
    env = os.environ if environ is None else environ
    display = env.get("DISPLAY", "")
    if not display:
        raise ConfigError(f"DISPLAY='': must name a display for sumo-gui (none is set); "
                          f"{XVFB_HINT}")
    if sys.platform != "darwin" and not _x_server_answers(display, timeout):
        raise ConfigError(f"DISPLAY={display!r}: must name a display for sumo-gui (no X "
                          f"server answers there); {XVFB_HINT}")


MAX_GUI_DELAY = 10_000  # [ms] sumo-gui's delay per step: 10 s a step is already a slide show


def check_gui_args(delay_ms: int, screenshot: Path | None) -> None:
    """A ConfigError unless ``delay_ms`` is a sumo-gui delay and ``screenshot`` a file
    name in a writable directory (checked before sumo-gui starts)."""
    if isinstance(delay_ms, bool) or not isinstance(delay_ms, int) or not (
            0 <= delay_ms <= MAX_GUI_DELAY):
        raise ConfigError(f"--delay={short(delay_ms)}: must be an integer in "
                          f"[0, {MAX_GUI_DELAY}] ms")
    if screenshot is not None:
        shot = Path(screenshot)
        folder = shot.resolve().parent
        if shot.name in ("", "..") or not folder.is_dir() or not os.access(folder, os.W_OK):
            raise ConfigError(f"--screenshot={str(shot)!r}: must be a file name in a "
                              "writable directory")


def gui_options(folder: Path, zoom: float, centre: tuple[float, float],
                delay_ms: int, window: str = "1000,1000") -> tuple[str, ...]:
    """sumo-gui's options for a replay: the view (written into ``folder``) at ``zoom``
    [%] around ``centre`` (x, y [m]), started at once, closed at the end, in a ``window``
    of "width,height" pixels."""
    settings = folder / "view.xml"
    settings.write_text(GUI_SETTINGS.format(zoom=f"{zoom:.0f}", x=f"{centre[0]:.1f}",
                                            y=f"{centre[1]:.1f}", delay=delay_ms))
    return ("--gui-settings-file", str(settings), "--start", "true",
            "--quit-on-end", "true", "--window-size", window)
