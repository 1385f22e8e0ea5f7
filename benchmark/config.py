"""Benchmark configuration: the defaults of :mod:`benchmark.config_schema` (the ``paper`` profile's values), then a
profile (JSON files in ``benchmark/profiles/``: ``quick``, ``extended``, ...), user files and ``--set key=value``
overrides. Every key is documented in ``benchmark/profiles/README.md`` (generated from the settings models); unknown
keys are rejected with a message that names the key, where it came from, and the valid keys at that level; every
value is checked (:func:`validate`) before any stage runs.

The result is a plain JSON dict, the values as written (the unit cache key hashes it).
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

from benchmark import config_schema as settings
from benchmark.config_schema import FREE_FORM  # noqa: F401 (objects merged whole; their keys are another schema's)
from benchmark.errors import ConfigError  # noqa: F401 (the one definition, re-exported)

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
#: the profile whose values are the defaults (:func:`benchmark.config_schema.defaults`)
SCHEMA_PROFILE = "paper"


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
    """The complete default configuration (every key; :func:`benchmark.config_schema.defaults`, a fresh copy)."""
    return settings.defaults()


def _merge(base: dict, over: dict, source: str, prefix: str = "") -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        dotted = f"{prefix}{key}"
        if key not in base:
            valid = ", ".join(sorted(base))
            raise ConfigError(f"unknown config key {dotted!r} in {source}; valid keys here: {valid}")
        if isinstance(base[key], dict) and not isinstance(value, dict):
            raise ConfigError(f"config key {dotted!r} in {source} must be an object, got {value!r}")
        if key in FREE_FORM:  # keys checked by validate() against their own schema (twin fields, predictor options)
            out[key] = {**base[key], **copy.deepcopy(value)}
        elif isinstance(base[key], dict) and base[key]:
            out[key] = _merge(base[key], value, source, dotted + ".")
        else:
            out[key] = copy.deepcopy(value)
    return out


_BARE_WORD = re.compile(r"^[A-Za-z_][A-Za-z0-9_./-]*$")


def _parse_value(text: str, assignment: str = "") -> Any:
    """JSON, or a bare word (letters, digits, ``_ . / -``, not starting with a digit) as a string; anything else that
    is not valid JSON is an error (a typo must not silently become a string)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        if _BARE_WORD.match(text.strip()) and text.strip() not in ("true", "false", "null"):
            return text.strip()
        raise ConfigError(f"--set {assignment}: value {text!r} is not valid JSON ({exc.msg} at column {exc.colno}); "
                          "quote strings that are not single words, e.g. key='\"a b\"'") from exc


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
    if not all(parts):
        raise ConfigError(f"override {assignment!r}: empty key part in {key!r}")
    cur[parts[-1]] = _parse_value(text, assignment)
    return _merge(cfg, nested, f"--set {assignment}")


def load(profile: str = "quick", path: str | Path | None = None, overrides: list[str] | None = None) -> dict:
    """The configuration of ``profile`` (a name or a JSON file), then ``path``, then ``overrides``."""
    base = schema()
    ppath = Path(profile)
    if ppath.suffix == ".json" and ppath.exists():
        prof, source = _load_json(ppath), str(ppath)
    elif profile in profiles():
        prof, source = _load_json(PROFILE_DIR / f"{profile}.json"), f"profile {profile!r}"
    else:
        raise ConfigError(f"unknown profile {profile!r}; available: {', '.join(profiles())} (or a path to a .json)")

    def build(dataset_over: dict | None, name: str = "") -> dict:
        cfg = _merge(base, prof, source)
        if dataset_over:  # the profile's settings for this dataset, below the user's own
            cfg = _merge(cfg, dataset_over, f"{source} key 'dataset_overrides.{name}'")
        if path is not None:
            p = Path(path)
            if not p.is_file():
                raise ConfigError(f"--config {p}: no such file" + (" (it is a directory)" if p.is_dir() else ""))
            cfg = _merge(cfg, _load_json(p), str(p))
        for o in overrides or []:
            cfg = apply_override(cfg, o, base)
        return cfg

    cfg = build(None)
    over = cfg["dataset_overrides"].get(cfg["dataset"]) if isinstance(cfg["dataset"], str) else None
    if over:
        if not isinstance(over, dict):
            raise _bad(f"dataset_overrides.{cfg['dataset']}", over, "an object of config keys")
        cfg = build({k: v for k, v in over.items() if k not in ("dataset", "dataset_overrides")}, cfg["dataset"])
    validate(cfg)
    return cfg


# --- value checks -------------------------------------------------------------------------------------------------
def _bad(key: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"config key {key!r} = {value!r}: expected {allowed}")


def _list(key: str, v: Any, allowed: list[str] | tuple[str, ...] | None = None, nonempty: bool = True) -> None:
    if not isinstance(v, list) or (nonempty and not v):
        raise _bad(key, v, ("a non-empty " if nonempty else "a ") + "JSON list" + (
            f" of {', '.join(map(str, allowed))}" if allowed else ""))
    if allowed is not None:
        for x in v:
            if x not in allowed:
                raise _bad(key, v, f"a list of {', '.join(map(str, allowed))} (unknown entry {x!r})")


def validate(cfg: dict) -> None:
    """Every value of the configuration, before any stage runs: types, ranges and names of each key
    (:func:`benchmark.config_schema.check`), the executor's name, then what depends on other keys: predictors that
    support their task, predictor options against the predictor's own parameters
    (:func:`benchmark.config_schema.check_predictor_options`), the sweeps that are enabled, the split names and the
    dataset's own checks. Raises :class:`ConfigError` naming the key, the value and what is allowed."""
    from benchmark import datasets
    from benchmark.data.windows import TASKS
    from benchmark.executors import EXECUTORS
    from learners.registry import REGISTRY, TASKS_OF

    settings.check(cfg)
    if cfg["executor"] not in EXECUTORS:  # not in the schema: the executors import what reads the schema
        raise _bad("executor", cfg["executor"], "one of " + ", ".join(EXECUTORS))
    try:
        ds = datasets.get(cfg["dataset"])
    except ValueError as exc:
        raise ConfigError(f"config key 'dataset': {exc}") from exc
    for task in TASKS:
        if task not in cfg["accel_filter"]:
            raise ConfigError(f"config key 'accel_filter' has no entry for task {task!r}")
    for task in cfg["tasks"]:
        names = cfg["predictors"].get(task)
        _list(f"predictors.{task}", names, list(REGISTRY))
        bad = [n for n in names if task not in TASKS_OF[n]]
        if bad:
            raise ConfigError(f"config key 'predictors.{task}': {bad} do not support task {task!r}")
        if task.startswith("forecast") and "persistence" not in names:
            raise ConfigError(f"config key 'predictors.{task}' must hold 'persistence': the honest floor of a "
                              "forecast table is always one of its rows")
    for name, opts in cfg["predictor_options"].items():
        settings.check_predictor_options(name, opts)
    for kind in ("window_sweep", "noise_sweep"):
        sw = cfg[kind]
        if not sw["enabled"]:
            continue
        # the split of a sweep is checked by the dataset (a profile's twin split name may stand for another
        # dataset's default split)
        if sw["task"] not in cfg["tasks"]:
            raise _bad(f"{kind}.task", sw["task"], "one of the run's tasks: " + ", ".join(cfg["tasks"]))
        _list(f"{kind}.predictors", sw["predictors"], list(REGISTRY))
        bad = [n for n in sw["predictors"] if sw["task"] not in TASKS_OF[n]]
        if bad:
            raise ConfigError(f"config key '{kind}.predictors': {bad} do not support task {sw['task']!r}")
        _list(f"{kind}.seeds", sw["seeds"])
    _check_size_sweep(cfg)
    _check_splits(cfg, ds)
    ds.check_config(cfg)


def _check_size_sweep(cfg: dict) -> None:
    """``size_sweep``: increasing sizes, known tasks (the sweep runs those of the run's tasks), each name supporting
    its task (the sizes against the data are checked when the splits are known,
    :func:`benchmark.size_sweep.resolve_sizes`)."""
    from benchmark.data.windows import TASKS
    from learners.registry import REGISTRY, TASKS_OF

    sw = cfg["size_sweep"]
    if not sw["enabled"]:
        return
    sizes = list(sw["sizes"])
    if any(b <= a for a, b in zip(sizes, sizes[1:])):
        raise _bad("size_sweep.sizes", sizes, "strictly increasing sizes (each size holds the smaller ones)")
    if not any(sw["predictors"].values()):
        raise _bad("size_sweep.predictors", sw["predictors"], "an object task -> predictor names, some non-empty "
                   "(or size_sweep.enabled = false)")
    for task, names in sw["predictors"].items():
        if task not in TASKS:
            raise _bad(f"size_sweep.predictors.{task}", task, "a task: " + ", ".join(TASKS))
        _list(f"size_sweep.predictors.{task}", names, list(REGISTRY), nonempty=False)
        bad = [n for n in names if task not in TASKS_OF[n]]
        if bad:
            raise ConfigError(f"config key 'size_sweep.predictors.{task}': {bad} do not support task {task!r}")
    _list("size_sweep.seeds", sw["seeds"])


def _check_splits(cfg: dict, ds) -> None:
    """A ``splits`` the user set is checked against the dataset's own split names: a dataset whose splits are its
    own (a folder's manifest, the UR10e) runs all of them, so naming an unknown one, or only some, is an error
    rather than silently ignored. The schema's default (the twin's splits) stands for "all" elsewhere."""
    splits = cfg["splits"]
    if splits == schema()["splits"]:
        return
    _list("splits", splits)
    own = list(ds.split_names(cfg))
    if own == list(splits):  # the splits come from this key (the twin)
        return
    unknown = [s for s in splits if s not in own]
    if unknown:
        raise _bad("splits", splits, f"split names of dataset {cfg['dataset']!r}: {', '.join(own)} (unknown: "
                   f"{', '.join(map(str, unknown))})")
    if set(splits) != set(own):
        raise _bad("splits", splits, f"all of dataset {cfg['dataset']!r}'s splits ({', '.join(own)}): it runs every "
                   "split its own definition names (choose them there), or leave 'splits' out")


def config_hash(obj: Any) -> str:
    """Stable short hash of a JSON-serialisable object (key order independent)."""
    from benchmark.data.store import config_hash as _hash

    return _hash(obj)
