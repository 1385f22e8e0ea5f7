"""Atomic writes of text and JSON results (built on :func:`benchmark.data.store.atomic_write_bytes`, the one
atomic-write primitive of the project) and the repository root."""

from __future__ import annotations

import json
from pathlib import Path

from benchmark.data.store import atomic_write_bytes

REPO_ROOT = Path(__file__).resolve().parents[1]


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(Path(path), text.encode("utf-8"))


def atomic_write_json(path: Path, obj: object) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=True, default=_json_default) + "\n")


def _json_default(o: object):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
