"""Benchmark configuration: profiles ``quick`` and ``paper`` (JSON files in ``benchmark/profiles/``), user files and
``--set key=value`` overrides. Every key is documented in ``benchmark/profiles/README.md``; unknown keys are rejected
with a message that names the key, where it came from, and the valid keys at that level; every value is checked
(:func:`validate`) before any stage runs.

``paper.json`` holds the complete key set (it is the schema); other profiles override parts of it.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

from benchmark.errors import ConfigError  # noqa: F401 (the one definition, re-exported)

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
SCHEMA_PROFILE = "paper"


#: objects whose keys are not the profile's but another schema's, checked in :func:`validate`
FREE_FORM = ("overrides", "predictor_options", "dataset_overrides")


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


def _int(key: str, v: Any, lo: int | None = None, hi: int | None = None, null: bool = False) -> None:
    if v is None and null:
        return
    if not isinstance(v, int) or isinstance(v, bool) or (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f" in {lo}..{hi}" if hi is not None else (f" >= {lo}" if lo is not None else "")
        raise _bad(key, v, f"an integer{rng}" + (" or null" if null else ""))


def _num(key: str, v: Any, lo: float | None = None, hi: float | None = None, strict_lo: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and v == v
    if ok and lo is not None:
        ok = v > lo if strict_lo else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        bound = f" {'>' if strict_lo else '>='} {lo}" if lo is not None else ""
        raise _bad(key, v, f"a number{bound}" + (f" and <= {hi}" if hi is not None else ""))


def _bool(key: str, v: Any) -> None:
    if not isinstance(v, bool):
        raise _bad(key, v, "true or false")


def _choice(key: str, v: Any, allowed: list[str] | tuple[str, ...]) -> None:
    if v not in allowed:
        raise _bad(key, v, "one of " + ", ".join(map(str, allowed)))


def _list(key: str, v: Any, allowed: list[str] | tuple[str, ...] | None = None, nonempty: bool = True) -> None:
    if not isinstance(v, list) or (nonempty and not v):
        raise _bad(key, v, ("a non-empty " if nonempty else "a ") + "JSON list" + (
            f" of {', '.join(map(str, allowed))}" if allowed else ""))
    if allowed is not None:
        for x in v:
            if x not in allowed:
                raise _bad(key, v, f"a list of {', '.join(map(str, allowed))} (unknown entry {x!r})")


def validate(cfg: dict) -> None:
    """Every value of the configuration, before any stage runs: types, ranges, names (predictors, splits, tasks,
    datasets), predictor options against the predictor's own parameters, dataset settings against the dataset's own
    configuration. Raises :class:`ConfigError` naming the key, the value and what is allowed."""
    from benchmark import datasets
    from benchmark.data.preprocess import FILTERS
    from benchmark.data.splits import VAL_MODES
    from benchmark.data.windows import TASKS, WINDOW_RANGE
    from benchmark.detection.contacts import KINDS
    from benchmark.detection.detector import TAILS
    from benchmark.executors import EXECUTORS
    from identification.identify import METHODS
    from learners.registry import REGISTRY, TASKS_OF, option_names
    from learners.training import DEVICES, LR_SCHEDULES, TRAIN_MODES

    if not isinstance(cfg["dataset"], str):
        raise _bad("dataset", cfg["dataset"], f"one of {', '.join(datasets.names())} or a dataset folder")
    try:
        ds = datasets.get(cfg["dataset"])
    except ValueError as exc:
        raise ConfigError(f"config key 'dataset': {exc}") from exc
    _choice("executor", cfg["executor"], EXECUTORS)
    if not isinstance(cfg["ray"]["address"], str):
        raise _bad("ray.address", cfg["ray"]["address"], "a string: '' (a local Ray instance), 'auto' or host:port")
    _list("tasks", cfg["tasks"], TASKS)
    _list("seeds", cfg["seeds"])
    for s in cfg["seeds"]:
        _int("seeds", s, 0)
    lo, hi = WINDOW_RANGE
    _int("window", cfg["window"], lo, hi)
    for task, f in cfg["accel_filter"].items():
        _choice(f"accel_filter.{task}", task, TASKS)
        _choice(f"accel_filter.{task}", f, FILTERS)
    for task in TASKS:
        if task not in cfg["accel_filter"]:
            raise ConfigError(f"config key 'accel_filter' has no entry for task {task!r}")
    _num("preprocess.cutoff_hz", cfg["preprocess"]["cutoff_hz"], 0.0, strict_lo=True)
    if not isinstance(cfg["predictors"], dict):
        raise _bad("predictors", cfg["predictors"], "an object task -> list of predictor names")
    for task in cfg["tasks"]:
        names = cfg["predictors"].get(task)
        _list(f"predictors.{task}", names, list(REGISTRY))
        bad = [n for n in names if task not in TASKS_OF[n]]
        if bad:
            raise ConfigError(f"config key 'predictors.{task}': {bad} do not support task {task!r}")
        if task.startswith("forecast") and "persistence" not in names:
            raise ConfigError(f"config key 'predictors.{task}' must hold 'persistence': the honest floor of a "
                              "forecast table is always one of its rows")
    tr = cfg["training"]
    _int("training.max_epochs", tr["max_epochs"], 1)
    _int("training.patience", tr["patience"], 1)
    _num("training.min_rel_improvement", tr["min_rel_improvement"], 0.0)
    _num("training.lr", tr["lr"], 0.0, strict_lo=True)
    _int("training.batch_size", tr["batch_size"], 1)
    _int("training.max_train_windows", tr["max_train_windows"], 1, null=True)
    _int("training.epoch_windows", tr["epoch_windows"], 1, null=True)
    _int("training.max_val_windows", tr["max_val_windows"], 1, null=True)
    _choice("training.lr_schedule", tr["lr_schedule"], LR_SCHEDULES)
    _choice("training.train_mode", tr["train_mode"], TRAIN_MODES)
    _int("training.n_threads", tr["n_threads"], 1, null=True)
    _bool("training.progress", tr["progress"])
    _int("training.max_identification_samples", tr["max_identification_samples"], 100, null=True)
    _choice("training.device", tr["device"], DEVICES)
    if not isinstance(cfg["predictor_options"], dict):
        raise _bad("predictor_options", cfg["predictor_options"], "an object predictor -> {option: value}")
    for name, opts in cfg["predictor_options"].items():
        if name not in REGISTRY:
            raise ConfigError(f"config key 'predictor_options.{name}': unknown predictor; valid: "
                              f"{', '.join(REGISTRY)}")
        if not isinstance(opts, dict):
            raise _bad(f"predictor_options.{name}", opts, "an object {option: value}")
        valid = set(option_names(name)) - {"robot", "progress", "seed", "training"}
        bad = sorted(set(opts) - valid)
        if bad:
            raise ConfigError(f"config key 'predictor_options.{name}': unknown option(s) {bad}; valid: "
                              f"{sorted(valid)}")
    tw = cfg["twin"]
    _int("twin.seed", tw["seed"], 0)
    _num("twin.noise_scale", tw["noise_scale"], 0.0)
    so = cfg["split_options"]
    _int("split_options.n_train", so["n_train"], 2)
    _int("split_options.n_test", so["n_test"], 1)
    _choice("split_options.val_by", so["val_by"], VAL_MODES)
    for kind in ("window_sweep", "noise_sweep"):
        sw = cfg[kind]
        _bool(f"{kind}.enabled", sw["enabled"])
        if not sw["enabled"]:
            continue
        # the split of a sweep is checked by the dataset (a profile's twin split name may stand for another
        # dataset's default split)
        _choice(f"{kind}.task", sw["task"], cfg["tasks"])
        _list(f"{kind}.predictors", sw["predictors"], list(REGISTRY))
        bad = [n for n in sw["predictors"] if sw["task"] not in TASKS_OF[n]]
        if bad:
            raise ConfigError(f"config key '{kind}.predictors': {bad} do not support task {sw['task']!r}")
        _list(f"{kind}.seeds", sw["seeds"])
    _list("window_sweep.windows", cfg["window_sweep"]["windows"])
    for w in cfg["window_sweep"]["windows"]:
        _int("window_sweep.windows", w, lo, hi)
    _list("noise_sweep.scales", cfg["noise_sweep"]["scales"])
    for x in cfg["noise_sweep"]["scales"]:
        _num("noise_sweep.scales", x, 0.0)
    pp = cfg["paper_preprocessing"]
    _bool("paper_preprocessing.enabled", pp["enabled"])
    _list("paper_preprocessing.tasks", pp["tasks"], TASKS, nonempty=False)
    _list("paper_preprocessing.predictors", pp["predictors"], list(REGISTRY), nonempty=False)
    ex = cfg["excitation"]
    _bool("excitation.enabled", ex["enabled"])
    _int("excitation.harmonics", ex["harmonics"], 1, 20)
    _num("excitation.period_s", ex["period_s"], 0.0, strict_lo=True)
    _int("excitation.n_grid", ex["n_grid"], 10)
    _int("excitation.starts", ex["starts"], 1)
    _choice("excitation.criterion", ex["criterion"], ("cond", "logdet"))
    _int("excitation.max_iter", ex["max_iter"], 1)
    _num("excitation.time_limit_s", ex["time_limit_s"], 0.0, strict_lo=True)
    _int("excitation.n_random", ex["n_random"], 0)
    idc = cfg["identification"]
    _bool("identification.enabled", idc["enabled"])
    _int("identification.periods", idc["periods"], 1)
    _num("identification.payload_kg", idc["payload_kg"], 0.0, strict_lo=True)
    det = cfg["detection"]
    _bool("detection.enabled", det["enabled"])
    _num("detection.false_alarms_per_h", det["false_alarms_per_h"], 0.0, strict_lo=True)
    _int("detection.smoothing_samples", det["smoothing_samples"], 1)
    for k in ("merge_s", "grace_s", "guard_s", "trace_pre_s", "trace_post_s"):
        _num(f"detection.{k}", det[k], 0.0)
    _int("detection.min_events", det["min_events"], 1)
    _choice("detection.tail", det["tail"], TAILS)
    _list("detection.contacts.kinds", det["contacts"]["kinds"], KINDS)
    _list("detection.contacts.levels", det["contacts"]["levels"])
    for x in det["contacts"]["levels"]:
        _num("detection.contacts.levels", x, 0.0, strict_lo=True)
    _bool("detection.observer.enabled", det["observer"]["enabled"])
    _num("detection.observer.gain_hz", det["observer"]["gain_hz"], 0.0, strict_lo=True)
    _choice("detection.observer.method", det["observer"]["method"], tuple(METHODS))
    trc = cfg["traces"]
    _int("traces.samples", trc["samples"], 1)
    _list("traces.predictors", trc["predictors"], list(REGISTRY), nonempty=False)
    _check_splits(cfg, ds)
    ds.check_config(cfg)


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
