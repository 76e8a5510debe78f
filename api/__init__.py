"""kickflip: a trajectory-optimisation trick planner for the skateboard kickflip."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("kickflip")
except PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
    __version__ = "0+unknown"
