"""Controllers plug into the one control loop through ``decide(observation) -> Pair``.

``CONTROLLERS`` maps the CLI names to factories taking the scenario; a new controller
is one class with a ``name`` and ``decide``, plus one entry here.
"""

from __future__ import annotations

from collections.abc import Callable

from avsignal.config import ConfigError, Scenario
from avsignal.controllers.fixed import FixedTimeController

__all__ = ["CONTROLLERS", "Controller", "make_controller"]
from avsignal.loop import Controller

CONTROLLERS: dict[str, Callable[[Scenario], Controller]] = {
    "fixed": FixedTimeController.from_scenario,
}


def make_controller(name: str, scenario: Scenario) -> Controller:
    """The controller called ``name`` for ``scenario``; a ConfigError for an unknown name."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ConfigError(
            f"--controller={name!r}: must be one of {', '.join(CONTROLLERS)}") from None
    return factory(scenario)
