"""What a unit leaves on disk besides its record: the fitted predictor and its predictions, content-addressed.

A unit's record (:mod:`benchmark.cache`) names its files by the SHA-256 of their bytes (``artifacts``)::

    <out>/units/<unit hash>.json          the record: fit status, timings, learning curve, artifacts
    <out>/units/blobs/<sha256>.model      the fitted predictor (the safe format of :mod:`learners.base`)
    <out>/units/blobs/<sha256>.npy        an array: test predictions ``pred`` (B, n) [Nm], the targets ``y`` (B, n)
                                          [Nm], ``moving`` (B,) and ``clip_id`` (B,) of the test windows; the
                                          detection predictions (:mod:`benchmark.stages.detection`)

Metrics, tables, detection scores, traces and the report are computed from these files by
:mod:`benchmark.stages.score`, never inside a unit: adding a metric or changing the detector rescores a finished
run without refitting anything. Arrays are ``.npy`` (float64 as predicted, loaded with ``allow_pickle=False``), so
a rescore gives the numbers of the run that fitted them bit for bit. Content addressing stores the targets once for
all the units that share them (every predictor of a split and task) and makes a tampered or truncated file
detectable: its bytes no longer hash to its name, and the unit is recomputed. Files are written atomically by the
driver (workers only compute).
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from identification.files import atomic_write_bytes

#: the arrays of a unit's test windows, stored for every unit that is a result
UNIT_ARRAYS = ("pred", "y", "moving", "clip_id")
#: the kinds of blob and their file suffixes
SUFFIX = {"array": ".npy", "model": ".model"}


def blob_dir(out: Path) -> Path:
    return Path(out) / "units" / "blobs"


def digest(data: bytes) -> str:
    """SHA-256 of ``data`` (64 hex): a blob's name."""
    return hashlib.sha256(data).hexdigest()


def array_bytes(arr: np.ndarray) -> bytes:
    """The ``.npy`` bytes of ``arr`` (deterministic: the same array, the same bytes)."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def put(out: Path, data: bytes, kind: str = "array") -> str:
    """Store ``data`` (atomically, once) and return its digest."""
    d = digest(data)
    path = blob_dir(out) / f"{d}{SUFFIX[kind]}"
    try:
        whole = path.stat().st_size == len(data) and digest(path.read_bytes()) == d
    except OSError:
        whole = False
    if not whole:  # absent, or an edited file of that name: (re)written
        atomic_write_bytes(path, data)
    return d


def put_array(out: Path, arr: np.ndarray) -> str:
    return put(out, array_bytes(arr), "array")


class ArtifactError(ValueError):
    """A unit's file is missing, does not hash to its name (edited, truncated) or does not load."""


def get(out: Path, d: str, kind: str = "array") -> bytes:
    """The bytes of blob ``d``; :class:`ArtifactError` naming the file when it is missing or fails its hash."""
    path = blob_dir(out) / f"{d}{SUFFIX[kind]}"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ArtifactError(f"{path}: missing or unreadable ({type(exc).__name__})") from exc
    if digest(data) != d:
        raise ArtifactError(f"{path}: its content does not hash to its name (edited or truncated)")
    return data


def get_array(out: Path, d: str) -> np.ndarray:
    data = get(out, d, "array")
    try:
        return np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as exc:  # pragma: no cover - a hash-checked blob is what was written
        raise ArtifactError(f"{blob_dir(out) / (d + '.npy')}: not a numpy array ({exc})") from exc


def check(out: Path, artifacts: dict) -> str | None:
    """None when every file ``artifacts`` names (``{name: digest}``; ``name == "model"``: a predictor file) is whole,
    else why not (the first bad file)."""
    if not isinstance(artifacts, dict) or not artifacts:
        return "the record names no prediction files (an old record)"
    for name, d in artifacts.items():
        if d is None:
            continue
        try:
            get(out, d, "model" if name == "model" else "array")
        except ArtifactError as exc:
            return f"its {name} file {exc}"
    return None


def model_bytes(pred_obj) -> bytes:
    """The fitted predictor in the safe file format (:meth:`learners.base.Predictor.save`), as bytes."""
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(suffix=".model")
    os.close(fd)
    try:
        pred_obj.save(tmp)
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)


def load_model(out: Path, d: str):
    """The predictor stored as blob ``d`` (hash-checked, then loaded by :func:`learners.io.load`)."""
    import os
    import tempfile

    import learners.registry  # noqa: F401 (the allow-list of the file format)
    from learners.io import load

    data = get(out, d, "model")
    fd, tmp = tempfile.mkstemp(suffix=".model")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return load(tmp)
    finally:
        os.unlink(tmp)
