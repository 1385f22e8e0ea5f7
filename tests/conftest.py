"""Shared test fixtures: models built in code, the shared UR10e data (skipped when absent, required under CI), BLAS
pinned to one thread in the test process."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from benchmark.data.ur10e import default_root

REPO = Path(__file__).resolve().parents[1]
UR10E_DIR = default_root()  # the one definition of where the UR10e data lives ($TORQUEBENCH_UR10E or ../shared)


def require_shared(path: Path) -> Path:
    """Return ``path`` if it exists; skip with a reason if not; fail under ``CI=true`` (CI always has it)."""
    if path.exists():
        return path
    msg = f"shared data not found at {path} (it lives outside the repository; see README 'Real data')"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true but {msg}")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def ur10e_urdf() -> Path:
    return require_shared(UR10E_DIR / "ur10e.urdf")


@pytest.fixture(scope="session")
def ur10e_dir() -> Path:
    return require_shared(UR10E_DIR)


@pytest.fixture(autouse=True)
def _blas_one_thread():
    """BLAS at one thread in this process (threadpoolctl, what every ``python -m benchmark`` command does), never
    through the environment: subprocesses of the tests see the user's environment. Small least-squares problems
    otherwise run 5-40x slower on a busy 2-core machine. A run pins its own threads on top of this."""
    import scipy.linalg  # noqa: F401 - its own BLAS, loaded so that the limit covers it
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


class LogMessages:
    """A live view of the messages the project logged during a test (``caplog`` at INFO): iterate, compare, count."""

    def __init__(self, caplog) -> None:
        self._caplog = caplog

    def __iter__(self):
        return iter(self._caplog.messages)

    def __len__(self) -> int:
        return len(self._caplog.messages)

    def __getitem__(self, i):
        return self._caplog.messages[i]

    def __eq__(self, other) -> bool:
        return list(self) == list(other)

    def __repr__(self) -> str:
        return repr(list(self))

    def clear(self) -> None:
        self._caplog.clear()


@pytest.fixture
def logs(caplog) -> LogMessages:
    """What the code under test logged (:mod:`logging`, INFO and above), as a live list of messages."""
    import logging

    caplog.set_level(logging.INFO)
    return LogMessages(caplog)
