"""Atomic file writes: the one implementation in the project (a leaf module: standard library only).

A reader never sees a half-written file: the bytes go to a temporary file in the target's folder, are flushed to
disk (``fsync``), and the temporary file is renamed over the target with :func:`os.replace` (atomic on POSIX and
Windows within one file system). On any error the temporary file is removed and the target is left as it was.
:mod:`identification` sits below :mod:`benchmark` (it imports nothing of it), so the benchmark's writers build on
these functions rather than the reverse.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_json", "atomic_write_text"]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (module docstring); parent folders are created. Returns the path.

    The file gets mode ``0o644`` (``tempfile`` creates it ``0o600``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: object) -> Path:
    """Write ``obj`` as JSON (``indent=1``, sorted keys, a final newline; numpy arrays and scalars as lists and
    numbers) to ``path`` atomically; returns the path."""
    return atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=True, default=json_default) + "\n")


def json_default(o: object):
    """JSON form of numpy arrays and scalars; ``TypeError`` naming the type of anything else."""
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
