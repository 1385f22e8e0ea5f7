"""A dataset folder as a dataset plugin: any serial arm, MEASURED or SIMULATED as its manifest says.

``python -m benchmark run --dataset path/to/folder`` runs the whole benchmark on it. The folder holds the robot's
URDF, one file per clip in the generic schema (:mod:`benchmark.data.generic`: CSV with a header or Parquet; ``t``
[s], ``q1..qn`` [rad], ``qd1..qdn`` [rad/s], ``tau1..taun`` [Nm] and/or ``i1..in`` [A]; optional ``qdd1..qdn``
[rad/s^2] and ``tau_true1..n`` [Nm]) and a manifest, ``dataset.json`` or ``dataset.toml`` (TOML needs Python >= 3.11,
``tomllib``). The manifest format, with an example, is in ``docs/datasets.md``; :func:`parse_manifest` checks it and
every error names the manifest file and the key.

* **Robot**: :func:`identification.robot.from_urdf` on ``robot.urdf`` with the manifest's ``drive_gains`` [Nm/A],
  ``lock_joints``, ``base_link`` / ``tip_link`` and ``remove_bodies``; it is the classical predictors' prior.
* **Clips**: each has a role -- ``train`` and ``test`` (the predictors' splits), ``identification`` and
  ``validation`` (the identification stage) -- and optional speed [% of the joint velocity limits] and load [kg]
  labels, which split rules select on.
* **Splits**: named; each part (``train``, ``test``) is a list of clip names or a rule on role and labels. The
  early-stopping validation is 20 % (``validation.fraction``) of the training clips, whole clips (``"clip"``: every
  5th) or the last 20 % of each (``"block"``); per split, manifest-wide, or the config's ``split_options.val_by``.
* **Acceleration**: the low-pass cut-off is a dataset setting (``acceleration.cutoff_hz``, default the config's
  ``preprocess.cutoff_hz``); the order must be the preprocessing's (2). Clips with ``qdd1..qdn`` columns use those
  instead of differentiating, for the identification stage and for every predictor's windows (such a clip enters
  its split already prepared, :class:`benchmark.data.preprocess.Prepared`, so the unit's filter does not apply to
  it); the run's log, the summary and the identification text say so.
* **Identification stage**: every variant of :data:`benchmark.identify_cli.VARIANTS` on the
  ``identification`` clips, validated on the ``validation`` clips, beside the URDF's own model (the prior row); the
  core is :mod:`benchmark.identify_cli`. Without identification clips the default split's training clips are used
  (and its test clips without validation clips); the text says so.
* **Noise floor**: with ``simulated: true`` and ``tau_true1..n`` columns, :meth:`FolderDataset.noise_free_torque`.
* **Checked before the run starts** (:meth:`FolderDataset.load`, called before the run takes its lock): every file
  is a path inside the folder, no two clips name the same file (resolved path) or hold the same content (SHA-256),
  every clip in the schema at ``rate_hz``, every split's clips long enough, enough identification samples.
* **Resampling**: ``resample_hz`` (below ``rate_hz``) runs everything at that rate; each clip goes through the causal
  anti-alias filter of :func:`benchmark.data.preprocess.resample` first; the log, summary and identification text
  say so.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.data.splits import REGIMES, VAL_MODES
from benchmark.data.store import config_hash
from benchmark.datasets.base import Dataset, IdentificationRuns
from benchmark.errors import ConfigError

MANIFEST_NAMES = ("dataset.json", "dataset.toml")
ROLES = ("train", "test", "identification", "validation")
SUPPORTED_ORDER = 2  # benchmark.data.preprocess.FILTER_ORDER
FORMAT_VERSION = 1

TOP_KEYS = ("format", "name", "label", "description", "simulated", "rate_hz", "resample_hz", "robot", "acceleration",
            "validation", "repair", "clips", "splits")
ROBOT_KEYS = ("urdf", "name", "drive_gains", "lock_joints", "base_link", "tip_link", "remove_bodies")
ACCEL_KEYS = ("cutoff_hz", "order")
VALIDATION_KEYS = ("by", "fraction")
CLIP_KEYS = ("file", "name", "role", "speed_pct", "load_kg")
SPLIT_KEYS = ("title", "train", "test", "validation", "folds", "regime")
RULE_KEYS = ("role", "speed_pct", "load_kg")


#: how resampled clips were made, for the log, the summary and the identification text
RESAMPLE_TEXT = "causal elliptic anti-alias filter, benchmark.data.preprocess.resample"


class ManifestError(ConfigError):
    """A bad dataset manifest; the message names the manifest file and the key."""


# --- the manifest --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ClipSpec:
    """One clip of the manifest: file (relative to the folder), unique name, role, labels."""

    file: str
    name: str
    role: str
    speed_pct: float | None = None  # % of the joint velocity limits
    load_kg: float | None = None  # payload [kg]


@dataclass(frozen=True)
class Rule:
    """A rule on clip metadata: role, and inclusive ranges of speed [%] and load [kg] (None: any)."""

    role: str
    speed_pct: tuple[float, float] | None = None
    load_kg: tuple[float, float] | None = None

    def matches(self, c: ClipSpec) -> bool:
        if c.role != self.role:
            return False
        for rng, val in ((self.speed_pct, c.speed_pct), (self.load_kg, c.load_kg)):
            if rng is not None and (val is None or not rng[0] - 1e-9 <= val <= rng[1] + 1e-9):
                return False
        return True

    def describe(self) -> str:
        parts = [f"role {self.role}"]
        if self.speed_pct is not None:
            parts.append(f"speed {self.speed_pct[0]:g}-{self.speed_pct[1]:g} %")
        if self.load_kg is not None:
            parts.append(f"load {self.load_kg[0]:g}-{self.load_kg[1]:g} kg")
        return ", ".join(parts)


@dataclass(frozen=True)
class SplitSpec:
    """A named split: training and test clips (names or a rule), validation mode (None: the manifest's).

    With ``folds`` = k, ``train`` is a pool of whole clips and there is no ``test``: k rotating test folds
    (:func:`benchmark.data.splits.run_folds`), each its own split ``<name>~fold<i>``. ``regime``: what the split
    tests (:data:`benchmark.data.splits.REGIMES`, "" unspecified)."""

    name: str
    title: str
    train: tuple[str, ...] | Rule
    test: tuple[str, ...] | Rule | None
    validation: str | None = None
    folds: int | None = None
    regime: str = ""


@dataclass(frozen=True)
class Manifest:
    """A checked manifest (:func:`parse_manifest`)."""

    file: Path
    root: Path
    name: str
    label: str
    description: str
    simulated: bool
    rate_hz: float  # Hz, the files' rate
    urdf: Path
    robot_name: str | None
    drive_gains: tuple[float, ...] | None  # Nm/A; None: 1 (the files hold torque)
    lock_joints: dict[str, float] | tuple[str, ...] | None
    base_link: str | None
    tip_link: str | None
    remove_bodies: tuple[str, ...]
    cutoff_hz: float | None  # Hz; None: the config's preprocess.cutoff_hz
    order: int
    val_by: str | None  # None: the config's split_options.val_by
    val_fraction: float
    repair: bool
    clips: tuple[ClipSpec, ...]
    splits: dict[str, SplitSpec] = field(default_factory=dict)
    resample_hz: float | None = None  # Hz; None: the files' rate is used

    @property
    def run_rate_hz(self) -> float:
        """The rate the run uses [Hz]: ``resample_hz`` where given, else ``rate_hz``."""
        return self.rate_hz if self.resample_hz is None else self.resample_hz

    def clip(self, name: str) -> ClipSpec:
        return next(c for c in self.clips if c.name == name)


def find_manifest(root: Path) -> Path:
    """The manifest file of ``root``: ``dataset.json`` or ``dataset.toml`` (exactly one)."""
    root = Path(root)
    if not root.is_dir():
        raise ManifestError(f"{root}: not a dataset folder (not a directory)")
    found = [root / n for n in MANIFEST_NAMES if (root / n).is_file()]
    if not found:
        raise ManifestError(f"{root}: no manifest; expected {' or '.join(MANIFEST_NAMES)} (see docs/datasets.md)")
    if len(found) > 1:
        raise ManifestError(f"{root}: both {found[0].name} and {found[1].name}; keep one manifest")
    return found[0]


def read_manifest(path: Path) -> dict:
    """The manifest's raw content (JSON, or TOML with Python >= 3.11); :class:`ManifestError` naming the file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path}: cannot read the manifest: {exc}") from exc
    if path.suffix == ".toml":
        try:
            import tomllib
        except ModuleNotFoundError as exc:  # pragma: no cover - Python 3.10
            raise ManifestError(f"{path}: a TOML manifest needs Python >= 3.11 (tomllib); write dataset.json "
                                "instead") from exc
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ManifestError(f"{path}: not valid TOML: {exc}") from exc
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ManifestError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from exc
    if not isinstance(data, dict):
        raise ManifestError(f"{path}: expected an object (a table) at the top level, got {type(data).__name__}")
    return data


class _Checker:
    """Typed look-ups in the raw manifest; every error names the file and the dotted key."""

    def __init__(self, file: Path) -> None:
        self.file = file

    def error(self, key: str, msg: str) -> ManifestError:
        return ManifestError(f"{self.file}: key '{key}' {msg} (see docs/datasets.md)")

    def keys(self, obj: Any, where: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(obj, dict):
            raise self.error(where, f"must be an object (a table), got {obj!r}")
        bad = sorted(set(obj) - set(allowed))
        if bad:
            raise self.error(f"{where}.{bad[0]}" if where else bad[0],
                             f"is unknown; valid keys{' of ' + where if where else ''}: {', '.join(allowed)}")
        return obj

    def number(self, obj: dict, key: str, where: str, lo: float | None = None, strict: bool = False,
               default: Any = None, required: bool = False) -> float | None:
        if key not in obj or obj[key] is None:
            if required:
                raise self.error(f"{where}{key}", "is missing" + (f" (a number > {lo})" if lo is not None else ""))
            return default
        v = obj[key]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if strict else v >= lo
        if not ok:
            bound = "" if lo is None else f" {'>' if strict else '>='} {lo:g}"
            raise self.error(f"{where}{key}", f"= {v!r}: expected a finite number{bound}")
        return float(v)

    def string(self, obj: dict, key: str, where: str, default: str | None = None, required: bool = False,
               choices: tuple[str, ...] | None = None) -> str | None:
        if key not in obj or obj[key] is None:
            if required:
                raise self.error(f"{where}{key}", "is missing" + (f" (one of {', '.join(choices)})" if choices else ""))
            return default
        v = obj[key]
        if not isinstance(v, str) or not v.strip():
            raise self.error(f"{where}{key}", f"= {v!r}: expected a non-empty string")
        if choices is not None and v not in choices:
            raise self.error(f"{where}{key}", f"= {v!r}: expected one of {', '.join(choices)}")
        return v

    def boolean(self, obj: dict, key: str, where: str, default: bool | None = None) -> bool:
        if key not in obj:
            if default is None:
                raise self.error(f"{where}{key}", "is missing (true or false)")
            return default
        v = obj[key]
        if not isinstance(v, bool):
            raise self.error(f"{where}{key}", f"= {v!r}: expected true or false")
        return v

    def range_(self, obj: dict, key: str, where: str) -> tuple[float, float] | None:
        if key not in obj or obj[key] is None:
            return None
        v = obj[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return float(v), float(v)
        if (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        for x in v) and v[0] <= v[1]):
            return float(v[0]), float(v[1])
        raise self.error(f"{where}{key}", f"= {v!r}: expected a number or an inclusive range [low, high]")


def _folder_file(ck: _Checker, root: Path, rel: str, key: str) -> Path:
    """``root / rel`` when ``rel`` is a relative path that stays inside the folder and names a file; else the
    error naming ``key`` (an absolute path or ``..`` out of the folder would make the folder's data id, and what
    travels with it, incomplete)."""
    inside = os.path.normpath(rel)
    if Path(rel).is_absolute() or inside == os.pardir or inside.startswith(os.pardir + os.sep):
        raise ck.error(key, f"= {rel!r}: must be a path inside the dataset folder {root} (relative, not leaving "
                            "it with '..')")
    path = root / rel
    if not path.is_file():
        raise ck.error(key, f"= {rel!r}: no such file {path}")
    return path


def parse_manifest(raw: dict, file: Path, root: Path) -> Manifest:
    """Check ``raw`` (the content of ``file`` in the folder ``root``) and return the :class:`Manifest`.

    Every problem raises :class:`ManifestError` naming ``file`` and the key: unknown keys, wrong types, missing
    required keys (``simulated``, ``rate_hz``, ``robot.urdf``, ``clips``), files that are not in the folder,
    duplicated clip names, unknown roles, splits naming unknown clips or selecting none, a clip in both the train
    and test part of a split, a cut-off not below the Nyquist frequency, a filter order other than 2.
    """
    ck = _Checker(file)
    ck.keys(raw, "", TOP_KEYS)
    fmt = raw.get("format", FORMAT_VERSION)
    if fmt != FORMAT_VERSION:
        raise ck.error("format", f"= {fmt!r}: this version reads format {FORMAT_VERSION}")
    name = ck.string(raw, "name", "", default=root.resolve().name) or root.resolve().name
    simulated = ck.boolean(raw, "simulated", "")
    origin = "SIMULATED data" if simulated else "MEASURED data"
    label = ck.string(raw, "label", "", default=None)
    if label is None:
        label = f"{origin} ({name})"
    else:
        other = "MEASURED data" if simulated else "SIMULATED data"
        if label.upper().startswith(other.upper()):
            raise ck.error("label", f"= {label!r} contradicts 'simulated' = {str(simulated).lower()}")
        if not label.startswith(origin):
            label = f"{origin} ({label})"
    rate = ck.number(raw, "rate_hz", "", lo=0.0, strict=True, required=True)
    assert rate is not None
    # robot
    if "robot" not in raw:
        raise ck.error("robot", "is missing (an object with at least 'urdf')")
    rob = ck.keys(raw["robot"], "robot", ROBOT_KEYS)
    urdf_rel = ck.string(rob, "urdf", "robot.", required=True)
    assert urdf_rel is not None
    urdf = _folder_file(ck, root, urdf_rel, "robot.urdf")
    resample = ck.number(raw, "resample_hz", "", lo=0.0, strict=True)
    if resample is not None and not resample < rate:
        raise ck.error("resample_hz", f"= {resample:g} Hz: must be below 'rate_hz' = {rate:g} Hz (resampling "
                                      "lowers the rate; leave it out to keep the files' rate)")
    run_rate = rate if resample is None else resample
    gains = rob.get("drive_gains")
    if gains is not None:
        vals = gains if isinstance(gains, list) else [gains]
        if not vals or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0
                               for x in vals):
            raise ck.error("robot.drive_gains", f"= {gains!r}: expected a number > 0 or a list of them, one per "
                                                "joint [Nm/A]")
        gains = tuple(float(x) for x in vals)
    locks = rob.get("lock_joints")
    if locks is not None:
        if isinstance(locks, list) and all(isinstance(x, str) for x in locks):
            locks = tuple(locks)
        elif isinstance(locks, dict) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             for v in locks.values()):
            locks = {str(k): float(v) for k, v in locks.items()}
        else:
            raise ck.error("robot.lock_joints", f"= {locks!r}: expected a list of joint names or an object "
                                                "joint -> position [rad or m]")
    remove = rob.get("remove_bodies", [])
    if not isinstance(remove, list) or not all(isinstance(x, str) for x in remove):
        raise ck.error("robot.remove_bodies", f"= {remove!r}: expected a list of link names")
    # acceleration filter
    acc = ck.keys(raw.get("acceleration", {}), "acceleration", ACCEL_KEYS)
    cutoff = ck.number(acc, "cutoff_hz", "acceleration.", lo=0.0, strict=True)
    if cutoff is not None and cutoff >= run_rate / 2:
        raise ck.error("acceleration.cutoff_hz", f"= {cutoff:g} Hz: must be below the Nyquist frequency "
                                                 f"{'resample_hz' if resample else 'rate_hz'} / 2 = {run_rate / 2:g} "
                                                 "Hz")
    order = acc.get("order", SUPPORTED_ORDER)
    if order != SUPPORTED_ORDER or isinstance(order, bool):
        raise ck.error("acceleration.order", f"= {order!r}: only {SUPPORTED_ORDER} is supported (the Butterworth "
                                             "order of benchmark.data.preprocess, FILTER_ORDER)")
    val = ck.keys(raw.get("validation", {}), "validation", VALIDATION_KEYS)
    val_by = ck.string(val, "by", "validation.", choices=VAL_MODES)
    frac = ck.number(val, "fraction", "validation.", lo=0.0, strict=True, default=0.2)
    assert frac is not None
    if not frac < 1:
        raise ck.error("validation.fraction", f"= {frac:g}: expected a fraction in (0, 1)")
    repair = ck.boolean(raw, "repair", "", default=False)
    # clips
    clips_raw = raw.get("clips")
    if not isinstance(clips_raw, list) or not clips_raw:
        raise ck.error("clips", "is missing or empty: expected a list of {file, role, speed_pct, load_kg}")
    clips: list[ClipSpec] = []
    names: dict[str, int] = {}
    files: dict[Path, int] = {}  # resolved path -> clip index: a file is one clip (no leak under another name)
    for k, c in enumerate(clips_raw):
        where = f"clips[{k}]."
        ck.keys(c, f"clips[{k}]", CLIP_KEYS)
        f = ck.string(c, "file", where, required=True)
        assert f is not None
        real = _folder_file(ck, root, f, f"{where}file").resolve()
        if real in files:
            j = files[real]
            raise ck.error(f"{where}file", f"= {f!r} is the same file as clips[{j}].file = {clips[j].file!r} (clip "
                                           f"{clips[j].name!r}); a file is one clip (to use a clip in another part, "
                                           "name it in the split's list)")
        files[real] = k
        nm = ck.string(c, "name", where, default=Path(f).stem) or Path(f).stem
        if nm in names:
            raise ck.error(f"{where}name", f"= {nm!r}: duplicated (clips[{names[nm]}] has it too); names are unique")
        names[nm] = k
        role = ck.string(c, "role", where, required=True, choices=ROLES)
        assert role is not None
        clips.append(ClipSpec(f, nm, role, ck.number(c, "speed_pct", where, lo=0.0),
                              ck.number(c, "load_kg", where, lo=0.0)))
    # splits
    splits: dict[str, SplitSpec] = {}
    sp_raw = raw.get("splits")
    if sp_raw is None:
        sp_raw = {"all": {"title": f"{name}: all training clips -> all test clips", "train": {"role": "train"},
                          "test": {"role": "test"}}}
    if not isinstance(sp_raw, dict) or not sp_raw:
        raise ck.error("splits", f"= {sp_raw!r}: expected an object split name -> {{train, test, validation}}")
    for sname, s in sp_raw.items():
        where = f"splits.{sname}"
        ck.keys(s, where, SPLIT_KEYS)
        parts: dict[str, tuple[str, ...] | Rule] = {}
        folds = s.get("folds")
        if folds is not None:
            if not isinstance(folds, int) or isinstance(folds, bool) or folds < 2:
                raise ck.error(f"{where}.folds", f"= {folds!r}: expected an integer >= 2 (rotating test folds over "
                                                 "the clips of 'train')")
            if "test" in s:
                raise ck.error(f"{where}.test", "is given with 'folds': the folds rotate the test clips over the "
                                                "clips of 'train'; leave 'test' out")
        for part in ("train", "test"):
            if part == "test" and folds is not None:
                continue
            if part not in s:
                raise ck.error(f"{where}.{part}", "is missing: a list of clip names or a rule {role, speed_pct, "
                                                  "load_kg}")
            v = s[part]
            if isinstance(v, list):
                if not v or not all(isinstance(x, str) for x in v):
                    raise ck.error(f"{where}.{part}", f"= {v!r}: expected a non-empty list of clip names")
                unknown = [x for x in v if x not in names]
                if unknown:
                    raise ck.error(f"{where}.{part}", f"names unknown clip(s) {unknown}; clips: {sorted(names)}")
                parts[part] = tuple(v)
            else:
                ck.keys(v, f"{where}.{part}", RULE_KEYS)
                role = ck.string(v, "role", f"{where}.{part}.", default=part, choices=ROLES)
                assert role is not None
                parts[part] = Rule(role, ck.range_(v, "speed_pct", f"{where}.{part}."),
                                   ck.range_(v, "load_kg", f"{where}.{part}."))
            sel = select(clips, parts[part])
            if not sel:
                raise ck.error(f"{where}.{part}", f"selects no clip ({describe_part(parts[part])})")
        if folds is not None:
            pool = select(clips, parts["train"])
            if folds > len(pool):
                raise ck.error(f"{where}.folds", f"= {folds}: more folds than the {len(pool)} clips of 'train'")
        else:
            both = set(select(clips, parts["train"])) & set(select(clips, parts["test"]))
            if both:
                raise ck.error(where, f"has clip(s) {sorted(both)} in both train and test")
        title = ck.string(s, "title", f"{where}.", default=str(sname)) or str(sname)
        regime = ck.string(s, "regime", f"{where}.", default="", choices=REGIMES) or ""
        splits[str(sname)] = SplitSpec(str(sname), title, parts["train"], parts.get("test"),
                                       ck.string(s, "validation", f"{where}.", choices=VAL_MODES), folds, regime)
    return Manifest(file=file, root=root, name=name, label=label, description=str(raw.get("description", "")),
                    simulated=simulated, rate_hz=rate, urdf=urdf, robot_name=ck.string(rob, "name", "robot."),
                    drive_gains=gains, lock_joints=locks, base_link=ck.string(rob, "base_link", "robot."),
                    tip_link=ck.string(rob, "tip_link", "robot."), remove_bodies=tuple(remove), cutoff_hz=cutoff,
                    order=int(order), val_by=val_by, val_fraction=frac, repair=repair, clips=tuple(clips),
                    splits=splits, resample_hz=resample)


def select(clips: tuple[ClipSpec, ...] | list[ClipSpec], part: tuple[str, ...] | Rule) -> list[str]:
    """Names of the clips a split part takes, in manifest order (a name list in its own order)."""
    if isinstance(part, Rule):
        return [c.name for c in clips if part.matches(c)]
    return list(part)


def describe_part(part: tuple[str, ...] | Rule) -> str:
    return part.describe() if isinstance(part, Rule) else f"clips {', '.join(part)}"


def _column_names(path: Path) -> list[str]:
    """Column names of a clip file from its header line (CSV) or schema (Parquet), without reading the data; []
    when unreadable (the loader reports that file properly)."""
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names)
        with open(path, encoding="utf-8-sig", errors="replace") as fh:
            for line in fh:
                if line.strip():
                    return [x.strip() for x in line.split(",")]
    except Exception:  # noqa: BLE001 - a look-ahead only; load() raises the real error
        return []
    return []


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


# --- the plugin ----------------------------------------------------------------------------------------------------
class FolderDataset(Dataset):
    """A dataset folder (module docstring); ``simulated`` and ``label`` come from its manifest."""

    name = "folder"
    config_section = None

    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        self.manifest_path = find_manifest(self.root)
        self.manifest = parse_manifest(read_manifest(self.manifest_path), self.manifest_path, self.root)
        self.simulated = self.manifest.simulated  # type: ignore[misc]  # per instance: the manifest says
        self._robot = None
        self._clips: dict | None = None  # clip name -> Clip (raw, extras grouped)
        self._qdd_given: list[str] = []

    @property
    def label(self) -> str:
        return self.manifest.label

    def describe(self) -> dict[str, Any]:
        m = self.manifest
        qdd = list(self._qdd_given) if self._clips is not None else [
            c.name for c in m.clips if "qdd1" in _column_names(m.root / c.file)]
        return {"name": self.name, "dataset": m.name, "simulated": self.simulated, "label": self.label,
                "path": str(self.root), "manifest": str(self.manifest_path), "rate_hz": m.run_rate_hz,
                "recorded_rate_hz": m.rate_hz, "resample_hz": m.resample_hz, "qdd_given": qdd}

    # --- the protocol ------------------------------------------------------------------------------------------
    def robot(self, cfg: dict | None = None):
        """The URDF's model with the manifest's gains, locked joints, sub-chain and removed bodies (cached)."""
        if self._robot is None:
            from identification.robot import from_urdf

            m = self.manifest
            try:
                robot = from_urdf(m.urdf, name=m.robot_name, base_link=m.base_link, tip_link=m.tip_link,
                                  lock_joints=m.lock_joints, remove_bodies=m.remove_bodies, package_dirs=[m.root])
            except (ValueError, FileNotFoundError) as exc:
                raise ManifestError(f"{m.file}: key 'robot': {exc}") from exc
            if m.drive_gains is not None:
                g = np.asarray(m.drive_gains, float)
                if g.size == 1:
                    g = np.full(robot.n, g[0])
                if g.size != robot.n:
                    raise ManifestError(f"{m.file}: key 'robot.drive_gains' has {g.size} values, the robot of "
                                        f"{m.urdf.name} has {robot.describe_joints()} (one gain per joint, or one "
                                        "for all) [Nm/A]")
                robot = replace(robot, drive_gain=g)
            self._robot = robot
        return self._robot

    def split_names(self, cfg: dict) -> list[str]:
        """The manifest's splits, a folded one as its folds ``<name>~fold1..k``."""
        from benchmark.data.splits import fold_name

        out = []
        for name, sp in self.manifest.splits.items():
            out += [fold_name(name, i) for i in range(1, sp.folds + 1)] if sp.folds else [name]
        return out

    def split_title(self, name: str) -> tuple[str, str]:
        from benchmark.data.splits import parse_fold

        base, fold = parse_fold(name)
        sp = self.manifest.splits.get(name) or self.manifest.splits.get(base)
        if sp is None:
            return "", name
        return "", sp.title + (f", fold {fold} of {sp.folds}" if fold is not None and name not in
                               self.manifest.splits else "")

    def split_clips(self, name: str) -> tuple[SplitSpec, list[str], list[str]]:
        """``(spec, training clip names, test clip names)`` of split ``name`` (a fold ``<base>~fold<i>`` of a
        folded split: its fold of the pool tests, the rest of the pool trains, whole clips)."""
        from benchmark.data.splits import parse_fold, run_folds

        m = self.manifest
        if name in m.splits and not m.splits[name].folds:
            sp = m.splits[name]
            return sp, select(m.clips, sp.train), select(m.clips, sp.test)
        base, fold = parse_fold(name)
        sp = m.splits.get(base)
        if sp is None or not sp.folds or fold is None or not 1 <= fold <= sp.folds:
            raise ManifestError(f"{m.file}: no split {name!r}; splits: {', '.join(self.split_names({}))}")
        pool = select(m.clips, sp.train)
        test = run_folds(pool, sp.folds)[fold - 1]
        return sp, [n for n in pool if n not in test], list(test)

    def rate_hz(self, cfg: dict) -> float:
        """The run's rate [Hz]: the manifest's ``resample_hz`` where given, else its ``rate_hz``."""
        return self.manifest.run_rate_hz

    def cutoff_hz(self, cfg: dict) -> float:
        """The manifest's ``acceleration.cutoff_hz`` [Hz], else the config's ``preprocess.cutoff_hz``."""
        c = self.manifest.cutoff_hz
        return float(cfg["preprocess"]["cutoff_hz"]) if c is None else c

    def check_config(self, cfg: dict) -> None:
        cut = self.cutoff_hz(cfg)
        if cut >= self.manifest.run_rate_hz / 2:
            raise ConfigError(f"config key 'preprocess.cutoff_hz' = {cut:g} Hz: must be below the Nyquist frequency "
                              f"{self.manifest.run_rate_hz / 2:g} Hz of dataset {self.manifest.file} (or set "
                              "'acceleration.cutoff_hz' in the manifest)")

    def noise_free_torque(self, clip) -> np.ndarray | None:
        """The clip's ``tau_true1..n`` columns [Nm] when the manifest says the data are simulated, else None."""
        if not self.simulated:
            return None
        extra = getattr(clip, "extra", None)
        return extra.get("tau_true") if extra is not None else getattr(clip, "tau_true", None)

    # --- loading -------------------------------------------------------------------------------------------------
    def clips(self, log=print) -> dict:
        """Every clip of the manifest (name -> :class:`benchmark.data.schema.Clip`), loaded once and checked: the
        generic schema, the sample rate, drive gains where a file holds current only; resampled to ``resample_hz``
        where the manifest gives it (:func:`benchmark.data.preprocess.resample_clip`)."""
        if self._clips is not None:
            return self._clips
        from benchmark.data.preprocess import resample_clip
        from benchmark.data.schema import BadInputError, ClipMeta
        from benchmark.identify_cli import load_clip

        m = self.manifest
        robot = self.robot()
        for note in robot.notes:  # locked joints, unspecified limits, links without <inertial>
            log(f"{m.urdf.name}: {note}")
        out = {}
        for spec in m.clips:
            path = m.root / spec.file
            meta = ClipMeta(robot=robot.name, name=spec.name, payload_kg=spec.load_kg, speed_pct=spec.speed_pct,
                            role=spec.role, source=str(path))
            clip = load_clip(path, robot, repair=m.repair, log=log, meta=meta,
                             gains_from=None if m.drive_gains else f"{m.file} key 'robot.drive_gains'")
            if len(clip) > 2:
                dt = float(np.median(np.diff(clip.t)))
                if abs(dt * m.rate_hz - 1.0) > 0.02:
                    ms = abs(dt * m.rate_hz / 1000.0 - 1.0) <= 0.02
                    raise BadInputError(f"{path}: median time step {dt:.6g} s ({1 / dt:.4g} Hz), but {m.file} key "
                                        f"'rate_hz' = {m.rate_hz:g} Hz" + (
                                            f"; column 't' looks like milliseconds (a step of {dt:.6g} ms): t must "
                                            "be in seconds [s]" if ms else ""))
            if m.resample_hz is not None:
                clip = resample_clip(clip, m.resample_hz)
            if "qdd" in clip.extra:
                self._qdd_given.append(spec.name)
            out[spec.name] = clip
        if self._qdd_given:
            log(f"{m.name}: qdd columns given in {len(self._qdd_given)} clip(s) ({', '.join(self._qdd_given)}): "
                "they are the acceleration there, used instead of differentiating the velocity (every task, no "
                "filter)")
        if m.resample_hz is not None:
            log(f"{m.name}: every clip resampled from {m.rate_hz:g} Hz to {m.resample_hz:g} Hz ({RESAMPLE_TEXT})")
        self._clips = out
        return out

    def _identification_clips(self, cfg: dict, clips: dict) -> tuple[list, list, list[str]]:
        """``(identification clips, validation clips, notes)`` of the identification stage: the roles, else the
        default split's training / test clips (the notes say so)."""
        ident = [c for c in clips.values() if c.meta.role == "identification"]
        valid = [c for c in clips.values() if c.meta.role == "validation"]
        default = self.default_split(cfg)
        notes = []
        if not ident:
            ident = [clips[n] for n in self.split_clips(default)[1]]
            notes.append(f"no identification clips in the manifest: identified on the training clips of split "
                         f"{default!r}")
        if not valid:
            valid = [clips[n] for n in self.split_clips(default)[2]]
            notes.append(f"no validation clips in the manifest: validated on the test clips of split {default!r}")
        return ident, valid, notes

    def _check_identification(self, cfg: dict, clips: dict) -> None:
        """Enough identification samples for every variant of the identification stage (``BadInputError``
        naming the clips' files otherwise), checked with the dataset, before any stage runs."""
        from benchmark.data.schema import BadInputError
        from benchmark.identify_cli import VARIANTS
        from identification.friction import friction_model
        from identification.identify import Layout
        from identification.regressor import DEFAULT_COULOMB_EPS

        n = self.robot().n
        ident, valid, _ = self._identification_clips(cfg, clips)
        label, p = max(((lbl, Layout(n, friction_model(f)[0], False, DEFAULT_COULOMB_EPS).p)
                        for lbl, _, f in VARIANTS), key=lambda x: x[1])
        rows = sum(len(c) for c in ident)
        if rows * n < p:
            files = ", ".join(f"{c.meta.source} ({len(c)} samples)" for c in ident)
            raise BadInputError(f"{files}: the identification clips hold {rows} samples x {n} joints < the {p} "
                                f"parameters of {label}; the identification stage needs at least {-(-p // n)} "
                                "samples (many more to identify anything)")
        short = [c for c in valid if len(c) < 2]
        if short:
            raise BadInputError(f"{short[0].meta.source}: validation clip {short[0].meta.name!r} has {len(short[0])} "
                                "sample(s); the identification stage scores on at least 2")

    def _prepared_if_given(self, clip):
        """A clip with ``qdd`` columns as an already prepared clip (its acceleration used as given), else as is."""
        if "qdd" not in clip.extra:
            return clip
        from benchmark.data.preprocess import Prepared

        return Prepared(t=np.asarray(clip.t, float), q=np.asarray(clip.q, float), qd=np.asarray(clip.qd, float),
                        qdd=np.asarray(clip.extra["qdd"], float), tau=np.asarray(clip.tau, float),
                        filter="given (qdd columns)", cutoff_hz=float("nan"), name=clip.meta.name,
                        tau_true=clip.extra.get("tau_true"))

    def build_splits(self, cfg: dict, log=print) -> dict:
        """``{name: Split}`` of raw clips (clips with qdd columns already prepared), 80/20 train/validation."""
        from benchmark.data.schema import BadInputError
        from benchmark.data.splits import Split, parse_fold, train_validation
        from benchmark.stages.windows import max_window

        m = self.manifest
        clips = self.clips(log)
        need = max_window(cfg) + 2
        out = {}
        for name in self.split_names(cfg):
            sp, train_names, test_names = self.split_clips(name)
            by = sp.validation or m.val_by or cfg["split_options"]["val_by"]
            picked = [clips[n] for n in train_names]
            if by == "clip":
                if len(picked) < 2:
                    raise ManifestError(f"{m.file}: key 'splits.{name}.train' selects {len(picked)} clip, too few "
                                        f"for whole-clip validation; set 'splits.{name}.validation' = \"block\"")
            train, val = train_validation(picked, by, m.val_fraction)
            test = [clips[n] for n in test_names]
            for c in train + val + test:
                if len(c) < need:
                    raise BadInputError(f"{c.meta.source}: clip {c.meta.name!r} of split {name!r} has {len(c)} "
                                        f"samples, fewer than the {need} the run needs (longest window + 2)")
            fold = parse_fold(name)[1] if sp.folds else None
            rule = (f"train {describe_part(sp.train)} -> test {describe_part(sp.test)}" if not sp.folds else
                    f"{describe_part(sp.train)}, fold {fold} of {sp.folds}: test clips {', '.join(test_names)}")
            out[name] = Split(name=name, train=[self._prepared_if_given(c) for c in train],
                              val=[self._prepared_if_given(c) for c in val],
                              test=[self._prepared_if_given(c) for c in test], val_mode=by, rule=rule,
                              picked_train=list(train_names), regime=sp.regime, fold=fold, n_folds=sp.folds)
        return out

    def load(self, cfg: dict, scale: float, log=print) -> tuple[dict, str]:
        """Every file checked (the run calls this before it takes its lock): no two clips with the same content,
        every clip in the schema, every split and the identification stage's clips usable."""
        m = self.manifest
        files = {c.name: _file_digest(m.root / c.file) for c in m.clips}
        seen: dict[str, int] = {}
        for k, c in enumerate(m.clips):
            j = seen.setdefault(files[c.name], k)
            if j != k:
                raise ManifestError(f"{m.file}: key 'clips[{k}].file' = {c.file!r} has the same content as "
                                    f"clips[{j}].file = {m.clips[j].file!r} (sha256 {files[c.name]}): one recording in "
                                    "two clips could put it on both sides of a split; keep one (see docs/datasets.md)")
        splits = self.build_splits(cfg, log)
        if cfg["identification"]["enabled"]:
            self._check_identification(cfg, self.clips(log))
        log(f"{m.name} ({self.label}): {len(m.clips)} clips; " + "; ".join(v.describe() for v in splits.values()))
        key = {"manifest": read_manifest(m.file), "files": files, "urdf": _file_digest(m.urdf),
               "val_by": {n: s.val_mode for n, s in splits.items()}}
        return splits, config_hash(key)

    def summary(self, cfg: dict) -> str | None:
        from benchmark.data.summary import describe_clips

        m = self.manifest
        robot = self.robot(cfg)
        clips = self.clips()
        cut = self.cutoff_hz(cfg)
        lines = [f"{self.label}: dataset folder {self.root} (manifest {m.file.name})"]
        if m.description:
            lines.append(m.description)
        lines.append(f"robot {robot.name} from {m.urdf.name}: {robot.n} joints ({', '.join(robot.joint_names)})"
                     + (f", locked {dict(robot.locked_joints)}" if robot.locked_joints else "")
                     + f"; drive gains [Nm/A] {' '.join(f'{g:g}' for g in robot.drive_gain)}")
        rate = (f"sample rate {m.rate_hz:g} Hz" if m.resample_hz is None else
                f"recorded at {m.rate_hz:g} Hz, resampled to {m.resample_hz:g} Hz ({RESAMPLE_TEXT})")
        lines.append(f"{rate}; acceleration: Butterworth order {m.order} low-pass at {cut:g} Hz "
                     f"({'manifest' if m.cutoff_hz is not None else 'config preprocess.cutoff_hz'}) + difference"
                     + (f"; qdd columns given (used as is) in {', '.join(self._qdd_given)}" if self._qdd_given else ""))
        tau_true = [n for n, c in clips.items() if "tau_true" in c.extra]
        if self.simulated:
            lines.append("noise-free torque (tau_true columns): " + (f"{len(tau_true)} of {len(clips)} clips"
                                                                      if tau_true else "none (no noise floor row)"))
        for role in ROLES:
            sel = [c for c in clips.values() if c.meta.role == role]
            if sel:
                lines.append(describe_clips(sel, f"role {role}"))
        for name, sp in m.splits.items():
            lines.append(f"split {name} ({sp.title}): train {describe_part(sp.train)}; test "
                         + (describe_part(sp.test) if not sp.folds else f"{sp.folds} rotating folds of those clips"))
        return "\n".join(lines)

    # --- identification ------------------------------------------------------------------------------------------
    def identification_runs(self, cfg: dict, splits: dict, excitation=None, log=print) -> IdentificationRuns:
        """The identification clips, validated on the validation clips (the roles; else the default split's
        training and test clips, and the text says so)."""
        m = self.manifest
        cut = self.cutoff_hz(cfg)
        ident, valid, notes = self._identification_clips(cfg, self.clips(log))
        if m.resample_hz is not None:
            notes.append(f"every clip resampled from {m.rate_hz:g} Hz to {m.resample_hz:g} Hz ({RESAMPLE_TEXT})")
        header = (f"{self.label}. Identification on the identification clips, validation on the validation clips "
                  f"(never used for fitting); acceleration zero-phase {cut:g} Hz where no qdd columns are given; the "
                  "prior row is the URDF's own model (inertias, <dynamics> friction), never fitted.")
        return IdentificationRuns(
            title=f"Identification on {m.name} ({'SIMULATED' if self.simulated else 'MEASURED'})", train=ident,
            validation={"validation": valid}, header=header, cutoff_hz=cut,
            reference_labels={"tau_true": "tau_true (noise-free)"}, notes=tuple(notes))
