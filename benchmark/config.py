"""Benchmark configuration: profiles ``quick`` and ``paper`` (JSON files in ``benchmark/profiles/``), user files and
``--set key=value`` overrides. Every key is documented in ``benchmark/profiles/README.md``; unknown keys are rejected
with a message that names the key, where it came from, and the valid keys at that level.

``paper.json`` holds the complete key set (it is the schema); other profiles override parts of it.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
SCHEMA_PROFILE = "paper"


class ConfigError(ValueError):
    """A configuration problem; the message says which key and what was expected."""


def _load_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object at the top level, got {type(data).__name__}")
    return data


def profiles() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.json"))


def schema() -> dict:
    return _load_json(PROFILE_DIR / f"{SCHEMA_PROFILE}.json")


def _merge(base: dict, over: dict, source: str, prefix: str = "") -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        dotted = f"{prefix}{key}"
        if key not in base:
            valid = ", ".join(sorted(base))
            raise ConfigError(f"unknown config key {dotted!r} in {source}; valid keys here: {valid}")
        if isinstance(base[key], dict) and not isinstance(value, dict):
            raise ConfigError(f"config key {dotted!r} in {source} must be an object, got {value!r}")
        if isinstance(base[key], dict) and base[key] and not key.endswith("_overrides"):
            out[key] = _merge(base[key], value, source, dotted + ".")
        else:
            out[key] = copy.deepcopy(value)
    return out


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_override(cfg: dict, assignment: str, base: dict) -> dict:
    """Apply one ``a.b.c=value`` override (value parsed as JSON, else a string)."""
    if "=" not in assignment:
        raise ConfigError(f"override {assignment!r} must look like key.sub=value")
    key, text = assignment.split("=", 1)
    nested: dict = {}
    cur = nested
    parts = key.strip().split(".")
    for p in parts[:-1]:
        cur[p] = {}
        cur = cur[p]
    cur[parts[-1]] = _parse_value(text)
    return _merge(cfg, nested, f"--set {assignment}")


def load(profile: str = "quick", path: str | Path | None = None, overrides: list[str] | None = None) -> dict:
    """The configuration of ``profile`` (a name or a JSON file), then ``path``, then ``overrides``."""
    base = schema()
    ppath = Path(profile)
    if ppath.suffix == ".json" and ppath.exists():
        cfg = _merge(base, _load_json(ppath), str(ppath))
    elif profile in profiles():
        cfg = _merge(base, _load_json(PROFILE_DIR / f"{profile}.json"), f"profile {profile!r}")
    else:
        raise ConfigError(f"unknown profile {profile!r}; available: {', '.join(profiles())} (or a path to a .json)")
    if path is not None:
        cfg = _merge(cfg, _load_json(Path(path)), str(path))
    for o in overrides or []:
        cfg = apply_override(cfg, o, base)
    validate(cfg)
    return cfg


def validate(cfg: dict) -> None:
    """Value checks that a key-set check cannot do."""
    if cfg["dataset"] not in ("twin", "ur10e"):
        raise ConfigError(f"config key 'dataset' must be 'twin' or 'ur10e', got {cfg['dataset']!r}")
    for task in cfg["tasks"]:
        if task not in ("forecast", "inverse_dynamics"):
            raise ConfigError(f"config key 'tasks' holds unknown task {task!r}; expected forecast, inverse_dynamics")
    if not cfg["seeds"] or not all(isinstance(s, int) for s in cfg["seeds"]):
        raise ConfigError(f"config key 'seeds' must be a non-empty list of integers, got {cfg['seeds']!r}")
    w = cfg["window"]
    if not isinstance(w, int) or not 2 <= w <= 64:
        raise ConfigError(f"config key 'window' must be an integer in 2..64, got {w!r}")
    for f in cfg["accel_filter"].values():
        if f not in ("causal", "zero_phase"):
            raise ConfigError(f"config key 'accel_filter' values must be 'causal' or 'zero_phase', got {f!r}")


def config_hash(obj: Any) -> str:
    """Stable short hash of a JSON-serialisable object (key order independent)."""
    from benchmark.data.store import config_hash as _hash

    return _hash(obj)
