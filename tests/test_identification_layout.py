"""Layout of :mod:`identification`: the C kernel as a packaged ``.c`` file, one concern per module."""

from __future__ import annotations

import fnmatch
import warnings
from pathlib import Path

import pytest

from identification import _fast
from tests.conftest import require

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
    try:
        import tomllib  # Python >= 3.11
    except ModuleNotFoundError:  # Python 3.10: tomli, which pytest itself requires there
        import tomli as tomllib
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
    require(_fast._compiler() is not None, "no C compiler (cc, gcc or $CC): the build stops before reading the source")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        assert _fast.kernel() is None
    assert any("no_such_kernel.c" in str(w.message) for w in got), [str(w.message) for w in got]
    assert "no_such_kernel.c" in (_fast.unavailable_reason() or "")


# --- one concern per module, no circle ------------------------------------------------------------------------------
def _project_imports(module: str) -> set[str]:
    from tests.test_imports import graph

    return set(graph()[module])


@pytest.mark.parametrize("leaf", ["identification.kinematics", "identification.files", "identification.parameters"])
def test_leaf_modules_import_nothing_of_the_project(leaf: str) -> None:
    assert _project_imports(leaf) == set()


def test_robot_model_does_not_import_its_builders() -> None:
    """``RobotModel`` sits below the modules that build one (CURA6, the URDF reader): they import it, never the
    reverse (function-level imports included)."""
    assert not _project_imports("identification.robot") & {"identification.cura6", "identification.urdf"}
    assert "identification.robot" not in _project_imports("identification.urdf_writer")
    assert "identification.robot" in _project_imports("identification.cura6")
    assert "identification.robot" in _project_imports("identification.urdf")


def test_public_names_live_in_their_modules() -> None:
    from identification import cura6, kinematics, robot, urdf, urdf_writer

    assert cura6.cura6().model.nv == 6 and cura6.CURA6_MDH.shape == (6, 4)
    assert urdf.model_to_urdf is urdf_writer.model_to_urdf and callable(urdf.from_urdf)
    assert robot.joint_axis is kinematics.joint_axis  # learners.base imports it from identification.robot
    assert robot.RobotModel.__module__ == "identification.robot"  # the name predictor files record


# --- atomic writes --------------------------------------------------------------------------------------------------
def test_atomic_write_round_trip_and_mode(tmp_path) -> None:
    import json
    import stat

    import numpy as np

    from identification.files import atomic_write_json, atomic_write_text

    path = atomic_write_json(tmp_path / "a" / "b.json", {"z": np.arange(3), "a": np.float64(0.5)})
    assert path.read_text() == '{\n "a": 0.5,\n "z": [\n  0,\n  1,\n  2\n ]\n}\n'
    assert json.loads(path.read_text()) == {"a": 0.5, "z": [0, 1, 2]}
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    atomic_write_text(path, "second")
    assert path.read_text() == "second" and sorted(p.name for p in path.parent.iterdir()) == ["b.json"]
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        atomic_write_json(path, {"x": object()})
    assert path.read_text() == "second"


def test_atomic_write_failure_leaves_the_old_file(tmp_path, monkeypatch) -> None:
    import os

    from identification import files

    path = files.atomic_write_text(tmp_path / "x.txt", "old")

    def broken(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk gone"):
        files.atomic_write_text(path, "new")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_excitation_result_save_writes_the_same_bytes(tmp_path, monkeypatch) -> None:
    """``ExcitationResult.save`` goes through the one atomic writer and writes what it wrote before
    (``json.dump(..., indent=1, allow_nan=True)``, no final newline)."""
    import json

    from identification import excitation

    payload = {"b": float("nan"), "a": [1.0, 2.5]}

    class Fake:
        def to_dict(self) -> dict:
            return payload

    path = excitation.ExcitationResult.save(Fake(), tmp_path / "e.json")  # type: ignore[arg-type]
    assert path.read_text() == json.dumps(payload, indent=1, allow_nan=True)
