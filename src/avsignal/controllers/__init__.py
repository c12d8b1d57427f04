"""Controllers plug into the one control loop through ``decide(observation) -> Pair``.

``CONTROLLERS`` maps the CLI names to factories taking the scenario; a new controller
is one class with a ``name`` and ``decide``, plus one entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from avsignal.config import ConfigError, Scenario
from avsignal.controllers.actuated import ActuatedController
from avsignal.controllers.cyclic import CyclicController
from avsignal.controllers.fixed import FixedTimeController
from avsignal.controllers.maxpressure import MaxPressureController
from avsignal.controllers.qlearning import QLearningController, load_policy

__all__ = ["CONTROLLERS", "Controller", "make_controller"]
from avsignal.loop import Controller


def _qlearning(scenario: Scenario, policy: Path | None = None) -> Controller:
    if policy is None:
        raise ConfigError("--policy=None: must name a policy.json for --controller qlearning")
    loaded = load_policy(policy)
    loaded.check_compatible(scenario, f"--policy={str(policy)!r}")
    return QLearningController(loaded)


CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "fixed": lambda scenario, policy=None: FixedTimeController.from_scenario(scenario),
    "cyclic": lambda scenario, policy=None: CyclicController.from_scenario(scenario),
    "actuated": lambda scenario, policy=None: ActuatedController.from_scenario(scenario),
    "maxpressure": lambda scenario, policy=None: MaxPressureController.from_scenario(scenario),
    "qlearning": _qlearning,
}


def make_controller(name: str, scenario: Scenario, policy: Path | None = None) -> Controller:
    """The controller called ``name`` for ``scenario``; a ConfigError for an unknown name."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ConfigError(
            f"--controller={name!r}: must be one of {', '.join(CONTROLLERS)}") from None
    return factory(scenario, policy=policy)
