"""Shared test fixtures: models built in code, the shared UR10e data (skipped when absent, required under CI), one
finished tiny run, BLAS pinned to one thread in the test process.

What a test needs and may lack goes through :func:`require`: a skip on a developer's machine, a failure under
``CI=true``, where everything declared is installed. Only what is genuinely optional (a CUDA GPU) is a plain skip."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from benchmark.data.ur10e import default_root

REPO = Path(__file__).resolve().parents[1]
UR10E_DIR = default_root()  # the one definition of where the UR10e data lives ($TORQUEBENCH_UR10E or ../shared)


def under_ci() -> bool:
    """``CI=true``: every declared dependency and tool is installed (``make setup`` installs the ``test`` and ``ray``
    extras; ``.ci/run`` installs chromium and poppler-utils), so nothing a test needs may be missing."""
    return os.environ.get("CI", "").lower() == "true"


def require(present: object, reason: str) -> None:
    """Nothing when ``present`` is true; else skip the test with ``reason`` (what is missing and how to get it), or,
    under ``CI=true``, fail it: there the skip would hide a path that CI is there to check. For a declared
    dependency (the ``test`` and ``ray`` extras), a tool CI installs, the shared data and the C compiler; what is
    genuinely optional (a CUDA GPU) stays a plain ``pytest.skip``."""
    if present:
        return
    if under_ci():
        pytest.fail(f"CI=true but {reason}")
    pytest.skip(reason)


def require_shared(path: Path) -> Path:
    """Return ``path`` if it exists; skip with a reason if not; fail under ``CI=true`` (CI always has it)."""
    require(path.exists(), f"shared data not found at {path} (it lives outside the repository; see README 'Real data')")
    return path


@pytest.fixture(scope="session")
def ur10e_urdf() -> Path:
    return require_shared(UR10E_DIR / "ur10e.urdf")


@pytest.fixture(scope="session")
def ur10e_dir() -> Path:
    return require_shared(UR10E_DIR)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """The output folder of one finished run of the tiny configuration (:data:`tests.test_run_integrity.TINY`: one
    split, the forecast task, persistence, ARX and a 2-epoch CNN-TCN, one seed, serial; ~10 s), shared by every test
    that reads a finished run. Never written to: a test that changes a run works on a copy (:func:`copy_run`)."""
    from benchmark.experiment import Runner
    from tests.test_run_integrity import tiny_cfg

    out = tmp_path_factory.mktemp("tiny_run")
    Runner(tiny_cfg(), out).run()
    return out


def copy_run(run: Path, dest: Path, only: tuple[str, ...] = ()) -> Path:
    """A copy of the run folder ``run`` at ``dest`` (only the entries named in ``only`` when given, e.g.
    ``("units",)``: the finished units and nothing the stages after them wrote); the run's lock file is not copied."""
    import shutil

    dest.mkdir(parents=True)
    for p in run.iterdir():
        if p.name.startswith(".run.") or (only and p.name not in only):
            continue
        (shutil.copytree if p.is_dir() else shutil.copy2)(p, dest / p.name)
    return dest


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
