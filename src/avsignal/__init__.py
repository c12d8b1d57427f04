"""avsignal: delayed-action Q-learning signal control with energy-optimal AVs, on SUMO."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("avsignal")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"
