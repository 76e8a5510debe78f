"""kickflip: a trajectory-optimisation trick planner for the skateboard kickflip."""


def __getattr__(name: str) -> str:
    # the version is looked up on first use: importlib.metadata costs every command's start-up
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("kickflip")
        except PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
            return "0+unknown"
    raise AttributeError(f"module 'kickflip' has no attribute {name!r}")
