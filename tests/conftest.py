"""Shared test fixtures: models built in code, the shared UR10e data (skipped when absent, required under CI)."""

from __future__ import annotations

import os

# BLAS threads on a shared 2-core machine make small QR/LS problems 5-30x slower: one thread in tests.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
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


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
