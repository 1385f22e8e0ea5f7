"""The identified torque model (:class:`IdentifiedModel`) and the relative torque error (:func:`relative_error_pct`).

**Relative error**: :func:`relative_error_pct` = ``100 ||tau_pred - tau||_F / ||tau||_F`` [%] over all samples and
joints (:meth:`IdentifiedModel.relative_error`); :attr:`IdentifiedModel.residual_rms` is the per-joint RMS [Nm].
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from identification.base import BaseParameters
from identification.friction import FRICTION_MODELS, JointFriction, stribeck_torque
from identification.least_squares import Layout, _check_arrays
from identification.normal_equations import DEFAULT_CHUNK
from identification.parameters import min_pseudo_inertia_eigs


@dataclass
class IdentifiedModel:
    """An identified torque model. ``predict`` gives joint torques [Nm]; parameters in the layout of ``names``."""

    robot: object  # RobotModel: kinematics, prior inertias
    method: str
    friction: str
    layout: Layout
    base: BaseParameters  # base-parameter structure of the full layout
    theta_base: np.ndarray  # (r,) base parameters
    theta_base_se: np.ndarray | None  # (r,) standard errors (OLS, WLS), None for LMI
    theta: np.ndarray | None  # (p,) standard parameters (LMI), None for OLS/WLS
    residual_rms: np.ndarray  # (n,) RMS torque residual on the identification data [Nm]
    weights: np.ndarray  # (n,) per-joint row weights used [1/Nm]
    n_samples: int
    stribeck: np.ndarray | None = None  # (n, 5) Stribeck parameters (friction="stribeck")
    info: dict = field(default_factory=dict)
    #: (n, 2) training velocity range [rad/s] that clamps the polynomial friction terms (None: not clamped); also
    #: kept in ``info["friction_velocity_range"]`` (plain lists), from which it is restored when not given
    friction_velocity_range: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.friction_velocity_range is None and self.info.get("friction_velocity_range") is not None:
            self.friction_velocity_range = np.asarray(self.info["friction_velocity_range"], dtype=float)

    @property
    def names(self) -> list[str]:
        return self.layout.names()

    @property
    def friction_coeffs(self) -> np.ndarray:
        """Linear friction coefficients (n, k) in the order of the friction model's ``kinds``.

        From the standard parameters (LMI) or the base parameters (OLS/WLS; NaN where a friction column is not a base
        column of its own). For Stribeck, these are the linear terms added to the curve :attr:`stribeck`.
        """
        k = len(self.layout.friction.kinds)
        sl = self.layout.friction_slice
        if self.theta is not None:
            return self.theta[sl].reshape(self.layout.n, k)
        out = np.full(self.layout.n_friction, np.nan)
        idx = list(self.base.base_idx)
        for c, col in enumerate(range(sl.start, sl.stop)):
            if col in idx and np.count_nonzero(np.abs(self.base.combination[idx.index(col)]) > 1e-9) == 1:
                out[c] = self.theta_base[idx.index(col)]
        return out.reshape(self.layout.n, k)

    def full_linear_params(self) -> np.ndarray:
        """The linear parameters as a vector (p,) of the full layout: ``theta`` (LMI), else the base parameters on
        their columns and 0 elsewhere (so that ``W x`` is the linear part of :meth:`predict`)."""
        x, cols = self._linear_params()
        if cols is None:
            return x.copy()
        out = np.zeros(self.layout.p)
        out[cols] = x
        return out

    def _linear_params(self) -> tuple[np.ndarray, np.ndarray | None]:
        if self.theta is not None:
            return self.theta, None
        return self.theta_base, self.base.base_idx

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, chunk: int = DEFAULT_CHUNK) -> np.ndarray:
        """Joint torques (N, n) [Nm] for positions [rad], velocities [rad/s], accelerations [rad/s^2] (N, n)."""
        q, qd, qdd = _check_arrays(self.robot, q, qd, qdd)
        x, cols = self._linear_params()
        out = np.empty_like(q)
        for s in range(0, q.shape[0], chunk):
            sl = slice(s, min(s + chunk, q.shape[0]))
            y = self.layout.regressor(self.robot, q[sl], qd[sl], qdd[sl], self.friction_velocity_range)
            if cols is not None:
                y = y[:, :, cols]
            out[sl] = y @ x
        if self.stribeck is not None:
            out += stribeck_torque(qd, self.stribeck, self.layout.coulomb_eps)
        return out

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque alone (N, n) [Nm] at velocities ``qd`` [rad/s]."""
        qd = np.atleast_2d(np.asarray(qd, dtype=float))
        out = self.layout.friction.torque(qd, np.nan_to_num(self.friction_coeffs), self.layout.coulomb_eps,
                                          self.friction_velocity_range)
        if self.stribeck is not None:
            out += stribeck_torque(qd, self.stribeck, self.layout.coulomb_eps)
        return out

    def relative_error(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray) -> float:
        """:func:`relative_error_pct` [%] of this model's prediction against measured torques ``tau`` (N, n) [Nm]."""
        return relative_error_pct(self.predict(q, qd, qdd), tau)

    def joint_friction(self) -> JointFriction:
        """The identified friction as a self-contained :class:`identification.friction.JointFriction`.

        Coefficients that are not identifiable on their own (OLS/WLS) are 0.
        """
        if self.layout.friction.name not in FRICTION_MODELS:
            raise ValueError(f"friction {self.layout.friction.name!r} is not a registry model; it cannot be stored")
        return JointFriction(self.layout.friction.name, np.nan_to_num(self.friction_coeffs),
                             self.friction_velocity_range, self.stribeck, self.layout.coulomb_eps)

    def standard_params(self) -> np.ndarray:
        """Standard inertial parameters (10 n,); only the LMI method identifies them."""
        if self.theta is None:
            raise ValueError(f"method {self.method!r} identifies base parameters only; use method='lmi' for "
                             "standard (physically consistent) parameters")
        return self.theta[: self.layout.n_inertial].copy()

    def identified_robot(self):
        """The robot model with the identified standard inertial parameters (LMI only), the identified friction
        (:meth:`joint_friction`, also its friction prior) and, with ``rotor_inertia=True``, the identified reflected
        rotor inertias."""
        from dataclasses import replace

        robot = self.robot.with_params(self.standard_params(), name=f"{self.robot.name}_identified")
        if hasattr(robot, "with_friction") and self.layout.friction.name in set(FRICTION_MODELS) - {"none"}:
            robot = robot.with_friction(self.joint_friction())
        if self.layout.rotor_inertia:
            robot = replace(robot, rotor_inertia=self.theta[self.layout.rotor_slice].copy())
        return robot

    def to_urdf(self, path: str | os.PathLike | None = None) -> str:
        """URDF text of the identified robot (LMI only), written to ``path`` if given: identified inertias, original
        link and joint names, identified friction in ``<dynamics>`` and rotor inertia in ``<transmission>``
        (:mod:`identification.robot`)."""
        return self.identified_robot().to_urdf(path)

    def min_pseudo_inertia_eigs(self) -> np.ndarray:
        """Smallest pseudo-inertia eigenvalue per body (LMI only); all >= 0 means physically consistent."""
        return min_pseudo_inertia_eigs(self.standard_params(), self.layout.n)

    def summary(self) -> str:
        rms = " ".join(f"{x:.3g}" for x in self.residual_rms)
        return (f"{self.method.upper()} + {self.friction}: {self.base.rank} base parameters, {self.n_samples} samples,"
                f" residual RMS per joint [Nm]: {rms}")



#: the name predictor files record for this type (``learners/base.py``'s allow-list); the class lived in
#: :mod:`identification.identify` (which re-exports it) before the split, and stored files keep loading
IdentifiedModel.__module__ = "identification.identify"


def relative_error_pct(pred: np.ndarray, tau: np.ndarray) -> float:
    """Relative torque error [%]: ``100 ||pred - tau||_F / ||tau||_F`` over all samples and joints.

    ``pred``, ``tau``: (N, n) predicted and measured joint torques [Nm] (any equal shapes). Unlike the per-joint
    RMS residual it is one number, scale-free, weighted toward the joints that carry the torque. ``ValueError`` for
    mismatched shapes, non-finite values or an all-zero ``tau``.
    """
    pred, tau = np.asarray(pred, dtype=float), np.asarray(tau, dtype=float)
    if pred.shape != tau.shape:
        raise ValueError(f"pred and tau must have equal shapes, got {pred.shape} and {tau.shape}")
    if not (np.all(np.isfinite(pred)) and np.all(np.isfinite(tau))):
        raise ValueError("pred and tau must be finite")
    denom = float(np.linalg.norm(tau))
    if denom == 0:
        raise ValueError("tau is all zero: the relative error is undefined")
    return 100.0 * float(np.linalg.norm(pred - tau)) / denom
