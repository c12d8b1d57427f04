"""avsignal: delayed-action Q-learning signal control with energy-optimal AVs, on SUMO."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("avsignal")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

ENV_ID = "avsignal/Intersection-v0"  # gymnasium.make(ENV_ID, scenario="50av", seed=1, ...)


def _register_env() -> None:
    """Register :class:`avsignal.learning.env.AVSignalEnv` with gymnasium as ``ENV_ID``.

    gymnasium >= 1.0 no longer reads plugin entry points: a package registers its envs
    when it is imported (as ale_py and minigrid do). Only gymnasium's registry changes;
    the entry point is a string, so nothing of the environment (SUMO, the loop) is imported.
    """
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is a dependency; without it there is nothing to register
        return
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="avsignal.learning.env:AVSignalEnv")


_register_env()
