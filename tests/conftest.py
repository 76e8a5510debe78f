"""Suite-wide setup: compiled CasADi libraries go to a private temporary cache, never the user's
``~/.cache/kickflip`` (tests that study the cache set their own folder on top of this)."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest


def pytest_collection_modifyitems(config, items):
    """A ``study`` test is ``slow`` as well (so ``-m "not slow"``, the fast lane, leaves it out)."""
    for item in items:
        if item.get_closest_marker("study") is not None:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session", autouse=True)
def _private_compile_cache():
    if "KICKFLIP_CACHE_DIR" in os.environ:
        yield
        return
    folder = tempfile.mkdtemp(prefix="kickflip-test-cache-")
    os.environ["KICKFLIP_CACHE_DIR"] = folder
    try:
        yield
    finally:
        os.environ.pop("KICKFLIP_CACHE_DIR", None)
        shutil.rmtree(folder, ignore_errors=True)
