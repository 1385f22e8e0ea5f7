"""The dataset-folder manifest (``dataset.json`` or ``dataset.toml``): its schema as typed models (pydantic), the
checked result (:class:`Manifest` with :class:`ClipSpec`, :class:`Rule`, :class:`SplitSpec`) and
:func:`parse_manifest`. The format, with an example, is in ``docs/datasets.md``; every error names the manifest file
and the dotted key (``dataset.json: key 'splits.x.train' names unknown clip(s) ...``).

The models (:class:`RawManifest` and its parts) hold every key, its type, its default and what it means; checks that
need the folder or other keys (files inside the folder, unique clip names, splits selecting clips, no clip in both
parts of a split, a cut-off below the Nyquist frequency) are :func:`parse_manifest`'s.
"""

import json
import math
import os
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StrictBool, StrictInt
from pydantic import ValidationError as _ValidationError

from benchmark.data.splits import REGIMES, VAL_MODES
from benchmark.errors import ConfigError

MANIFEST_NAMES = ("dataset.json", "dataset.toml")
ROLES = ("train", "test", "identification", "validation")
SUPPORTED_ORDER = 2  # benchmark.data.preprocess.FILTER_ORDER
FORMAT_VERSION = 1


class ManifestError(ConfigError):
    """A bad dataset manifest; the message names the manifest file and the key."""


# --- the schema -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Say:
    """How an error at a key reads: ``bad`` after ``= value:`` for a value of the wrong type (a check of ours says
    its own words), ``missing`` when the key is absent (or null, with ``null_missing``)."""

    bad: str
    missing: str = "is missing"
    null_missing: bool = False


def _check(pred: Callable[[Any], bool], words: str) -> AfterValidator:
    """A check after the type's; ``words`` (``expected ...``) when it fails."""

    def f(v: Any) -> Any:
        if not pred(v):
            raise ValueError(words)
        return v

    return AfterValidator(f)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def Number(lo: float | None = None, strict: bool = False) -> Any:  # noqa: N802 (a type)
    """A finite number (not a bool) ``>= lo`` (``> lo`` with ``strict``), read as float."""
    op = ">" if strict else ">="
    words = "expected a finite number" + ("" if lo is None else f" {op} {lo:g}")

    def num(v: Any) -> float:
        if not (_is_num(v) and math.isfinite(v) and (lo is None or (v > lo if strict else v >= lo))):
            raise ValueError(words)
        return float(v)

    missing = "is missing" + ("" if lo is None else f" (a number {op} {lo})")
    return Annotated[float, BeforeValidator(num), Say(words, missing, null_missing=True)]


def _text(v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ValueError("expected a non-empty string")
    return v


Text = Annotated[str, BeforeValidator(_text), Say("expected a non-empty string", null_missing=True)]


def OneOf(choices: tuple[str, ...]) -> Any:  # noqa: N802
    """A non-empty string, one of ``choices``."""
    words = f"one of {', '.join(choices)}"
    return Annotated[Text, _check(lambda v: v in choices, "expected " + words),
                     Say("expected " + words, f"is missing ({words})", null_missing=True)]


Flag = Annotated[StrictBool, Say("expected true or false", "is missing (true or false)")]


def _range(v: Any) -> tuple[float, float]:
    if _is_num(v):
        return float(v), float(v)
    if isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v) and v[0] <= v[1]:
        return float(v[0]), float(v[1])
    raise ValueError("expected a number or an inclusive range [low, high]")


Range = Annotated[Any, BeforeValidator(_range), Say("expected a number or an inclusive range [low, high]")]


def _gains(v: Any) -> tuple[float, ...] | None:
    if v is None:
        return None
    vals = v if isinstance(v, list) else [v]
    if not vals or not all(_is_num(x) and math.isfinite(x) and x > 0 for x in vals):
        raise ValueError("expected a number > 0 or a list of them, one per joint [Nm/A]")
    return tuple(float(x) for x in vals)


def _locks(v: Any) -> dict[str, float] | tuple[str, ...] | None:
    if v is None:
        return None
    if isinstance(v, list) and all(isinstance(x, str) for x in v):
        return tuple(v)
    if isinstance(v, dict) and all(_is_num(x) for x in v.values()):
        return {str(k): float(x) for k, x in v.items()}
    raise ValueError("expected a list of joint names or an object joint -> position [rad or m]")


def _names(v: Any) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ValueError("expected a list of link names")
    return tuple(v)


def _format(v: Any) -> Any:
    if v != FORMAT_VERSION:
        raise ValueError(f"this version reads format {FORMAT_VERSION}")
    return v


def _order(v: Any) -> int:
    if v != SUPPORTED_ORDER or isinstance(v, bool):
        raise ValueError(f"only {SUPPORTED_ORDER} is supported (the Butterworth order of benchmark.data.preprocess, "
                         "FILTER_ORDER)")
    return int(v)


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RawRobot(_Part):
    """``robot``: the URDF and how to read it (:func:`identification.urdf.from_urdf`)."""

    urdf: Text = Field(description="the robot's URDF, a path inside the folder (required)")
    name: Text | None = Field(None, description="the robot's name (default: the URDF's)")
    drive_gains: Annotated[tuple[float, ...] | None, BeforeValidator(_gains), Say("")] = Field(
        None, description="drive gains [Nm/A] (one, or one per joint) that turn the current columns `i1..in` into "
                          "torque; null: the files hold torque")
    lock_joints: Annotated[Any, BeforeValidator(_locks), Say("")] = Field(
        None, description="joints locked at 0 (a list) or at a position (an object joint -> position [rad or m])")
    base_link: Text | None = Field(None, description="the chain's first link (default: the URDF's root)")
    tip_link: Text | None = Field(None, description="the chain's last link (default: the URDF's only leaf)")
    remove_bodies: Annotated[tuple[str, ...], BeforeValidator(_names), Say("")] = Field(
        (), description="links removed before reading the chain")


class RawAcceleration(_Part):
    """``acceleration``: the low-pass filter of the velocity before differencing."""

    cutoff_hz: Number(0.0, strict=True) | None = Field(
        None, description="cut-off [Hz], below the Nyquist frequency of the run's rate (null: the config's "
                          "`preprocess.cutoff_hz`)")
    order: Annotated[Any, AfterValidator(_order), Say("")] = Field(
        SUPPORTED_ORDER, description="the Butterworth order (only the preprocessing's, 2)")


class RawValidation(_Part):
    """``validation``: the early-stopping validation carved out of each split's training clips."""

    by: OneOf(VAL_MODES) | None = Field(None, description="`clip` (whole clips) or `block` (the last part of each); "
                                                             "null: the config's `split_options.val_by`")
    fraction: Number(0.0, strict=True) | None = Field(0.2, description="the validation share, in (0, 1) (null: "
                                                                       "the default)")


class RawClip(_Part):
    """``clips[k]``: one clip file."""

    file: Text = Field(description="the clip's file, a path inside the folder (required; one clip per file)")
    name: Text | None = Field(None, description="its unique name (default: the file's stem)")
    role: OneOf(ROLES) = Field(description="`train`, `test` (the predictors' splits), `identification` or "
                                           "`validation` (the identification stage); required")
    speed_pct: Number(0.0) | None = Field(None, description="speed label [% of the joint velocity limits]")
    load_kg: Number(0.0) | None = Field(None, description="load label [kg]")


class RawRule(_Part):
    """A split part given as a rule on the clips' role and labels."""

    role: OneOf(ROLES) | None = Field(None, description="the role selected (default: the part's name)")
    speed_pct: Range | None = Field(None, description="speed [%]: a value or an inclusive range [low, high]")
    load_kg: Range | None = Field(None, description="load [kg]: a value or an inclusive range [low, high]")


_FOLDS = "expected an integer >= 2 (rotating test folds over the clips of 'train')"
_SPLITS = "expected an object split name -> {train, test, validation}"
_PART_SAY = Say("expected a non-empty list of clip names", "is missing: a list of clip names or a rule {role, "
                                                           "speed_pct, load_kg}")


class RawSplit(_Part):
    """``splits.<name>``: a named split."""

    title: Text | None = Field(None, description="its title in the tables (default: its name)")
    train: Annotated[Any, _PART_SAY] = Field(
        None, description="a list of clip names or a rule {role, speed_pct, load_kg}; with `folds`, the pool")
    test: Annotated[Any, _PART_SAY] = Field(None, description="the same (left out with `folds`)")
    validation: OneOf(VAL_MODES) | None = Field(None, description="its validation mode (default: the manifest's)")
    folds: Annotated[StrictInt | None, _check(lambda v: v is None or v >= 2, _FOLDS),
                     Say(_FOLDS)] = Field(
        None, description="k rotating test folds over the clips of `train` (each its own split `<name>~fold<i>`)")
    regime: OneOf(REGIMES) | None = Field(None, description="what the split tests (default: unspecified)")


class RawManifest(_Part):
    """The manifest's top level."""

    format: Annotated[Any, AfterValidator(_format), Say("")] = Field(
        FORMAT_VERSION, description="the manifest format version")
    name: Text | None = Field(None, description="the dataset's name (default: the folder's)")
    label: Text | None = Field(None, description="its label, prefixed with MEASURED data / SIMULATED data "
                                                    "(default: that and the name)")
    description: Any = Field("", description="free text")
    simulated: Flag = Field(description="true for simulated recordings, false for measured ones (required)")
    rate_hz: Number(0.0, strict=True) = Field(description="the files' sample rate [Hz] (required)")
    resample_hz: Number(0.0, strict=True) | None = Field(
        None, description="run at this rate [Hz], below `rate_hz` (causal anti-alias filter first)")
    robot: Annotated[RawRobot, Say("", "is missing (an object with at least 'urdf')")] = Field(
        description="the robot (required)")
    acceleration: RawAcceleration = Field(default_factory=RawAcceleration, description=RawAcceleration.__doc__)
    validation: RawValidation = Field(default_factory=RawValidation, description=RawValidation.__doc__)
    repair: Flag = Field(False, description="repair the clips' gaps and repeated time stamps instead of refusing them")
    clips: Annotated[list[RawClip], Field(min_length=1),
                     Say("", "is missing or empty: expected a list of {file, role, speed_pct, load_kg}")] = Field(
        description="the clips (required, at least one)")
    splits: Annotated[dict[str, RawSplit] | None, _check(lambda v: v is None or bool(v), _SPLITS),
                      Say(_SPLITS)] = Field(
        None, description="the named splits (default: one split `all`, every train clip -> every test clip)")


def _keys(model: type[BaseModel]) -> tuple[str, ...]:
    return tuple(model.model_fields)


TOP_KEYS = _keys(RawManifest)
ROBOT_KEYS = _keys(RawRobot)
ACCEL_KEYS = _keys(RawAcceleration)
VALIDATION_KEYS = _keys(RawValidation)
CLIP_KEYS = _keys(RawClip)
SPLIT_KEYS = _keys(RawSplit)
RULE_KEYS = _keys(RawRule)


# --- the checked manifest -------------------------------------------------------------------------------------------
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


# --- reading and checking -------------------------------------------------------------------------------------------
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


def _error(file: Path, key: str, msg: str) -> ManifestError:
    return ManifestError(f"{file}: key '{key}' {msg} (see docs/datasets.md)")


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _annotated(info) -> Any:
    return Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation


_UNIONS = (Union, types.UnionType)


def _say(tp: Any) -> Say | None:
    if get_origin(tp) is Annotated:
        args = get_args(tp)
        for m in reversed(args[1:]):
            if isinstance(m, Say):
                return m
        return _say(args[0])
    if get_origin(tp) in _UNIONS:  # Optional[X]
        for a in get_args(tp):
            s = _say(a)
            if s is not None:
                return s
    return None


def _model_of(tp: Any) -> type[BaseModel] | None:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    if get_origin(tp) is Annotated or get_origin(tp) in _UNIONS:
        for a in get_args(tp):
            m = _model_of(a)
            if m is not None:
                return m
    return None


def _item(tp: Any) -> Any:
    """The entry type of a list or dict annotation (through Annotated / Optional)."""
    if get_origin(tp) is Annotated:
        return _item(get_args(tp)[0])
    if get_origin(tp) in _UNIONS:
        return next(_item(a) for a in get_args(tp) if a is not type(None))
    if get_origin(tp) is list:
        return get_args(tp)[0]
    if get_origin(tp) is dict:
        return get_args(tp)[1]
    return None


def _lookup(raw: Any, loc: tuple) -> tuple[bool, Any]:
    for part in loc:
        if isinstance(raw, dict) and part in raw:
            raw = raw[part]
        elif isinstance(raw, list) and isinstance(part, int) and part < len(raw):
            raw = raw[part]
        else:
            return False, None
    return True, raw


def _validate(model: type[BaseModel], raw: Any, file: Path, prefix: tuple = ()) -> BaseModel:
    """``model`` from ``raw``; the first problem raises :class:`ManifestError` naming ``file`` and the dotted key
    (``prefix`` + the error's location) in the words of the key's :class:`Say`."""
    try:
        return model.model_validate(raw)
    except _ValidationError as exc:
        errs = exc.errors()
        extra = [e for e in errs if e["type"] == "extra_forbidden"]
        err = min(extra, key=lambda e: (len(e["loc"]), str(e["loc"][-1]))) if extra else errs[0]
        loc = tuple(err["loc"])
        tp, n = _walk(model, loc)
        where = _dotted(prefix + loc[:n])
        if err["type"] == "extra_forbidden":
            parent = _dotted(prefix + loc[:-1])
            keys = _keys(_model_of(_walk(model, loc[:-1])[0]) or model)
            raise _error(file, _dotted(prefix + loc), f"is unknown; valid keys{' of ' + parent if parent else ''}: "
                                                      f"{', '.join(keys)}") from None
        found, value = _lookup(raw, loc[:n])
        if err["type"] == "model_type":
            raise _error(file, where, f"must be an object (a table), got {value!r}") from None
        say = _say(tp) or Say("is not valid")
        if err["type"] == "missing" or not found or (value is None and say.null_missing) or (
                not say.bad and err["type"] != "value_error"):
            raise _error(file, where, say.missing) from None
        words = str(err["ctx"]["error"]) if err["type"] == "value_error" else say.bad
        raise _error(file, where, f"= {value!r}: {words}") from None


def _walk(model: type[BaseModel], loc: tuple) -> tuple[Any, int]:
    """The annotation at ``loc`` in ``model`` and how many parts of ``loc`` name it (list indices and dict keys
    included)."""
    tp: Any = model
    for n, part in enumerate(loc):
        m = _model_of(tp)
        if m is not None and isinstance(part, str) and part in m.model_fields:
            tp = _annotated(m.model_fields[part])
        elif _item(tp) is not None:
            tp = _item(tp)
        else:
            return tp, n
    return tp, len(loc)


def _folder_file(file: Path, root: Path, rel: str, key: str) -> Path:
    """``root / rel`` when ``rel`` is a relative path that stays inside the folder and names a file; else the
    error naming ``key`` (an absolute path or ``..`` out of the folder would make the folder's data id, and what
    travels with it, incomplete)."""
    inside = os.path.normpath(rel)
    if Path(rel).is_absolute() or inside == os.pardir or inside.startswith(os.pardir + os.sep):
        raise _error(file, key, f"= {rel!r}: must be a path inside the dataset folder {root} (relative, not leaving "
                                "it with '..')")
    path = root / rel
    if not path.is_file():
        raise _error(file, key, f"= {rel!r}: no such file {path}")
    return path


def select(clips: tuple[ClipSpec, ...] | list[ClipSpec], part: tuple[str, ...] | Rule) -> list[str]:
    """Names of the clips a split part takes, in manifest order (a name list in its own order)."""
    if isinstance(part, Rule):
        return [c.name for c in clips if part.matches(c)]
    return list(part)


def describe_part(part: tuple[str, ...] | Rule) -> str:
    return part.describe() if isinstance(part, Rule) else f"clips {', '.join(part)}"


def parse_manifest(raw: dict, file: Path, root: Path) -> Manifest:
    """Check ``raw`` (the content of ``file`` in the folder ``root``) and return the :class:`Manifest`.

    Every problem raises :class:`ManifestError` naming ``file`` and the key: unknown keys, wrong types, missing
    required keys (``simulated``, ``rate_hz``, ``robot.urdf``, ``clips``), files that are not in the folder,
    duplicated clip names, unknown roles, splits naming unknown clips or selecting none, a clip in both the train
    and test part of a split, a cut-off not below the Nyquist frequency, a filter order other than 2.
    """
    m: RawManifest = _validate(RawManifest, raw, file)  # type: ignore[assignment]
    name = m.name or root.resolve().name
    label = _label(m, name, file)
    rate = m.rate_hz
    rob = m.robot
    urdf = _folder_file(file, root, rob.urdf, "robot.urdf")
    resample = m.resample_hz
    if resample is not None and not resample < rate:
        raise _error(file, "resample_hz", f"= {resample:g} Hz: must be below 'rate_hz' = {rate:g} Hz (resampling "
                                          "lowers the rate; leave it out to keep the files' rate)")
    run_rate = rate if resample is None else resample
    cutoff = m.acceleration.cutoff_hz
    if cutoff is not None and cutoff >= run_rate / 2:
        raise _error(file, "acceleration.cutoff_hz", f"= {cutoff:g} Hz: must be below the Nyquist frequency "
                                                     f"{'resample_hz' if resample else 'rate_hz'} / 2 = "
                                                     f"{run_rate / 2:g} Hz")
    frac = m.validation.fraction
    if frac is None:
        frac = RawValidation.model_fields["fraction"].default
    if not frac < 1:
        raise _error(file, "validation.fraction", f"= {frac:g}: expected a fraction in (0, 1)")
    clips, names = _clips(m, file, root)
    splits = _splits(m, file, name, clips, names)
    return Manifest(file=file, root=root, name=name, label=label, description=str(m.description),
                    simulated=m.simulated, rate_hz=rate, urdf=urdf, robot_name=rob.name, drive_gains=rob.drive_gains,
                    lock_joints=rob.lock_joints, base_link=rob.base_link, tip_link=rob.tip_link,
                    remove_bodies=tuple(rob.remove_bodies), cutoff_hz=cutoff, order=int(m.acceleration.order),
                    val_by=m.validation.by, val_fraction=frac, repair=m.repair,
                    clips=tuple(clips), splits=splits, resample_hz=resample)


def _label(m: RawManifest, name: str, file: Path) -> str:
    """The data's label, prefixed with its origin (MEASURED / SIMULATED data); one naming the other origin is an
    error."""
    origin = "SIMULATED data" if m.simulated else "MEASURED data"
    label = m.label
    if label is None:
        return f"{origin} ({name})"
    other = "MEASURED data" if m.simulated else "SIMULATED data"
    if label.upper().startswith(other.upper()):
        raise _error(file, "label", f"= {label!r} contradicts 'simulated' = {str(m.simulated).lower()}")
    if not label.startswith(origin):
        label = f"{origin} ({label})"
    return label


def _clips(m: RawManifest, file: Path, root: Path) -> tuple[list[ClipSpec], dict[str, int]]:
    """The clips of the manifest and their names -> index: each file in the folder, one clip per file, unique
    names."""
    clips: list[ClipSpec] = []
    names: dict[str, int] = {}
    files: dict[Path, int] = {}  # resolved path -> clip index: a file is one clip (no leak under another name)
    for k, c in enumerate(m.clips):
        where = f"clips[{k}]."
        real = _folder_file(file, root, c.file, f"{where}file").resolve()
        if real in files:
            j = files[real]
            raise _error(file, f"{where}file", f"= {c.file!r} is the same file as clips[{j}].file = "
                                               f"{clips[j].file!r} (clip {clips[j].name!r}); a file is one clip (to "
                                               "use a clip in another part, name it in the split's list)")
        files[real] = k
        nm = c.name or Path(c.file).stem
        if nm in names:
            raise _error(file, f"{where}name", f"= {nm!r}: duplicated (clips[{names[nm]}] has it too); names are "
                                               "unique")
        names[nm] = k
        clips.append(ClipSpec(c.file, nm, c.role, c.speed_pct, c.load_kg))
    return clips, names


def _splits(m: RawManifest, file: Path, name: str, clips: list[ClipSpec],
            names: dict[str, int]) -> dict[str, SplitSpec]:
    """The splits of the manifest (default: one ``all`` split, the training clips -> the test clips): each part a
    list of clip names or a rule selecting at least one clip; no clip in both parts; folds no more than the
    training clips."""
    splits: dict[str, SplitSpec] = {}
    sp_raw = m.splits
    if sp_raw is None:
        sp_raw = {"all": RawSplit(title=f"{name}: all training clips -> all test clips", train={"role": "train"},
                                  test={"role": "test"})}
    for sname, s in sp_raw.items():
        where = f"splits.{sname}"
        parts: dict[str, tuple[str, ...] | Rule] = {}
        if s.folds is not None and "test" in s.model_fields_set:
            raise _error(file, f"{where}.test", "is given with 'folds': the folds rotate the test clips over the "
                                                "clips of 'train'; leave 'test' out")
        for part in ("train", "test"):
            if part == "test" and s.folds is not None:
                continue
            v = getattr(s, part)
            if part not in s.model_fields_set:
                raise _error(file, f"{where}.{part}", _PART_SAY.missing)
            if isinstance(v, list):
                if not v or not all(isinstance(x, str) for x in v):
                    raise _error(file, f"{where}.{part}", f"= {v!r}: {_PART_SAY.bad}")
                unknown = [x for x in v if x not in names]
                if unknown:
                    raise _error(file, f"{where}.{part}", f"names unknown clip(s) {unknown}; clips: {sorted(names)}")
                parts[part] = tuple(v)
            else:
                r: RawRule = _validate(RawRule, v, file, ("splits", sname, part))  # type: ignore[assignment]
                parts[part] = Rule(r.role or part, r.speed_pct, r.load_kg)
            if not select(clips, parts[part]):
                raise _error(file, f"{where}.{part}", f"selects no clip ({describe_part(parts[part])})")
        if s.folds is not None:
            pool = select(clips, parts["train"])
            if s.folds > len(pool):
                raise _error(file, f"{where}.folds", f"= {s.folds}: more folds than the {len(pool)} clips of 'train'")
        else:
            both = set(select(clips, parts["train"])) & set(select(clips, parts["test"]))
            if both:
                raise _error(file, where, f"has clip(s) {sorted(both)} in both train and test")
        splits[str(sname)] = SplitSpec(str(sname), s.title or str(sname), parts["train"], parts.get("test"),
                                       s.validation, s.folds, s.regime or "")
    return splits
