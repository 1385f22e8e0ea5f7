"""Training settings of the network predictors as one typed, immutable value: :class:`Training`.

A network predictor takes ``training: Training`` as one hyperparameter (beside its architecture and ``seed``),
instead of a dozen keyword arguments passed down a chain of constructors. The object is frozen (a hyperparameter
never changes behind the predictor's back), compares by value, is checked when built (a wrong type or choice
raises ``ValueError`` naming the field) and is stored in predictor files field by field (:mod:`learners.base`).

One place maps flat option names onto it: :func:`split_options` -- used by :func:`learners.registry.make`
(``make("cnn_tcn", max_epochs=5)`` is ``make("cnn_tcn", training=Training(max_epochs=5))``), and through it by the
benchmark's ``training`` / ``predictor_options`` profile keys.

Thread and seed scope: :func:`fit_scope` is the context every network ``fit`` runs in: BLAS (threadpoolctl) and
torch intra-op threads limited to ``n_threads`` and torch's global random state seeded with the predictor's seed,
all restored when ``fit`` returns, so fitting one predictor changes neither the thread count nor the random stream
of the caller.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from learners.convergence import DEFAULT_MIN_REL_IMPROVEMENT, DEFAULT_PATIENCE
from learners.threads import available_cpus, pinned  # noqa: F401 (available_cpus re-exported; defined there)

LR_SCHEDULES = ("plateau", "onecycle", "none")
DEVICES = ("cpu", "cuda", "auto")
TRAIN_MODES = ("auto", "window", "sequence")


@dataclass(frozen=True)
class Training:
    """How a network is trained (not what it is). Units: ``lr`` per Adam step, budgets in epochs / windows.

    * ``max_epochs``: epoch budget; ``patience`` and ``min_rel_improvement``: the convergence criterion of
      :mod:`learners.convergence` (early stopping on the validation loss).
    * ``lr`` (Adam), ``batch_size`` (windows, or targets in sequence mode, per step), ``weight_decay`` (Adam's),
      ``lr_schedule``: ``"plateau"`` (halve after ``max(1, patience // 3)`` epochs without gain, floor lr/64),
      ``"onecycle"`` or ``"none"``.
    * ``max_train_windows``: a fixed random subset of the training windows (None: all); ``epoch_windows``: windows
      drawn afresh each epoch (None: all); ``val_fraction``: the last block of the training windows that validates
      when no validation windows are given.
    * ``train_mode``: ``"auto"`` (sequence mode where it is the same model, :mod:`learners.sequence`), ``"window"``
      or ``"sequence"``; ``device``: ``"cpu"`` (deterministic), ``"cuda"`` or ``"auto"``.
    * ``n_threads``: BLAS and torch threads during ``fit`` (None: the CPUs this process may use); ``progress``: a
      tqdm bar on stderr.

    These defaults are the only ones written: the benchmark's ``training`` section reads them from here, and lists
    the few it sets otherwise with the reason (``TRAINING_DEFAULTS_DIFFER`` in ``benchmark/config_schema.py``).
    """

    max_epochs: int = 100
    patience: int = DEFAULT_PATIENCE
    min_rel_improvement: float = DEFAULT_MIN_REL_IMPROVEMENT
    lr: float = 1e-3
    batch_size: int = 512
    max_train_windows: int | None = None
    epoch_windows: int | None = None
    lr_schedule: str = "plateau"
    train_mode: str = "auto"
    weight_decay: float = 0.0
    val_fraction: float = 0.2
    n_threads: int | None = None
    device: str = "cpu"
    progress: bool = True

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> ValueError:
            return ValueError(f"Training.{name} = {getattr(self, name)!r}: expected {expected}")

        for name in ("max_epochs", "patience", "batch_size"):
            v = getattr(self, name)
            if not _is_int(v) or v < (0 if name == "max_epochs" else 1):
                raise bad(name, "an integer >= " + ("0" if name == "max_epochs" else "1"))
        for name in ("max_train_windows", "epoch_windows", "n_threads"):
            v = getattr(self, name)
            if v is not None and (not _is_int(v) or v < 1):
                raise bad(name, "an integer >= 1 or None")
        for name in ("lr", "min_rel_improvement", "weight_decay"):
            v = getattr(self, name)
            if not _is_number(v) or v < 0:
                raise bad(name, "a number >= 0")
        if not _is_number(self.val_fraction) or not 0 <= self.val_fraction < 1:
            raise bad("val_fraction", "a number in [0, 1)")
        for name, choices in (("lr_schedule", LR_SCHEDULES), ("train_mode", TRAIN_MODES), ("device", DEVICES)):
            if getattr(self, name) not in choices:
                raise bad(name, f"one of {choices}")
        if not isinstance(self.progress, bool):
            raise bad("progress", "True or False")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> Training:
        """A copy with ``changes``; an unknown name raises ``ValueError`` listing the fields."""
        bad = sorted(set(changes) - set(self.field_names()))
        if bad:
            raise ValueError(f"Training has no field(s) {bad}; fields: {', '.join(self.field_names())}")
        return dataclasses.replace(self, **changes)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def split_options(options: Mapping[str, Any], base: Training | Mapping[str, Any] | None = None
                  ) -> tuple[dict[str, Any], Training]:
    """Flat options -> (the other options, the :class:`Training` they describe).

    Names of :class:`Training` fields are taken out of ``options`` and applied on top of ``options["training"]``
    (a :class:`Training` or a mapping of fields) if given, else on top of ``base`` (the predictor's default), else
    :class:`Training` defaults. The one mapping from flat settings (profiles, ``make`` keyword arguments) to the
    typed object."""
    rest = dict(options)
    start = rest.pop("training", base)
    if start is None:
        start = Training()
    elif isinstance(start, Mapping):
        start = Training().replace(**start)
    elif not isinstance(start, Training):
        raise ValueError(f"training must be a learners.training.Training or a mapping of its fields, got "
                         f"{type(start).__name__}")
    flat = {k: rest.pop(k) for k in list(rest) if k in Training.field_names()}
    return rest, (start.replace(**flat) if flat else start)


@contextlib.contextmanager
def fit_scope(n_threads: int | None, seed: int, device: str = "cpu") -> Iterator[int]:
    """Threads and random state scoped to one ``fit``: BLAS (threadpoolctl) and torch intra-op threads set to
    ``n_threads`` (None: :func:`available_cpus`) by :func:`learners.threads.pinned`, torch's global generator (and
    the device's, on CUDA) forked and seeded with ``seed``; everything is restored on exit. Yields the thread count.

    Inside, the random stream is the one ``torch.manual_seed(seed)`` starts (weight initialisation, then dropout),
    the same as a process-wide seed gives, so results do not depend on the scoping."""
    import torch

    devices = [torch.cuda.current_device()] if device == "cuda" else []
    with pinned(n_threads, pools="blas") as n, torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        yield n
