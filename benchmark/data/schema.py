"""Dataset schema: a dataset is a list of :class:`Clip`; a clip is one continuous recording of one arm.

Signals are as the robot gives them (no filtering): time ``t`` [s], motor/joint position ``q`` [rad], feedback
velocity ``qd`` [rad/s], and either motor current ``current`` [A] or joint torque ``tau`` [Nm] (both may be present;
``tau = drive_gain * current`` is derived in :mod:`benchmark.data.preprocess`). Metadata says what the clip is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class BadInputError(ValueError):
    """Input data that cannot be used as it is; the message names the file, the row and the field."""


@dataclass
class ClipMeta:
    """Metadata of a clip."""

    robot: str  # e.g. "cura6", "ur10e"
    name: str  # unique within the dataset
    payload_kg: float | None = None  # known payload mass, None if unknown
    speed_pct: float | None = None  # speed as % of joint maximum velocity, None if unknown
    role: str = "train"  # "train" | "test"
    source: str = "simulated"  # "simulated" (the twin) | "measured" (a real robot) | free text for a file path
    extra: dict = field(default_factory=dict)


@dataclass
class Clip:
    """One recording. Arrays are (T,) for ``t`` and (T, n) for joint signals, float64."""

    t: np.ndarray  # s, strictly increasing
    q: np.ndarray  # rad
    qd: np.ndarray  # rad/s, feedback velocity
    meta: ClipMeta
    current: np.ndarray | None = None  # A, motor current
    tau: np.ndarray | None = None  # Nm, joint torque (measured, or drive_gain * current)
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # e.g. "tau_des" (vendor model), "tau_true" (twin)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])
