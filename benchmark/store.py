"""Atomic writes of bytes, text and JSON results (:mod:`identification.files`, the one implementation, re-exported)
and the repository root."""

from __future__ import annotations

from pathlib import Path

from identification.files import _json_default, atomic_write_bytes, atomic_write_json, atomic_write_text  # noqa: F401

REPO_ROOT = Path(__file__).resolve().parents[1]
