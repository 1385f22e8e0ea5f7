"""The dataset protocol: what a dataset knows, and nothing of what the stages do with it (benchopt's contract).

A dataset plugin (one module in :mod:`benchmark.datasets`, one line in its ``REGISTRY``) provides data; the stages
(:mod:`benchmark.stages`) do the work and never receive anything but data from it. It answers:

* ``name``, ``simulated`` and ``label`` (how every table and figure names the data's origin), ``config_section``
  (its own typed settings section of the config, checked by ``check_config``);
* ``robot(cfg)``: the *nominal* model the classical predictors start from (never a simulator's truth);
* ``variants(cfg)`` and ``base_variant(cfg)``: the noise scales the run needs and the one of the main tables (only a
  simulator has more than one; recorded data is 1.0, "as recorded");
* ``load(cfg, scale)``: the splits (``{name: Split}``, raw clips, train/validation/test) and an id of the data
  (a hash of everything that decides the clips);
* ``split_names(cfg)``, ``split_title(name)``, ``default_split(cfg)``: names and captions of the splits;
* ``rate_hz(cfg)``: sample rate [Hz]; ``cutoff_hz(cfg)``: the acceleration filter's cut-off for this dataset;
* ``identification_runs(cfg, splits, excitation)``: the :class:`IdentificationRuns` of the identification stage
  (:mod:`benchmark.stages.identification`, one stage for every dataset): the runs to identify on, the named
  validation sets, payload pairs, and the lines that describe them;
* ``contact_recordings(cfg, rate_hz)``: real contact recordings and their labelled episodes for the detection stage,
  where it has them (the dataset loads and labels them; the stage only scores them);
* ``summary(cfg)``: an optional plain-text summary of the loaded data for the report;
* ``extra_training_clips(cfg, split, n)``: training clips beyond a split's own for the training-size sweep, where
  the dataset can make them (a simulator);
* ``noise_free_torque(clip)``: the noise-free torque of a clip where the dataset knows it (a simulator), else None.

Nothing outside :mod:`benchmark.datasets` branches on a dataset's name or reads a dataset's config section.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PayloadPair:
    """An unloaded and a loaded run of the same trajectory (raw clips), for the payload estimate."""

    label: str
    unloaded: Any  # benchmark.data.schema.Clip
    loaded: Any
    known_kg: float | None = None  # the payload as stated (or simulated) [kg]; None: unknown
    known_text: str = "stated"  # how the reference is named in the text ("stated", "true")


@dataclass(frozen=True)
class ContactRecordings:
    """Recordings with real contacts (pushes on the arm) at the run's rate, their labelled episodes, and how the
    detection stage names them: ``title`` in its caption ("Detection of <title>, ..."), ``table`` in its file name
    (``tables/detection_<table>.csv``), and, where the observer alone is scored on them as the reference of another
    dataset's run (``detection.reference_dataset``), ``reference_row`` (its row) and ``reference_runs`` (the runs its
    model and thresholds come from)."""

    clips: list  # benchmark.data.schema.Clip, at the run's rate
    files: list[str]  # file name of each clip (the labels' episodes name them)
    labels: Any  # benchmark.detection.labels.PushLabels (``episodes``, ``to_dict()``)
    label: str  # the data's label (MEASURED / SIMULATED)
    title: str = "the labelled contact episodes"
    table: str = "contact_recordings"
    reference_row: str = "momentum observer (reference model)"
    reference_runs: str = "training runs"


@dataclass(frozen=True)
class IdentificationRuns:
    """What the identification stage identifies on and validates on, as the dataset provides it.

    ``train``: raw clips (:class:`benchmark.data.schema.Clip`; a clip with ``qdd`` columns uses them as its
    acceleration), concatenated for the fit; ``validation``: named sets of clips never used for fitting (several sets
    are pooled and also scored one by one); the acceleration of the others is ``filter`` Butterworth at
    ``cutoff_hz`` [Hz] + difference. ``reference_labels``: the table label of each reference torque column group
    (``tau_<name>``) the validation clips hold. ``header`` and ``notes`` open the stage's text, ``footer`` closes it.
    """

    title: str
    train: list
    validation: dict[str, list]
    header: str
    cutoff_hz: float
    filter: str = "zero_phase"
    rotor_inertia: bool = False
    reference_labels: dict[str, str] = field(default_factory=dict)
    prior_label: str = "prior (URDF)"  # the row of the nominal model, never fitted
    payload: tuple[PayloadPair, ...] = ()
    notes: tuple[str, ...] = ()
    footer: tuple[str, ...] = ()


class Dataset:
    """Base class of the dataset plugins (see the module docstring for the protocol)."""

    name: ClassVar[str] = ""
    simulated: ClassVar[bool] = False
    #: the config section holding this dataset's own settings (None: none)
    config_section: ClassVar[str | None] = None
    #: the tables carry the paper's published CURA6 values as reference rows (the paper's own arm only)
    paper_reference: ClassVar[bool] = False
    #: results go to ``reports/out`` itself (the embedded default) rather than ``reports/out/<dataset>``
    default_output: ClassVar[bool] = False

    @property
    def label(self) -> str:
        return "SIMULATED data" if self.simulated else "MEASURED data"

    # --- what every dataset implements ----------------------------------------------------------------------------
    def robot(self, cfg: dict):  # pragma: no cover - abstract
        raise NotImplementedError

    def load(self, cfg: dict, scale: float) -> tuple[dict, str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def split_names(self, cfg: dict) -> list[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def rate_hz(self, cfg: dict) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def identification_runs(self, cfg: dict, splits: dict,
                            excitation=None) -> IdentificationRuns:  # pragma: no cover - abstract
        """The identification stage's input; ``splits``: the loaded splits of the base variant, ``excitation``:
        the run's optimised excitation (:class:`identification.excitation.ExcitationResult`) or None."""
        raise NotImplementedError

    # --- defaults -----------------------------------------------------------------------------------------------
    def base_variant(self, cfg: dict) -> float:
        """The noise scale of the main tables: 1.0, the data as recorded."""
        return 1.0

    def variants(self, cfg: dict) -> list[float]:
        return [self.base_variant(cfg)]

    def default_split(self, cfg: dict) -> str:
        return self.split_names(cfg)[0]

    def split_title(self, name: str) -> tuple[str, str]:
        """``(table number, title)`` of a split; number "" where the paper has no table for it."""
        return "", name

    def summary(self, cfg: dict) -> str | None:
        """A plain-text summary of the loaded data (called after :meth:`load`), or None."""
        return None

    def contact_recordings(self, cfg: dict, rate_hz: float) -> ContactRecordings | None:
        """Real contact recordings (pushes on the arm) at ``rate_hz`` with their labelled episodes, for the detection
        stage; None (the default) where the dataset has none."""
        return None

    def extra_training_clips(self, cfg: dict, split, n: int) -> list:
        """Up to ``n`` raw training clips of the same kind as ``split``'s, beyond its own and outside its validation
        and test clips, for the training-size sweep (:mod:`benchmark.size_sweep`); recorded data has none."""
        return []

    def noise_free_torque(self, clip) -> np.ndarray | None:
        return None

    def cutoff_hz(self, cfg: dict) -> float:
        return float(cfg["preprocess"]["cutoff_hz"])

    def check_config(self, cfg: dict) -> None:
        """Dataset-specific configuration checks (raise :class:`benchmark.config.ConfigError`)."""

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "simulated": self.simulated, "label": self.label}
