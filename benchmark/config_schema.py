"""The run configuration as typed models (pydantic): every key of a profile, its type, its default and what it
means, in one place. The defaults are the ``paper`` profile's; ``benchmark/profiles/*.json`` and user files override
parts of them (:func:`benchmark.config.load`), and ``benchmark/profiles/README.md`` is generated from these models::

    python -m benchmark.config_schema --readme > benchmark/profiles/README.md   # (--check: exit 1 when it is stale)

Value checks live here (types, ranges, names from the vocabularies of the modules that use them, e.g.
:data:`learners.training.LR_SCHEDULES`, and each predictor's options: :func:`check_predictor_options`), but the
executor's name: :mod:`benchmark.executors` runs the units, which read this module (as the dataset plugins do), so
this module imports nothing of it (no import cycle, ``tests/test_imports.py``). That name, checks across sections
(a predictor supports the task it is listed for, a sweep's task is one of the run's) and a dataset's own checks
stay in :func:`benchmark.config.validate`.

The configuration a run consumes stays the plain JSON dict the user wrote, merged over :func:`defaults` (the unit
cache key hashes it, so an integer stays an integer); the models check it (:func:`check`) and give code that reads
settings a typed, frozen view of it (:func:`view`: ``view(cfg, "twin").overrides.n_train``).
"""

import copy
import dataclasses
import functools
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, get_args, get_origin, get_type_hints

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    create_model,
)
from pydantic import ValidationError as _ValidationError

from benchmark.errors import ConfigError
from learners import training as _library

#: sections whose keys belong to another schema (twin fields, predictor options, other config keys): merged as
#: objects by :func:`benchmark.config.load`, checked by their owner
FREE_FORM = ("overrides", "predictor_options", "dataset_overrides")


# --- value types: constraint + the words an error message and the README use ----------------------------------------
@dataclass(frozen=True)
class Expect:
    """What a value must be, in words (error messages, the README). ``text`` may be computed on use (vocabularies
    are read from their modules only when a value is checked)."""

    text: str | Callable[[], str]

    def words(self) -> str:
        return self.text() if callable(self.text) else self.text


@dataclass(frozen=True)
class Vocab:
    """Names defined in another module, read on first use by ``load`` (a function of this module that imports them:
    a tuple, or a dict's keys), so importing this module imports none of them."""

    load: Callable[[], Any]

    def values(self) -> tuple[str, ...]:
        return tuple(self.load())

    def check(self, v: str) -> str:
        if v not in self.values():
            raise ValueError(f"unknown name {v!r}")
        return v


def _bounds(lo: float | None, hi: float | None, strict_lo: bool, word: str) -> str:
    if lo is not None and hi is not None and not strict_lo:
        return f"{word} in {lo}..{hi}"
    out = word + (f" {'>' if strict_lo else '>='} {lo}" if lo is not None else "")
    return out + (f" and <= {hi}" if hi is not None else "")


def Int(lo: int | None = None, hi: int | None = None, null: bool = False) -> Any:  # noqa: N802 (a type)
    """An integer (not a bool) in ``lo..hi``; ``null``: or null."""
    base = Annotated[StrictInt, Field(ge=lo, le=hi)]
    text = _bounds(lo, hi, False, "an integer") + (" or null" if null else "")
    return Annotated[base | None if null else base, Expect(text)]


def Num(lo: float | None = None, strict_lo: bool = False, hi: float | None = None) -> Any:  # noqa: N802
    """A number (integer or float, not a bool, not NaN) ``>= lo`` (``> lo`` with ``strict_lo``), ``<= hi``."""
    base = Annotated[StrictFloat, Field(gt=lo if strict_lo else None, ge=None if strict_lo else lo, le=hi),
                     AfterValidator(_not_nan)]
    return Annotated[base, Expect(_bounds(lo, hi, strict_lo, "a number"))]


def _not_nan(v: float) -> float:
    if v != v:
        raise ValueError("NaN")
    return v


Bool = Annotated[StrictBool, Expect("true or false")]
Str = Annotated[StrictStr, Expect("a string")]



# --- vocabularies: each read from the module that owns it, on first use -------------------------------------------
def _predictors() -> Any:
    from learners.registry import REGISTRY

    return REGISTRY


def _tasks() -> Any:
    from benchmark.data.windows import TASKS

    return TASKS


def _lr_schedules() -> Any:
    from learners.training import LR_SCHEDULES

    return LR_SCHEDULES


def _train_modes() -> Any:
    from learners.training import TRAIN_MODES

    return TRAIN_MODES


def _devices() -> Any:
    from learners.training import DEVICES

    return DEVICES


def _val_modes() -> Any:
    from benchmark.data.splits import VAL_MODES

    return VAL_MODES


def _ur10e_gains() -> Any:
    from benchmark.data.ur10e import GAIN_SETS

    return GAIN_SETS


def _ur10e_splits() -> Any:
    from benchmark.datasets.ur10e import SPLITS

    return SPLITS


def _criteria() -> Any:
    from identification.excitation import CRITERIA

    return CRITERIA


def _contact_kinds() -> Any:
    from benchmark.detection.contacts import KINDS

    return KINDS


def _methods() -> Any:
    from identification.identify import METHODS

    return METHODS


def _tails() -> Any:
    from benchmark.detection.detector import TAILS

    return TAILS


def _filters() -> Any:
    from benchmark.data.preprocess import FILTERS

    return FILTERS


def _frictions() -> Any:
    from identification.friction import FRICTION_ALIASES, FRICTION_MODELS

    return [*FRICTION_MODELS, *FRICTION_ALIASES]


def OneOf(load: Callable[[], Any]) -> Any:  # noqa: N802
    """A name of the vocabulary ``load()`` returns (read on use)."""
    voc = Vocab(load)
    return Annotated[StrictStr, voc, AfterValidator(voc.check), Expect(lambda: "one of " + ", ".join(voc.values()))]


def WindowLen() -> Any:  # noqa: N802
    """A window length in :data:`benchmark.data.windows.WINDOW_RANGE` (read on use)."""

    def rng() -> tuple[int, int]:
        from benchmark.data.windows import WINDOW_RANGE

        return tuple(WINDOW_RANGE)

    def check(v: int) -> int:
        lo, hi = rng()
        if not lo <= v <= hi:
            raise ValueError("out of range")
        return v

    return Annotated[StrictInt, AfterValidator(check), Expect(lambda: "an integer in {}..{}".format(*rng()))]


def List(item: Any, nonempty: bool = True, length: int | None = None, container: type = list) -> Any:  # noqa: N802
    """A JSON list of ``item`` (non-empty by default; ``length``: exactly that many), validated to a ``list`` (or a
    ``tuple``: ``container=tuple``)."""
    inner = _expect(item)

    def text() -> str:
        head = f"a JSON list of {length}" if length else ("a non-empty " if nonempty else "a ") + "JSON list"
        words = inner.words() if inner else ""
        return head + (f" of {words[len('one of '):]}" if words.startswith("one of ") else
                       f", each {words}" if words else "")

    lo = length or (1 if nonempty else 0)
    tp = tuple[item, ...] if container is tuple else list[item]
    return Annotated[tp, Field(min_length=lo, max_length=length), Expect(text)]


Object = Annotated[dict[str, Any], Expect("an object")]
Predictor = OneOf(_predictors)
Task = OneOf(_tasks)


def _expect(tp: Any) -> Expect | None:
    for m in get_args(tp)[1:] if get_origin(tp) is Annotated else ():
        if isinstance(m, Expect):
            return m
    return None


def _vocab(tp: Any) -> Vocab | None:
    if get_origin(tp) is Annotated:
        for m in get_args(tp)[1:]:
            if isinstance(m, Vocab):
                return m
        return _vocab(get_args(tp)[0])
    return None


class Section(BaseModel):
    """A config section: unknown keys are refused; leaves are strictly typed (no '3' for 3, no 1 for true); a
    validated instance (:func:`view`) is frozen."""

    model_config = ConfigDict(extra="forbid", validate_default=False, frozen=True)


def _f(default: Any, description: str) -> Any:
    return Field(default=default, description=description)


def _sec(cls: type[BaseModel], description: str) -> Any:
    return Field(default_factory=cls, description=description)


# --- the sections ---------------------------------------------------------------------------------------------------
class Ray(Section):
    """Ray, for `executor=ray`."""

    address: Annotated[StrictStr, Expect("a string: '' (a local Ray instance), 'auto' or host:port")] = _f(
        "", 'Ray cluster address (`""`: a local Ray instance started for the run; `"auto"`: the running cluster)')


class Preprocess(Section):
    """Preprocessing of every clip."""

    cutoff_hz: Num(0.0, strict_lo=True) = _f(
        2.0, "low-pass cut-off of the velocity before differencing [Hz] (the paper's 2 Hz); a dataset may set its own")


#: the ``training`` defaults that differ from the library's (:class:`learners.training.Training`), with the reason:
#: key -> (the benchmark's default, why). Every other ``training`` key that is a ``Training`` field takes the
#: library's default, read from the dataclass (:func:`_library_field`), so each default is written once; the README
#: row of a key listed here gives both values and the reason.
TRAINING_DEFAULTS_DIFFER: dict[str, tuple[Any, str]] = {
    "max_epochs": (150, "the paper profile's budget, within which every network unit of its run converged (one "
                        "needed 103 epochs)"),
    "epoch_windows": (16384, "a fixed draw per epoch, so an epoch's cost does not grow with the split"),
    "n_threads": (1, "units run side by side, one worker per CPU"),
    "progress": (False, "units train in parallel workers, whose bars would interleave"),
}


def _library_field(name: str, description: str) -> Any:
    """The field of ``training.<name>``, which is the :class:`learners.training.Training` field ``name`` (the same
    meaning): its default is the library's, or the benchmark's from :data:`TRAINING_DEFAULTS_DIFFER`, then named
    beside the library's with the reason."""
    library = {f.name: f.default for f in dataclasses.fields(_library.Training)}[name]
    if name not in TRAINING_DEFAULTS_DIFFER:
        return _f(library, description)
    value, why = TRAINING_DEFAULTS_DIFFER[name]
    return _f(value, f"{description}; here {json.dumps(value)} where the library's `Training` has "
                     f"{json.dumps(library)}: {why}")


class Training(Section):
    """Training of every learned unit (`learners/training.py`). The keys that are fields of its `Training` take the
    library's defaults, except where a row gives the benchmark's own and why."""

    max_epochs: Int(1) = _library_field("max_epochs", "epoch budget of a network; a unit that reaches it is *not "
                                                      "converged*")
    patience: Int(1) = _library_field("patience", "epochs without a relative improvement of `min_rel_improvement` "
                                                  "that stop training (converged)")
    min_rel_improvement: Num(0.0) = _library_field("min_rel_improvement",
                                                   "the convergence margin (`learners/convergence.py`)")
    lr: Num(0.0, strict_lo=True) = _library_field("lr", "Adam learning rate")
    batch_size: Int(1) = _library_field("batch_size", "batch size (the paper's)")
    max_train_windows: Int(1, null=True) = _library_field(
        "max_train_windows", "a fixed random subset of the training windows (null: all)")
    epoch_windows: Int(1, null=True) = _library_field("epoch_windows", "windows drawn afresh per epoch (null: all)")
    max_val_windows: Int(1, null=True) = _f(8192, "validation windows (evenly strided subset) used for early "
                                                  "stopping (null: all)")
    lr_schedule: OneOf(_lr_schedules) = _library_field(
        "lr_schedule", "`plateau` (halve on a plateau), `onecycle`, `none`")
    train_mode: OneOf(_train_modes) = _library_field(
        "train_mode", "`auto` (sequence mode where the network sees only its window: receptive field <= window, all "
                      "training windows used; else windowed), `window`, `sequence` (refused where it would not be "
                      "the same model); see `learners/sequence.py`")
    n_threads: Int(1, null=True) = _library_field(
        "n_threads", "BLAS, OpenMP and torch threads per unit and for the driver's stages (pinned with threadpoolctl "
                     "under every executor, whatever `OPENBLAS_NUM_THREADS` says; part of the unit key)")
    device: OneOf(_devices) = _library_field(
        "device", "`cpu`, `cuda` or `auto` (cuda when available); CPU results are deterministic")
    progress: Bool = _library_field("progress", "a per-epoch progress bar per unit")
    max_identification_samples: Int(100, null=True) = _f(
        40000, "samples the classical predictors identify on (a fixed random subset; null: all)")


#: the ``training`` keys that are :class:`learners.training.Training` fields (mapped onto it by
#: :func:`learners.training.split_options`), in the section's order
LIBRARY_TRAINING_KEYS = tuple(k for k in Training.model_fields if k in _library.Training.field_names())


class Twin(Section):
    """The simulated twin (`benchmark/data/twin.py`, dataset `twin`)."""

    seed: Int(0) = _f(0, "twin seed")
    noise_scale: Num(0.0) = _f(1.0, "current-noise scale of the run's base variant (the noise sweep adds others)")
    overrides: Object = _f({}, "`TwinConfig` fields of `benchmark/data/twin.py` (each checked against the field's "
                               "type: `twin.overrides` below)")


class SplitOptions(Section):
    """Clips per split and the early-stopping validation."""

    n_train: Int(2) = _f(15, "training clips per twin split")
    n_test: Int(1) = _f(15, "test clips per twin split")
    val_by: OneOf(_val_modes) = _f(
        "clip", "validation by whole clips (`clip`: leave-run-out, the default; for the UR10e and dataset folders "
                "too) or the last 20 % of each (`block`); captions say which")


class Ur10e(Section):
    """The UR10e recordings (dataset `ur10e`, README "Real data")."""

    root: Str = _f("", "UR10e folder (`\"\"`: `../shared/data/ur10e`)")
    gains: OneOf(_ur10e_gains) = _f("drvGains", "drive gains")
    decimate: Int(1) = _f(4, "keep every n-th sample")
    folds: Int(2, 18) = _f(3, "leave-runs-out folds of `excitation_iid` (of the 18 unloaded runs)")
    splits: List(OneOf(_ur10e_splits)) = _f(
        ["excitation_iid", "motion_transfer", "load_transfer"],
        "the regime splits to run: `excitation_iid`, `motion_transfer` (point-to-point and one-joint-at-a-time "
        "runs), `load_transfer`")


class WindowSweep(Section):
    """Fig. 5: the error against the window length."""

    enabled: Bool = _f(True, "run the sweep")
    split: Str = _f("low_speed_multi_load", "its split (a name of the dataset's; checked by the dataset)")
    task: Str = _f("forecast", "its task (one of the run's `tasks`, when enabled)")
    windows: List(WindowLen()) = _f([4, 8, 12, 16, 20, 24], "window lengths [samples]")
    predictors: List(Str, nonempty=False) = _f(["arx_inc", "cnn_tcn"], "predictor names (non-empty when enabled; "
                                                                       "each supports `task`)")
    seeds: List(Int(0), nonempty=False) = _f([0], "training seeds (non-empty when enabled)")


class NoiseSweep(Section):
    """The twin's current-noise sweep."""

    enabled: Bool = _f(True, "run the sweep")
    split: Str = _f("multi_speed_low_load", "its split (a name of the dataset's; checked by the dataset)")
    task: Str = _f("forecast", "its task (one of the run's `tasks`, when enabled)")
    scales: List(Num(0.0)) = _f([1, 3, 6], "noise scales (x the twin's noise)")
    predictors: List(Str, nonempty=False) = _f(
        ["persistence", "arx_inc", "classical_persistence", "mc_lstm", "cnn_tcn_inc"],
        "predictor names (non-empty when enabled; each supports `task`)")
    seeds: List(Int(0), nonempty=False) = _f([0], "training seeds (non-empty when enabled)")


def _size(v: float) -> float:
    if v >= 1 and v != int(v):
        raise ValueError(f"{v}: a size >= 1 is a count of training clips (an integer); a fraction is < 1")
    return v


Size = Annotated[StrictFloat | StrictInt, Field(gt=0), AfterValidator(_not_nan), AfterValidator(_size),
                 Expect("a count of training clips (an integer >= 1) or a fraction of the split's (a number in "
                        "(0, 1))")]


class SizeSweep(Section):
    """From how much data does learning win: every family against the number of training clips (nested subsets of
    whole clips / runs; the same validation clips and test samples at every size; `benchmark/size_sweep.py`)."""

    enabled: Bool = _f(True, "run the sweep")
    split: Annotated[StrictStr | list[StrictStr], Expect("a split name or a JSON list of split names")] = _f(
        "multi_speed_low_load", "its split, or a list of them (names of the dataset's; a rotation's base name runs "
                                "every fold, e.g. the UR10e's `excitation_iid`)")
    sizes: List(Size) = _f([1, 2, 4, 12, 36], "training clips per size, increasing: counts, or fractions (< 1) of "
                                              "the split's training clips; on the twin, counts beyond the split's "
                                              "own are new clips of the same set the twin generates")
    predictors: Annotated[dict[str, list[StrictStr]], Expect("an object task -> list of predictor names")] = _f(
        {"inverse_dynamics": ["arx", "rigid_body_lmi", "cubic_friction", "gp_residual", "cnn_tcn", "delan",
                              "delan_residual"],
         "forecast": ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "cnn_tcn_inc"],
         "forecast_planned": []},
        "predictor names per task (each name supports its task; an empty list or a task the run does not have: "
        "not swept)")
    seeds: List(Int(0)) = _f([0, 1], "training seeds (a crossover is claimed only with at least 2)")


class PaperPreprocessing(Section):
    """Rows with the paper's zero-phase (look-ahead) acceleration filter beside the causal default."""

    enabled: Bool = _f(True, "add the rows")
    tasks: List(Task, nonempty=False) = _f(["forecast"], "tasks that get them")
    predictors: List(Predictor, nonempty=False) = _f(
        ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "cnn_tcn_inc"],
        "predictors that get them")


class Excitation(Section):
    """Fourier excitation design (CasADi + IPOPT, `identification/excitation.py`)."""

    enabled: Bool = _f(True, "run the design stage")
    harmonics: Int(1, 20) = _f(5, "harmonics per joint")
    period_s: Num(0.0, strict_lo=True) = _f(10.0, "period of the trajectory [s]")
    n_grid: Int(10) = _f(200, "time grid of the optimisation [samples per period]")
    starts: Int(1) = _f(2, "multi-starts of the optimiser")
    seed: Int(0) = _f(0, "seed of the starts")
    criterion: OneOf(_criteria) = _f(
        "cond", "the criterion minimised (`cond`: condition number, `logdet`)")
    max_iter: Int(1) = _f(300, "IPOPT iterations per start")
    time_limit_s: Num(0.0, strict_lo=True) = _f(60.0, "wall-time limit per start [s]")
    n_random: Int(0) = _f(10, "random trajectories compared with the design")


class Identification(Section):
    """The identification stage."""

    enabled: Bool = _f(True, "run the stage")
    periods: Int(1) = _f(10, "periods of the excitation recorded")
    payload_kg: Num(0.0, strict_lo=True) = _f(2.0, "payload of the loaded run [kg]")


class Traces(Section):
    """Predicted-vs-measured traces."""

    split: Str = _f("low_speed_multi_load", "the split shown")
    samples: Int(1) = _f(480, "trace length [samples]")
    predictors: List(Predictor, nonempty=False) = _f(
        ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "mc_lstm", "cnn_tcn", "cnn_tcn_opt",
         "cnn_tcn_inc", "hybrid"], "predictors shown")


class Contacts(Section):
    """The injected twin contacts (`benchmark/detection/contacts.py`, its `ContactConfig` checks the durations)."""

    seed: Int(0) = _f(0, "seed of the placement")
    kinds: List(OneOf(_contact_kinds)) = _f(["impulse", "sustained"], "contact kinds")
    levels: List(Num(0.0, strict_lo=True)) = _f([0.05, 0.1, 0.2, 0.4], "contact torque levels [fraction of each "
                                                                          "joint's max torque]")
    impulse_s: Num(0.0, strict_lo=True) = _f(0.08, "length of an impulse [s] (at least one sample)")
    sustained_s: List(Num(0.0, strict_lo=True), length=2) = _f([1.0, 3.0], "uniform range of a push's duration [s]")
    ramp_s: Num(0.0) = _f(0.2, "linear ramp up and down of a push [s]")
    gap_s: List(Num(0.0, strict_lo=True), length=2) = _f([2.0, 5.0], "uniform range of the contact-free gap before "
                                                                       "a contact [s]")
    search_s: Num(0.0) = _f(5.0, "how far after the gap the wanted onset phase is looked for [s]")
    repeats: Int(1) = _f(1, "occurrences (at least) of every joint x kind x level combination")
    fill: Bool = _f(True, "go on placing contacts to the end of the clips")
    max_replicas: Int(1) = _f(8, "copies of the clips at most")


class Observer(Section):
    """The generalised-momentum observer, the classical reference detector."""

    enabled: Bool = _f(True, "score it")
    gain_hz: Num(0.0, strict_lo=True) = _f(5.0, "observer gain [Hz]")
    method: OneOf(_methods) = _f("lmi", "identification method of its model")
    friction: OneOf(_frictions) = _f(
        "viscous_coulomb", "friction model of its model")
    rotor_inertia: Bool = _f(True, "identify the reflected rotor inertia")


class Ur10ePushes(Section):
    """The labelled UR10e push episodes (MEASURED)."""

    enabled: Bool = _f(True, "score them")
    pre_s: Num(0.0) = _f(0.5, "time before a push in its trace [s]")
    post_s: Num(0.0) = _f(1.0, "time after a push in its trace [s]")


class Detection(Section):
    """The collision-detection stage (`benchmark/stages/detection.py`): each main unit (first seed) is also scored as
    a contact detector."""

    enabled: Bool = _f(True, "run the stage")
    false_alarms_per_h: Num(0.0, strict_lo=True) = _f(
        1.0, "the false-alarm rate the per-joint thresholds are set for, on contact-free validation clips [1/h of "
             "recording]")
    smoothing_samples: Int(1) = _f(1, "causal moving average of the residual before thresholding [samples]")
    merge_s: Num(0.0) = _f(1.0, "alarms closer than this are one event [s]")
    grace_s: Num(0.0) = _f(0.25, "a contact counts as detected until this long after its end [s]")
    guard_s: Num(0.0) = _f(1.0, "samples after a contact left out of the false-alarm count [s]")
    min_events: Int(1) = _f(5, "thresholds are read off the data when it holds this many events, else extrapolated "
                               "with `tail`")
    tail: OneOf(_tails) = _f("exponential", "the tail model of the extrapolation")
    roc_factors: Annotated[tuple[Num(0.0, strict_lo=True), Num(0.0, strict_lo=True), Int(2)],
                           Expect("a JSON list [lo, hi, n]: numbers > 0 and an integer >= 2")] = _f(
        [0.1, 10.0, 25], "ROC sweep: thresholds x geomspace(lo, hi, n)")
    trace_pre_s: Num(0.0) = _f(1.0, "time before a contact in its trace [s]")
    trace_post_s: Num(0.0) = _f(1.0, "time after a contact in its trace [s]")
    reference_dataset: Str = _f(
        "ur10e", "the dataset whose real contact recordings the momentum observer alone is scored on when the run's "
                 "dataset has none (a dataset name; `\"\"`: none)")
    contacts: Contacts = _sec(Contacts, Contacts.__doc__)
    observer: Observer = _sec(Observer, Observer.__doc__)
    ur10e_pushes: Ur10ePushes = _sec(Ur10ePushes, Ur10ePushes.__doc__)


_PAPER_PREDICTORS = {
    "forecast": ["persistence", "arx", "arx_inc", "rigid_body_ols", "rigid_body_lmi", "cubic_friction",
                 "classical_persistence", "mc_lstm", "tcn", "cnn_tcn", "cnn_tcn_opt", "cnn_tcn_inc", "hybrid"],
    "forecast_planned": ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "cnn_tcn_inc"],
    "inverse_dynamics": ["arx", "rigid_body_ols", "rigid_body_lmi", "cubic_friction", "gp_residual", "rff_residual",
                         "cnn_tcn", "hybrid"],
}
#: the paper profile's settings for the UR10e: its predictors (semi-parametric ones included), no window sweep and
#: no zero-phase rows, so its four trainings fit the budget
_UR10E_OVERRIDES = {
    "predictors": {
        "forecast": ["persistence", "arx", "arx_inc", "rigid_body_lmi", "cubic_friction", "classical_persistence",
                     "gp_residual", "rff_residual", "mc_lstm", "cnn_tcn_inc"],
        "forecast_planned": ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "cnn_tcn_inc"],
        "inverse_dynamics": ["arx", "rigid_body_ols", "rigid_body_lmi", "cubic_friction", "gp_residual",
                             "rff_residual", "gp", "cnn_tcn", "hybrid"],
    },
    "window_sweep": {"enabled": False},
    "size_sweep": {"split": "excitation_iid", "sizes": [1, 2, 3, 6, 10]},
    "paper_preprocessing": {"enabled": False},
    "traces": {"predictors": ["persistence", "arx_inc", "rigid_body_lmi", "classical_persistence", "mc_lstm",
                              "cnn_tcn", "cnn_tcn_inc", "hybrid"]},
}


class Settings(Section):
    """A run's configuration (the keys of a profile)."""

    profile: Str = _f("paper", "name written into the results")
    dataset: Annotated[StrictStr, Expect("a dataset plugin name (`twin`, `ur10e`) or a dataset folder")] = _f(
        "twin", "a dataset plugin (`twin`, `ur10e`) or a dataset folder (see docs/datasets.md)")
    executor: Annotated[StrictStr, Expect("an executor name (`benchmark.executors.EXECUTORS`)")] = _f(
        "local", "`serial` (one process), `local` (a process pool, one worker per CPU, 1 torch thread each) or `ray`")
    ray: Ray = _sec(Ray, Ray.__doc__)
    seeds: List(Int(0)) = _f([0, 1, 2], "training seeds of every learned unit (spread over seeds is reported)")
    window: WindowLen() = _f(16, "window length of the main tables [samples]")
    tasks: List(Task) = _f(["forecast", "forecast_planned", "inverse_dynamics"],
                           "tasks; information sets in `learners/windows.py`")
    splits: List(Str) = _f(["low_speed_multi_load", "multi_speed_low_load", "multi_speed_high_load"],
                           "twin splits (`benchmark/data/splits.py`); other datasets define their own (setting it for "
                           "them: all of their split names)")
    accel_filter: Annotated[dict[str, OneOf(_filters)],
                            Expect("an object task -> filter (causal, zero_phase)")] = _f(
        {"forecast": "causal", "forecast_planned": "causal", "inverse_dynamics": "zero_phase"},
        "acceleration filter per task (`causal` or `zero_phase`)")
    preprocess: Preprocess = _sec(Preprocess, Preprocess.__doc__)
    predictors: Annotated[dict[str, list[StrictStr]], Expect("an object task -> list of predictor names")] = _f(
        _PAPER_PREDICTORS, "predictor names per task (`python -c \"import learners.registry as r; "
                           "print(r.describe())\"`); each supports its task; forecast tasks must hold `persistence`")
    training: Training = _sec(Training, Training.__doc__)
    predictor_options: Annotated[dict[str, dict[str, Any]], Expect("an object predictor -> {option: value}")] = _f(
        {}, "constructor options of one predictor (checked against its parameters), e.g. "
            "`{\"cnn_tcn\": {\"linear_skip\": false}}`")
    twin: Twin = _sec(Twin, Twin.__doc__)
    split_options: SplitOptions = _sec(SplitOptions, SplitOptions.__doc__)
    ur10e: Ur10e = _sec(Ur10e, Ur10e.__doc__)
    window_sweep: WindowSweep = _sec(WindowSweep, WindowSweep.__doc__)
    noise_sweep: NoiseSweep = _sec(NoiseSweep, NoiseSweep.__doc__)
    size_sweep: SizeSweep = _sec(SizeSweep, SizeSweep.__doc__)
    paper_preprocessing: PaperPreprocessing = _sec(PaperPreprocessing, PaperPreprocessing.__doc__)
    excitation: Excitation = _sec(Excitation, Excitation.__doc__)
    identification: Identification = _sec(Identification, Identification.__doc__)
    traces: Traces = _sec(Traces, Traces.__doc__)
    dataset_overrides: Annotated[dict[str, dict[str, Any]], Expect("an object dataset -> {config key: value}")] = _f(
        {"ur10e": _UR10E_OVERRIDES},
        "any config keys, applied when that dataset runs, above the profile and below `--config` and `--set`; the "
        "default's UR10e entry picks its predictors (semi-parametric ones included) and turns off the window sweep "
        "and the zero-phase rows, so its four trainings fit the budget")
    detection: Detection = _sec(Detection, Detection.__doc__)


# --- the twin's own fields (twin.overrides) -----------------------------------------------------------------------
#: ``twin.overrides`` may not set these: they are ``twin.seed`` and ``twin.noise_scale`` (the run's base variant)
TWIN_OWN = ("seed", "noise_scale")


#: a number of a twin field: an integer stays an integer (the twin's cache key hashes the values as written, and
#: :class:`~benchmark.data.twin.TwinConfig` has always been given them so)
_TwinNum = Annotated[StrictInt | StrictFloat, AfterValidator(_not_nan), Expect("a number")]


def _twin_type(tp: Any, name: str) -> Any:
    """The value type of ``TwinConfig`` field ``name`` from its type: ``int``, ``float`` (an integer accepted and
    kept), ``bool``, ``str``, and tuples of one of them (``tuple[float, ...]``: a non-empty JSON list;
    ``tuple[int, int]``: a JSON list of 2), validated to a tuple. Another type raises ``TypeError``: a new kind of
    twin field says here what JSON it takes, rather than going unchecked."""
    scalar = {int: Int(), float: _TwinNum, bool: Bool, str: Str}
    if tp in scalar:
        return scalar[tp]
    args = get_args(tp)
    if get_origin(tp) is tuple and args:
        if len(args) == 2 and args[1] is Ellipsis and args[0] in scalar:
            return List(scalar[args[0]], container=tuple)
        if args[0] in scalar and all(a is args[0] for a in args):
            return List(scalar[args[0]], length=len(args), container=tuple)
    raise TypeError(f"TwinConfig.{name}: type {tp!r} has no JSON form in twin.overrides (benchmark/config_schema.py "
                    "_twin_type)")


@functools.lru_cache(maxsize=1)
def twin_overrides_model() -> type[BaseModel]:
    """A model of ``twin.overrides``: every field of :class:`benchmark.data.twin.TwinConfig` but :data:`TWIN_OWN`,
    optional, typed from the field's type (``typing.get_type_hints``), described by its ``metadata["doc"]`` (built
    on first use: the twin module is not imported before)."""
    from dataclasses import fields

    from benchmark.data.twin import TwinConfig

    hints = get_type_hints(TwinConfig)
    spec: dict[str, Any] = {
        f.name: (_twin_type(hints[f.name], f.name), Field(default=None, description=f.metadata.get("doc", "")))
        for f in fields(TwinConfig) if f.name not in TWIN_OWN}
    return create_model("TwinOverrides", __base__=Section, __doc__=TwinConfig.__doc__, **spec)


@functools.lru_cache(maxsize=1)
def _typed_models() -> dict[str | None, type[BaseModel]]:
    """The models :func:`view` validates with: the ``twin`` section (and the whole configuration) with
    ``twin.overrides`` typed by :func:`twin_overrides_model`, every other section as declared above."""
    twin = create_model("TwinSettings", __base__=Twin, __doc__=Twin.__doc__,
                        overrides=(twin_overrides_model(), Field(default_factory=twin_overrides_model(),
                                                                 description=Twin.model_fields["overrides"].description)))
    whole = create_model("TypedSettings", __base__=Settings, __doc__=Settings.__doc__,
                         twin=(twin, Field(default_factory=twin, description=Twin.__doc__)))
    return {None: whole, "twin": twin}


def view(cfg: dict, section: str | None = None) -> BaseModel:
    """The configuration ``cfg`` (or its ``section``, e.g. ``"twin"``) as a validated, frozen model for code that
    reads settings: attributes instead of string paths and ``.get`` fallbacks, each value of its declared type
    (numbers as floats; ``twin.overrides`` a model of the ``TwinConfig`` fields, tuples where those are tuples, only
    the keys the user set in ``model_fields_set``). Reading only: the configuration a run hashes stays the plain
    dict. A value the models refuse raises :class:`ConfigError` as :func:`check` does."""
    models = _typed_models()
    model = models[section] if section in models else (
        Settings if section is None else _section(Settings.model_fields[section].annotation))
    data = cfg if section is None else cfg[section]
    try:
        return model.model_validate(data)
    except _ValidationError:
        check(data, model, prefix="" if section is None else section + ".")
        raise


# --- defaults and checks --------------------------------------------------------------------------------------------
def _section(annotation: Any) -> type[BaseModel] | None:
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None


def defaults(model: type[BaseModel] = Settings) -> dict:
    """The default configuration as a plain JSON dict (the values exactly as written above, a fresh copy)."""
    out: dict[str, Any] = {}
    for name, info in model.model_fields.items():
        sub = _section(info.annotation)
        out[name] = defaults(sub) if sub is not None else copy.deepcopy(info.default)
    return out


def _field_type(model: type[BaseModel], loc: tuple) -> tuple[str, Any]:
    """The dotted key of an error location and the type annotated there (list indices name their list)."""
    keys: list[str] = []
    tp: Any = model
    for part in loc:
        sub = _section(tp)
        if sub is not None and isinstance(part, str) and part in sub.model_fields:
            info = sub.model_fields[part]
            keys.append(part)
            tp = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
            continue
        base = get_args(tp)[0] if get_origin(tp) is Annotated else tp
        origin = get_origin(base)
        if origin is dict and isinstance(part, str):
            keys.append(part)
            tp = get_args(base)[1]
        elif origin in (list, tuple) and isinstance(part, int):
            continue  # an entry: the message names the list (its words cover the entries)
        else:
            break
    return ".".join(keys), tp


def _words(tp: Any) -> str:
    ex = _expect(tp)
    if ex is None and get_origin(tp) is Annotated:
        return _words(get_args(tp)[0])
    if ex is None and _section(tp) is not None:
        return "an object with keys " + ", ".join(tp.model_fields)
    return ex.words() if ex is not None else "a value of type " + getattr(tp, "__name__", str(tp))


def _value_at(cfg: Any, key: str) -> Any:
    for part in key.split(".") if key else []:
        if not isinstance(cfg, dict) or part not in cfg:
            return None
        cfg = cfg[part]
    return cfg


def check(cfg: dict, model: type[BaseModel] = Settings, prefix: str = "") -> None:
    """Check every value of ``cfg`` against ``model``; the first problem raises :class:`ConfigError` naming the
    dotted key, the value and what is expected (``config key 'training.lr' = 'fast': expected a number > 0.0``)."""
    try:
        model.model_validate(cfg)
        if model is Settings and isinstance(cfg.get("twin"), dict):
            check(cfg["twin"]["overrides"], twin_overrides_model(), prefix="twin.overrides.")
    except _ValidationError as exc:
        err = exc.errors()[0]
        key, tp = _field_type(model, tuple(err["loc"]))
        if err["type"] == "extra_forbidden":
            parent = _section(_field_type(model, tuple(err["loc"][:-1]))[1])
            valid = ", ".join(sorted(parent.model_fields)) if parent is not None else "(see benchmark/config_schema.py)"
            raise ConfigError(f"unknown config key {prefix + '.'.join(map(str, err['loc']))!r}; valid keys here: "
                              f"{valid}") from None
        raise ConfigError(f"config key {prefix + key!r} = {_value_at(cfg, key)!r}: expected {_words(tp)}") from None


#: predictor parameters each unit sets itself (:func:`benchmark.stages.units.run_unit`), so never
#: ``predictor_options``: ``training`` is given as its fields (the ``training`` section, or flat options)
RUN_SET_OPTIONS = ("robot", "progress", "seed", "training")


def check_predictor_options(name: str, options: dict) -> None:
    """The one check of ``predictor_options.<name>``: ``name`` is a registered predictor and every option is one of
    its parameters or :class:`learners.training.Training` fields (:func:`learners.registry.option_names`), but
    :data:`RUN_SET_OPTIONS`. Run by :func:`benchmark.config.validate` on the section and by
    :func:`benchmark.stages.units.predictor_options` on each unit's."""
    from learners.registry import REGISTRY, option_names

    if name not in REGISTRY:
        raise ConfigError(f"config key 'predictor_options.{name}': unknown predictor; valid: {', '.join(REGISTRY)}")
    valid = set(option_names(name)) - set(RUN_SET_OPTIONS)
    bad = sorted(set(options) - valid)
    if bad:
        raise ConfigError(f"config key 'predictor_options.{name}': unknown option(s) {bad}; valid: {sorted(valid)}")


# --- the README -----------------------------------------------------------------------------------------------------
README_HEAD = """# Configuration keys

<!-- generated by `python -m benchmark.config_schema --readme` from benchmark/config_schema.py; do not edit -->

Every key below has its default in `benchmark/config_schema.py` (the `paper` profile's values); `quick.json`,
`extended.json` and user files (`--config my.json`) override parts of them; `--set key.sub=VALUE` overrides one key
(VALUE is JSON; a bare word such as `ur10e` is a string; anything else that is not valid JSON is an error). Unknown
keys, wrong types, out-of-range values, unknown predictor, task, split or dataset names and typos under
`predictor_options` are rejected before any stage runs (exit 2, naming the key, the value and what is allowed).
"""


def _md(v: Any) -> str:
    return "`" + json.dumps(v) + "`"


def _rows(model: type[BaseModel], prefix: str = "") -> list[str]:
    rows: list[str] = []
    subs: list[tuple[str, type[BaseModel]]] = []
    for name, info in model.model_fields.items():
        sub = _section(info.annotation)
        if sub is not None:
            subs.append((prefix + name, sub))
            continue
        tp = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
        words = _words(tp).replace("|", "\\|")
        rows.append(f"| `{prefix}{name}` | {words} | {_md(info.default)} | {info.description} |")
    for name, sub in subs:
        doc = " ".join((sub.__doc__ or "").split())
        rows += ["", f"## `{name}`", "", doc, "", "| key | type | default | meaning |", "|---|---|---|---|"]
        rows += _rows(sub, name + ".")
    return rows


def _twin_rows() -> list[str]:
    """The ``twin.overrides`` keys: the ``TwinConfig`` fields (:func:`twin_overrides_model`) and their defaults."""
    from dataclasses import MISSING, fields

    from benchmark.data.twin import TwinConfig

    model = twin_overrides_model()
    rows = ["", "## `twin.overrides`", "",
            "The fields of `TwinConfig` (`benchmark/data/twin.py`: the model is built from the dataclass's fields "
            "and types) but " + ", ".join(f"`{k}`" for k in TWIN_OWN) + " (`twin.*` above); the meaning is each "
            "field's `doc` there.", "", "| key | type | default | meaning |", "|---|---|---|---|"]
    for f in fields(TwinConfig):
        if f.name not in model.model_fields:
            continue
        info = model.model_fields[f.name]
        d = f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
        words = _words(Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation)
        rows.append(f"| `twin.overrides.{f.name}` | {words} | {_md(list(d) if isinstance(d, tuple) else d)} | "
                    f"{info.description.replace('|', chr(92) + '|')} |")
    return rows


def _profile_rows() -> list[str]:
    """The keys each profile file of ``benchmark/profiles/`` sets (over the defaults)."""
    from pathlib import Path

    def leaves(d: dict, prefix: str = "") -> list[str]:
        out: list[str] = []
        for k, v in d.items():
            sub = isinstance(v, dict) and v and k not in FREE_FORM
            out += leaves(v, f"{prefix}{k}.") if sub else [f"`{prefix}{k}`"]
        return out

    rows = ["", "## profiles", "", "What each file of `benchmark/profiles/` sets over the defaults above.", "",
            "| profile | keys it sets |", "|---|---|"]
    for path in sorted(Path(__file__).resolve().parent.joinpath("profiles").glob("*.json")):
        rows.append(f"| `{path.stem}` | {', '.join(leaves(json.loads(path.read_text())))} |")
    return rows


def readme() -> str:
    """The text of ``benchmark/profiles/README.md``: every key with its type, default and meaning."""
    top = ["", "## top level", "", "| key | type | default | meaning |", "|---|---|---|---|"]
    return README_HEAD + "\n".join(_profile_rows() + top + _rows(Settings) + _twin_rows()) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``--readme``: print the README; ``--check PATH``: exit 1 when PATH differs from it."""
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m benchmark.config_schema", description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--readme", action="store_true", help="print benchmark/profiles/README.md")
    g.add_argument("--check", metavar="PATH", help="exit 1 when PATH is not the generated README")
    args = ap.parse_args(argv)
    if args.readme:
        sys.stdout.write(readme())
        return 0
    if Path(args.check).read_text() != readme():
        print(f"{args.check} is stale: python -m benchmark.config_schema --readme > {args.check}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
