"""Joint friction models and their registry.

Every model gives the friction torque ``tau_f`` [Nm] of each joint as a function of that joint's velocity
``qd`` [rad/s] alone (joints are independent). ``sgn(x)`` below is the smooth sign ``tanh(x / eps)`` with
``eps = coulomb_eps`` [rad/s] (default :data:`identification.regressor.DEFAULT_COULOMB_EPS`); ``eps = 0`` gives the
exact sign.

* ``none``: 0.
* ``viscous_coulomb``: ``fv qd + fc sgn(qd) + fo``; fitted jointly (linear columns).
* ``cubic``: ``c0 sgn(qd) + c1 qd + c2 qd |qd| + c3 qd^3 + fo``; fitted jointly (linear columns).
* ``stribeck``: ``(fc + (fs - fc) exp(-(|qd| / vs)^2)) sgn(qd) + fv qd + fo``; fitted on the residual.

* **Jointly** (linear models): the friction terms are extra regressor columns appended after the ``10 n``
  inertial ones, per joint, in the order of :attr:`FrictionModel.kinds` (``[fv1, fc1, fo1, fv2, ...]``), and are
  identified in the same least-squares / LMI problem as the rigid-body parameters.
* **On the residual** (Stribeck, nonlinear in ``vs``): the rigid body is first identified jointly with the
  viscous + Coulomb + offset columns; then, per joint, the Stribeck curve is fitted by ``scipy.optimize.least_squares``
  (bounds ``fc, fs, fv >= 0``, ``vs > 0``) to the residual ``tau - Y_rb theta_rb`` (measured torque minus the
  rigid-body part); the rigid body is then re-identified on ``tau - tau_f`` and the friction refitted (a few
  alternations, see :func:`identification.identify.identify`).
* ``cubic`` is the cubic polynomial in velocity of the paper's ref. [11] (Xiao, Zhang, Hong 2018, friction-aware
  collision detection). This module uses the odd-symmetric form above (a Coulomb term, a viscous term, and the
  quadratic and cubic terms that bend the curve; ``qd |qd|`` is the odd extension of ``qd^2``) plus the constant
  offset the other models carry. "Cubic friction model" in the benchmark = identified rigid body + this friction.

Sign constraints used by the physically consistent (LMI) identification: Coulomb and viscous coefficients
(``fc``, ``fv``, ``c0``, ``c1``) ``>= 0``; the offset ``fo`` and the curvature terms ``c2``, ``c3`` are free. The
Stribeck residual fit bounds ``fc, fs, fv >= 0`` and ``vs > 0``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from identification.regressor import DEFAULT_COULOMB_EPS


def smooth_sign(qd: np.ndarray, eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
    """``tanh(qd / eps)`` (``sign(qd)`` for ``eps = 0``); ``qd`` [rad/s], ``eps`` [rad/s]."""
    qd = np.asarray(qd, dtype=float)
    return np.sign(qd) if eps == 0 else np.tanh(qd / eps)


# per-joint linear friction column functions: name -> (f(qd, eps) -> column, nonnegative?)
_LINEAR_TERMS: dict[str, tuple[Callable[[np.ndarray, float], np.ndarray], bool]] = {
    "fv": (lambda v, e: v, True),  # viscous [Nm s/rad]
    "fc": (lambda v, e: smooth_sign(v, e), True),  # Coulomb [Nm]
    "fo": (lambda v, e: np.ones_like(v), False),  # offset [Nm]
    "c0": (lambda v, e: smooth_sign(v, e), True),  # cubic model: Coulomb [Nm]
    "c1": (lambda v, e: v, True),  # cubic model: linear [Nm s/rad]
    "c2": (lambda v, e: v * np.abs(v), False),  # cubic model: quadratic (odd) [Nm s^2/rad^2]
    "c3": (lambda v, e: v**3, False),  # cubic model: cubic [Nm s^3/rad^3]
}


@dataclass(frozen=True)
class FrictionModel:
    """A friction model: linear regressor columns (``kinds``) and, for Stribeck, a nonlinear residual fit."""

    name: str
    kinds: tuple[str, ...]  # linear columns per joint, identified jointly with the rigid body
    nonlinear: bool = False  # True: the final friction curve is fitted on the residual (Stribeck)
    description: str = ""

    def columns(self, qd: np.ndarray, coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
        """Block-diagonal friction columns (N, n, n * len(kinds)) for velocities ``qd`` (N, n) [rad/s]."""
        qd = np.atleast_2d(np.asarray(qd, dtype=float))
        n_s, n = qd.shape
        k = len(self.kinds)
        out = np.zeros((n_s, n, n * k))
        for c, kind in enumerate(self.kinds):
            fn, _ = _LINEAR_TERMS[kind]
            col = fn(qd, coulomb_eps)
            for j in range(n):
                out[:, j, j * k + c] = col[:, j]
        return out

    def names(self, n: int) -> list[str]:
        """Column names ``[fv1, fc1, fo1, fv2, ...]`` for ``n`` joints."""
        return [f"{kind}{j + 1}" for j in range(n) for kind in self.kinds]

    def nonnegative(self, n: int) -> np.ndarray:
        """Boolean mask (n * len(kinds),) of the coefficients constrained ``>= 0`` in the LMI problem."""
        return np.array([_LINEAR_TERMS[kind][1] for _ in range(n) for kind in self.kinds], dtype=bool)

    def torque(self, qd: np.ndarray, coeffs: np.ndarray, coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
        """Friction torque (N, n) [Nm] of the linear part for per-joint ``coeffs`` (n, len(kinds))."""
        qd = np.atleast_2d(np.asarray(qd, dtype=float))
        coeffs = np.asarray(coeffs, dtype=float).reshape(qd.shape[1], len(self.kinds))
        out = np.zeros_like(qd)
        for c, kind in enumerate(self.kinds):
            out += _LINEAR_TERMS[kind][0](qd, coulomb_eps) * coeffs[:, c]
        return out


FRICTION_MODELS: dict[str, FrictionModel] = {
    "none": FrictionModel("none", (), description="no friction"),
    "viscous_coulomb": FrictionModel("viscous_coulomb", ("fv", "fc", "fo"),
                                     description="fv qd + fc sgn(qd) + fo"),
    "cubic": FrictionModel("cubic", ("c0", "c1", "c2", "c3", "fo"),
                           description="c0 sgn(qd) + c1 qd + c2 qd|qd| + c3 qd^3 + fo (ref. [11])"),
    "stribeck": FrictionModel("stribeck", ("fv", "fc", "fo"), nonlinear=True,
                              description="(fc + (fs - fc) exp(-(|qd|/vs)^2)) sgn(qd) + fv qd + fo"),
}


def get_friction_model(name: str) -> FrictionModel:
    """Look ``name`` up in :data:`FRICTION_MODELS`; ``ValueError`` listing the known names otherwise."""
    if name not in FRICTION_MODELS:
        raise ValueError(f"unknown friction model {name!r}; expected one of {sorted(FRICTION_MODELS)}")
    return FRICTION_MODELS[name]


# --- Stribeck ------------------------------------------------------------------------------------------------------
STRIBECK_PARAMS: tuple[str, ...] = ("fc", "fs", "vs", "fv", "fo")  # Nm, Nm, rad/s, Nm s/rad, Nm


def stribeck_torque(qd: np.ndarray, params: np.ndarray, coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
    """Stribeck friction (N, n) [Nm]; ``params`` (n, 5) per joint in the order of :data:`STRIBECK_PARAMS`."""
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    p = np.asarray(params, dtype=float).reshape(qd.shape[1], len(STRIBECK_PARAMS))
    fc, fs, vs, fv, fo = (p[:, k] for k in range(5))
    return (fc + (fs - fc) * np.exp(-((np.abs(qd) / vs) ** 2))) * smooth_sign(qd, coulomb_eps) + fv * qd + fo


def fit_stribeck(qd: np.ndarray, residual: np.ndarray, coulomb_eps: float = DEFAULT_COULOMB_EPS,
                 init: np.ndarray | None = None) -> np.ndarray:
    """Fit Stribeck parameters (n, 5) per joint to a friction residual (N, n) [Nm] by bounded least squares.

    ``init`` (n, 5) is the starting point (default: ``fc = fs`` from a linear viscous/Coulomb fit, ``vs = 0.1``).
    """
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    residual = np.atleast_2d(np.asarray(residual, dtype=float))
    n = qd.shape[1]
    out = np.zeros((n, len(STRIBECK_PARAMS)))
    lin = FRICTION_MODELS["viscous_coulomb"]
    for j in range(n):
        v, r = qd[:, j], residual[:, j]
        if init is not None:
            x0 = np.asarray(init, dtype=float)[j].copy()
        else:
            a = lin.columns(v[:, None], coulomb_eps)[:, 0, :]
            fv, fc, fo = np.linalg.lstsq(a, r, rcond=None)[0]
            x0 = np.array([max(fc, 0.0), max(fc, 0.0) * 1.2, 0.1, max(fv, 0.0), fo])
        vmax = max(float(np.max(np.abs(v))), 1e-3)
        lo = np.array([0.0, 0.0, 1e-3, 0.0, -np.inf])
        hi = np.array([np.inf, np.inf, vmax, np.inf, np.inf])
        x0 = np.clip(x0, lo + 1e-9, np.minimum(hi, 1e12) - 1e-9)

        def res(x: np.ndarray, v: np.ndarray = v, r: np.ndarray = r) -> np.ndarray:
            return stribeck_torque(v[:, None], x[None, :], coulomb_eps)[:, 0] - r

        out[j] = scipy.optimize.least_squares(res, x0, bounds=(lo, hi), x_scale="jac").x
    return out
