"""Layout of :mod:`identification`: the C kernel as a packaged ``.c`` file, one concern per module."""

from __future__ import annotations

import fnmatch
import warnings
from pathlib import Path

import pytest

from identification import _fast

REPO = Path(__file__).resolve().parents[1]


# --- the C kernel source --------------------------------------------------------------------------------------------
def test_kernel_source_is_the_packaged_c_file() -> None:
    path = REPO / "identification" / _fast.SOURCE_NAME
    raw = path.read_bytes()
    assert _fast.c_source().encode("ascii") == raw  # the build hash covers exactly these bytes
    assert b"int tb_torque_regressor(" in raw and b"int tb_observation_matrix(" in raw
    assert "C_SOURCE" not in (REPO / "identification" / "_fast.py").read_text()  # no second copy as a string


def test_kernel_source_is_package_data() -> None:
    """A wheel carries ``_fast.c``: ``pyproject.toml`` names it in the identification package's data."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())
    globs = cfg["tool"]["setuptools"]["package-data"]["identification"]
    assert any(fnmatch.fnmatch(_fast.SOURCE_NAME, g) for g in globs), globs


def test_build_hash_is_over_the_source_bytes(monkeypatch) -> None:
    """The source read from the file is what the build hash sees: another text, another build."""
    seen: list[list[str]] = []
    real = _fast._build_hash
    monkeypatch.setattr(_fast, "_build_hash", lambda ident, flags: seen.append(ident) or real(ident, flags))
    monkeypatch.setattr(_fast, "_compiler", lambda: "/bin/false-cc")  # compiling fails fast; hashing happens first
    monkeypatch.setattr(_fast, "_compiler_id", lambda cc: cc)
    monkeypatch.setattr(_fast, "_cached_library", lambda *a: None)
    monkeypatch.setattr(_fast, "_compile", lambda *a: (_ for _ in ()).throw(RuntimeError("no build here")))
    with pytest.raises(RuntimeError, match="no build here"):
        _fast._build()
    assert seen and all(ident[0] == _fast.c_source() for ident in seen)


def test_missing_source_falls_back_to_numpy_with_a_warning(monkeypatch) -> None:
    monkeypatch.delenv("TORQUEBENCH_NO_C", raising=False)
    monkeypatch.setattr(_fast, "SOURCE_NAME", "no_such_kernel.c")
    monkeypatch.setattr(_fast, "_lib", None)
    monkeypatch.setattr(_fast, "_tried", False)
    monkeypatch.setattr(_fast, "_error", None)
    if _fast._compiler() is None:
        pytest.skip("no C compiler: the build stops before reading the source")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        assert _fast.kernel() is None
    assert any("no_such_kernel.c" in str(w.message) for w in got), [str(w.message) for w in got]
    assert "no_such_kernel.c" in (_fast.unavailable_reason() or "")
