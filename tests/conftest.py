"""Suite-wide setup: compiled CasADi libraries go to a private temporary cache, never the user's
``~/.cache/kickflip`` (tests that study the cache set their own folder on top of this)."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest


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
