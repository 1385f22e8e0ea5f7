"""Generalised-momentum observer (De Luca & Mattone 2003; De Luca et al. 2006) on an identified model.

Dynamics with the sign convention of :mod:`benchmark.detection` (``tau_ext`` is what the drives measure on top of the
model, ``tau_measured = model + tau_ext``)::

    M(q) qdd + C(q, qd) qd + g(q) + f(qd) = tau_m - tau_ext,       M = M_rb(q) + diag(I_a)

with ``M_rb``, ``C``, ``g`` of the rigid body in Pinocchio (``pin.crba``, symmetrised; ``pin.computeCoriolisMatrix``;
``pin.computeGeneralizedGravity``), ``I_a`` the reflected rotor inertias and ``f`` the identified friction
(viscous + Coulomb + offset: :meth:`identification.identify.IdentifiedModel.friction_torque`). With the generalised
momentum ``p = M qd`` and ``Mdot = C + C^T``, ``pdot = tau_m - tau_ext + C^T qd - g - f``. The observer

    r(t) = K [ integral_0^t (beta - r) ds - (p(t) - p(0)) ],   beta = tau_m + C^T qd - g - f

is the first-order filter ``rdot = K (tau_ext - r)`` of the external torque, written without acceleration:
``tau_ext = beta - pdot``. **Discretisation** (sample times ``t_k``, any spacing): over each interval the external
torque is taken constant, ``e_k = (beta_k + beta_{k-1}) / 2 - (p_k - p_{k-1}) / (t_k - t_{k-1})`` (trapezoidal
integral of ``beta``, exact momentum difference), and the filter is discretised exactly,
``r_k = a_k r_{k-1} + (1 - a_k) e_k`` with ``a_k = exp(-K (t_k - t_{k-1}))``; ``r_0 = 0``.

**Gain** ``K = 2 pi f_K`` with ``f_K = 5 Hz`` by default (``detection.observer.gain_hz``): time constant 32 ms, below
the twin's 41.7 ms sample period, so ``a = 0.27`` per 24 Hz step: a step contact reaches 37 % of its size in the first
sample (the trapezoid halves the first interval) and 83 % in the second. Higher gains do not help at this rate
(``a -> 0``: ``r`` becomes the raw one-interval estimate ``e``); lower gains smooth noise and delay detection.

The model: :func:`dynamics_from_identified` writes the standard parameters of a model identified elsewhere (LMI,
physically consistent: :meth:`IdentifiedModel.identified_robot`) into a Pinocchio model; nothing here identifies one
(the detection stage identifies it on a split's training clips: :func:`benchmark.stages.detection_data.
observer_model`). The observer itself needs no acceleration: it reads ``q``, the feedback velocity ``qd`` and the
measured torque only, causally.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

#: default observer bandwidth [Hz]: K = 2 pi x this [1/s]
DEFAULT_GAIN_HZ = 5.0


@dataclass
class Dynamics:
    """``M(q)``, ``C(q, qd)``, ``g(q)`` of ``model`` (Pinocchio), reflected rotor inertia ``rotor_inertia`` (n,)
    [kg m^2] added to the diagonal of ``M``, friction ``friction(qd) -> (N, n)`` [Nm] (None: no friction)."""

    model: pin.Model
    rotor_inertia: np.ndarray
    friction: Callable[[np.ndarray], np.ndarray] | None = None
    description: str = ""

    @property
    def n(self) -> int:
        return int(self.model.nv)

    def terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M (N, n, n) [kg m^2], C (N, n, n) [kg m^2/s], g (N, n) [Nm])`` at ``q`` [rad], ``qd`` [rad/s]."""
        q = np.atleast_2d(np.asarray(q, float))
        qd = np.atleast_2d(np.asarray(qd, float))
        N, n = q.shape
        data = self.model.createData()
        M = np.empty((N, n, n))
        C = np.empty((N, n, n))
        g = np.empty((N, n))
        ia = np.diag(np.asarray(self.rotor_inertia, float))
        for k in range(N):
            m = pin.crba(self.model, data, q[k])
            m = np.triu(m) + np.triu(m, 1).T
            M[k] = m + ia
            C[k] = pin.computeCoriolisMatrix(self.model, data, q[k], qd[k])
            g[k] = pin.computeGeneralizedGravity(self.model, data, q[k])
        return M, C, g

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``M qdd + C qd + g + f`` (N, n) [Nm] (for checks)."""
        M, C, g = self.terms(q, qd)
        tau = np.einsum("kij,kj->ki", M, qdd) + np.einsum("kij,kj->ki", C, qd) + g
        if self.friction is not None:
            tau = tau + self.friction(np.atleast_2d(np.asarray(qd, float)))
        return tau


def dynamics_from_robot(robot, rotor_inertia: np.ndarray | None = None,
                        friction: Callable[[np.ndarray], np.ndarray] | None = None) -> Dynamics:
    """Dynamics of a :class:`identification.robot.RobotModel` as it is (e.g. the exact arm of a simulation)."""
    ia = np.zeros(robot.n) if rotor_inertia is None else np.asarray(rotor_inertia, float)
    return Dynamics(model=robot.model, rotor_inertia=ia, friction=friction, description=f"{robot.name} (given)")


def dynamics_from_identified(model) -> Dynamics:
    """Dynamics of an LMI-identified :class:`identification.identify.IdentifiedModel`: its standard parameters in
    Pinocchio, its rotor inertias (when identified), its friction."""
    if model.theta is None:
        raise ValueError(f"the observer needs standard parameters (method 'lmi'), got method {model.method!r}")
    robot = model.robot.with_params(model.standard_params(), name=f"{model.robot.name}_identified")
    ia = model.theta[model.layout.rotor_slice].copy() if model.layout.rotor_inertia else np.zeros(robot.n)
    fric = None if model.friction == "none" else model.friction_torque
    return Dynamics(model=robot.model, rotor_inertia=ia, friction=fric,
                    description=f"{model.method.upper()} + {model.friction}"
                                + (" + rotor inertia" if model.layout.rotor_inertia else ""))


def momentum_observer(dyn: Dynamics, t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                      gain_hz: float = DEFAULT_GAIN_HZ) -> np.ndarray:
    """The observer's estimate of the external torque ``r`` (T, n) [Nm] on one recording: times ``t`` [s],
    positions [rad], feedback velocities [rad/s], measured joint torques [Nm] (module docstring)."""
    if not gain_hz > 0:
        raise ValueError(f"observer gain must be > 0 Hz, got {gain_hz}")
    t = np.asarray(t, float)
    q, qd, tau = (np.atleast_2d(np.asarray(x, float)) for x in (q, qd, tau))
    M, C, g = dyn.terms(q, qd)
    p = np.einsum("kij,kj->ki", M, qd)
    beta = tau + np.einsum("kji,kj->ki", C, qd) - g  # C^T qd
    if dyn.friction is not None:
        beta = beta - dyn.friction(qd)
    K = 2.0 * math.pi * gain_hz
    r = np.zeros_like(tau)
    dt = np.diff(t)
    a = np.exp(-K * dt)
    e = 0.5 * (beta[1:] + beta[:-1]) - (p[1:] - p[:-1]) / dt[:, None]
    for k in range(1, t.shape[0]):
        r[k] = a[k - 1] * r[k - 1] + (1.0 - a[k - 1]) * e[k - 1]
    return r
