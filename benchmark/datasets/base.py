"""The dataset protocol: what the benchmark run needs to know about a dataset, in one class per dataset.

A dataset plugin (one module in :mod:`benchmark.datasets`, one line in its ``REGISTRY``) answers:

* ``name``, ``simulated`` and ``label`` (how every table and figure names the data's origin);
* ``robot(cfg)``: the *nominal* model the classical predictors start from (never a simulator's truth);
* ``variants(cfg)``: the noise scales the run needs (only a simulator has more than its default);
* ``load(cfg, scale, log)``: the splits (``{name: Split}``, raw clips, train/validation/test) and an id of the data
  (a hash of everything that decides the clips);
* ``split_names(cfg)``, ``split_title(name)``, ``default_split(cfg)``: names and captions of the splits;
* ``rate_hz(cfg)``: sample rate [Hz];
* ``identification(runner)``: the identification stage on the dataset's identification and validation runs
  (returns ``{"title", "text", "validation", ...}``);
* ``summary(runner)``: an optional plain-text summary for the report;
* ``noise_free_torque(clip)``: the noise-free torque of a clip where the dataset knows it (a simulator), else None;
* ``cutoff_hz(cfg)``: the acceleration filter's cut-off for this dataset.

Nothing outside :mod:`benchmark.datasets` branches on a dataset's name.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np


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

    def load(self, cfg: dict, scale: float, log=print) -> tuple[dict, str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def split_names(self, cfg: dict) -> list[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def rate_hz(self, cfg: dict) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def identification(self, runner) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    # --- defaults -----------------------------------------------------------------------------------------------
    def variants(self, cfg: dict) -> list[float]:
        return [float(cfg["twin"]["noise_scale"])]

    def default_split(self, cfg: dict) -> str:
        return self.split_names(cfg)[0]

    def split_title(self, name: str) -> tuple[str, str]:
        """``(table number, title)`` of a split; number "" where the paper has no table for it."""
        return "", name

    def summary(self, runner) -> str | None:
        return None

    def noise_free_torque(self, clip) -> np.ndarray | None:
        return None

    def cutoff_hz(self, cfg: dict) -> float:
        return float(cfg["preprocess"]["cutoff_hz"])

    def check_config(self, cfg: dict) -> None:
        """Dataset-specific configuration checks (raise :class:`benchmark.config.ConfigError`)."""

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "simulated": self.simulated, "label": self.label}
