"""The one convergence criterion of the benchmark, and what counts as failed training.

**Converged** means early stopping fired: the validation loss did not improve by at least ``min_rel_improvement``
(relative to the best so far) for ``patience`` consecutive epochs, before the epoch budget ``max_epochs`` ran out.
A unit that reaches its budget first is **not converged**: every table, figure and written comparison flags it and
makes no ranking claim about it. The best epoch's weights are restored either way.

**Failed** training is never a result:

* ``non_finite``: a training or validation loss became NaN or infinite;
* ``zero_epochs``: no epoch ran (``max_epochs < 1``);
* ``no_improvement``: the best validation loss is not below that of the *untrained* network (freshly initialised,
  before the ARX initialisation of its skip path where it has one): the fit learnt nothing (a learning rate of 0 on
  a bare network, shuffled targets, a broken optimiser);
* ``diverged``: the last epoch's validation loss is above ``DIVERGE_FACTOR`` times the starting one (a learning rate
  far too large): the restored best weights would hide a training that went wrong.

A network whose best epoch is 0 (no epoch improved on its ARX-initialised start) is reported as such
(``no_gain_over_start``): its network branch added nothing to the linear model it starts from.

Defaults: ``patience = 5`` epochs, ``min_rel_improvement = 1e-3`` (0.1 %): below that, a further epoch changes the
sum of MAE by far less than the spread over seeds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

DEFAULT_PATIENCE = 5
DEFAULT_MIN_REL_IMPROVEMENT = 1e-3
DIVERGE_FACTOR = 10.0
STOP_REASONS = ("early_stop", "budget", "non_finite", "zero_epochs", "no_improvement", "diverged")
FAILED_REASONS = ("non_finite", "zero_epochs", "no_improvement", "diverged")


class TrainingFailed(RuntimeError):
    """Training produced no usable model; ``report`` holds the learning curve and the reason."""

    def __init__(self, reason: str, report: TrainingReport) -> None:
        super().__init__(f"training failed: {reason}")
        self.reason = reason
        self.report = report


@dataclass
class EarlyStopping:
    """Tracks the best validation loss; ``update`` returns True when it improved by the relative margin."""

    patience: int = DEFAULT_PATIENCE
    min_rel_improvement: float = DEFAULT_MIN_REL_IMPROVEMENT
    best: float = math.inf
    bad_epochs: int = 0

    def update(self, val_loss: float) -> bool:
        if val_loss < self.best * (1.0 - self.min_rel_improvement) or (self.best == math.inf and
                                                                         math.isfinite(val_loss)):
            self.best, self.bad_epochs = val_loss, 0
            return True
        self.bad_epochs += 1
        return False

    @property
    def should_stop(self) -> bool:
        return self.bad_epochs >= self.patience


@dataclass
class TrainingReport:
    """A network unit's learning curve and how its training ended (stored in every network unit record)."""

    history: list[dict] = field(default_factory=list)
    untrained_val_loss: float = math.nan
    initial_val_loss: float = math.nan
    best_epoch: int = 0
    best_val_loss: float = math.nan
    stop_reason: str = "budget"
    max_epochs: int = 0

    @property
    def converged(self) -> bool:
        return self.stop_reason == "early_stop"

    @property
    def failed(self) -> bool:
        return self.stop_reason in FAILED_REASONS

    @property
    def status(self) -> str:
        return "failed" if self.failed else ("ok" if self.converged else "not_converged")

    def finish(self) -> TrainingReport:
        """Decide failure once the loop ended (``no_improvement`` / ``zero_epochs``)."""
        if not self.history and self.stop_reason != "non_finite":
            self.stop_reason = "zero_epochs"
        elif self.stop_reason in ("early_stop", "budget"):
            untrained = self.initial_val_loss if math.isnan(self.untrained_val_loss) else self.untrained_val_loss
            if self.history[-1]["val_loss"] > DIVERGE_FACTOR * self.initial_val_loss:
                self.stop_reason = "diverged"
            elif not self.best_val_loss < untrained:
                self.stop_reason = "no_improvement"
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(converged=self.converged, status=self.status, no_gain_over_start=self.best_epoch == 0,
                 samples_seen=self.history[-1]["samples_seen"] if self.history else 0)
        return d
