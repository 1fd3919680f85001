"""Shared fixtures: where the shared mocap lives, a session-wide cached CMU set."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"


def _cache_dir() -> Path:
    # One cache for the whole test session, inside the repository's ignored cache/.
    return Path(os.environ.get("NIFTY_TEST_CACHE", REPO / "cache" / "test"))


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    if not SHARED_CMU.is_dir():
        pytest.skip("../shared/mocap/cmu is not present")
    return SHARED_CMU


@pytest.fixture(scope="session")
def cmu_dataset(cmu_dir):
    from core.factory.mocap.cached_set import load_mocap_dataset

    return load_mocap_dataset(cmu_dir, _cache_dir())


# bpy 4.5 can deadlock in its C++ exit handlers once it has done real scene work (the
# audio device's delayed-close thread waits on a condition the exit destroys). Once
# pytest has finished and reported, leave without running them, keeping pytest's status.
_EXIT_STATUS: list[int | None] = [None]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)


def pytest_unconfigure(config):
    import atexit
    import sys

    def _hard_exit():
        if _EXIT_STATUS[0] is not None and "bpy" in sys.modules:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(_EXIT_STATUS[0])

    atexit.register(_hard_exit)
