"""Payload identification (mass [kg] and centre of mass [m]) from an unloaded and a loaded run.

Both runs follow the same (excitation) trajectory; the loaded one carries an unknown payload fixed to the last body.
The torque difference the payload makes is, at any state, the last body's regressor columns times the payload's
10 inertial parameters ``delta rho``: ``tau_loaded - tau_unloaded = Y_last(q, qd, qdd) delta rho``. Because the two
recordings are not sample-synchronous, the difference is not formed sample by sample: both runs enter one
least-squares problem that shares the robot's base parameters (rigid body + friction of the chosen model) and
adds the payload columns ``Y_last`` on the loaded rows only (zero on the unloaded ones). When the runs do follow
the same trajectory this is the regression of the torque difference on ``Y_last``, without interpolation.

The payload is modelled as a point mass ``m`` at ``c`` (its rotational inertia about its own centre of mass is
neglected, a few per mille of the torque for a compact tool): ``delta rho = [m, m c, m (|c|^2 1 - c c^T)]``. That is
linear in ``(m, m c)`` once ``c`` is fixed, so ``c`` is found by a short fixed-point iteration (start ``c = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from identification.friction import get_friction_model
from identification.identify import (
    DEFAULT_CHUNK,
    DEFAULT_COULOMB_EPS,
    CompressedLS,
    Layout,
    _check_arrays,
    accumulate,
    structural_base,
)
from identification.parameters import N_INERTIAL
from identification.regressor import torque_regressor


@dataclass(frozen=True)
class PayloadEstimate:
    """Identified payload: ``mass`` [kg], ``com`` [m] in the last joint frame, with standard errors."""

    mass: float
    com: np.ndarray  # (3,)
    mass_se: float
    com_se: np.ndarray  # (3,), first-order propagation of the (m, m c) covariance
    residual_rms: np.ndarray  # (n,) [Nm] over both runs
    iterations: int


def _point_mass_transform(c: np.ndarray) -> np.ndarray:
    """(10, 4) map from ``[m, mcx, mcy, mcz]`` to the 10 inertial parameters of a point mass at ``c``."""
    t = np.zeros((N_INERTIAL, 4))
    t[0, 0] = 1.0
    t[1:4, 1:4] = np.eye(3)
    i_o = c @ c * np.eye(3) - np.outer(c, c)  # per unit mass, about the frame origin
    t[4:10, 0] = [i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]]
    return t


def identify_payload(robot, unloaded: tuple, loaded: tuple, *, friction: str = "viscous_coulomb",
                     rotor_inertia: bool = False, weights=None, coulomb_eps: float = DEFAULT_COULOMB_EPS,
                     max_iter: int = 20, tol: float = 1e-6, chunk: int = DEFAULT_CHUNK) -> PayloadEstimate:
    """Payload mass and centre of mass from ``unloaded`` and ``loaded`` runs, each ``(q, qd, qdd, tau)`` (N, n).

    Units: rad, rad/s, rad/s^2, Nm. ``robot`` supplies the kinematics (its inertias do not matter: the shared base
    parameters are identified). ``weights``: per-joint noise std [Nm] (rows weighted by the inverse), default 1.
    """
    layout = Layout(robot.n, get_friction_model(friction), bool(rotor_inertia), float(coulomb_eps))
    if layout.friction.nonlinear:
        raise ValueError(f"payload identification needs a linear friction model, got {friction!r}")
    base = structural_base(robot, layout)
    n, last = robot.n, N_INERTIAL * (robot.n - 1)
    runs = [_check_arrays(robot, *unloaded), _check_arrays(robot, *loaded)]
    acc: CompressedLS | None = None
    for k, (q, qd, qdd, tau) in enumerate(runs):
        def extra(sl: slice, k: int = k, q=q, qd=qd, qdd=qdd) -> np.ndarray:
            y = torque_regressor(robot, q[sl], qd[sl], qdd[sl])[:, :, last:]
            return y if k == 1 else np.zeros_like(y)

        acc = accumulate(robot, layout, q, qd, qdd, tau, chunk, extra=extra, acc=acc)
    assert acc is not None
    w = np.ones(n) if weights is None else 1.0 / np.broadcast_to(np.asarray(weights, float), (n,))
    r = base.rank
    cols = np.concatenate([base.base_idx, layout.p + np.arange(N_INERTIAL)])
    c = np.zeros(3)
    x = np.zeros(r + 4)
    transform = np.eye(r + N_INERTIAL, r + 4)
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        transform[r:, r:] = _point_mass_transform(c)
        a, b = acc.stacked(w, cols=cols)
        a = a @ transform
        x, *_ = np.linalg.lstsq(a, b, rcond=None)
        m = x[r]
        c_new = x[r + 1 : r + 4] / m if abs(m) > 1e-12 else np.zeros(3)
        done = np.linalg.norm(c_new - c) < tol
        c = c_new
        if done:
            break
    a, b = acc.stacked(w, cols=cols)
    a = a @ transform
    full = np.zeros(acc.p)
    full[cols] = transform @ x
    rss = acc.rss(full)
    dof = max(acc.rows * n - (r + 4), 1)
    sigma2 = rss.sum() / dof if weights is None else 1.0
    cov = np.linalg.pinv(a.T @ a) * sigma2
    cov_p = cov[r:, r:]
    m = float(x[r])
    # c = h / m: Jacobian wrt (m, h)
    jac = np.zeros((3, 4))
    jac[:, 0] = -x[r + 1 : r + 4] / m**2
    jac[:, 1:] = np.eye(3) / m
    com_se = np.sqrt(np.diag(jac @ cov_p @ jac.T))
    return PayloadEstimate(mass=m, com=c, mass_se=float(np.sqrt(cov_p[0, 0])), com_se=com_se,
                           residual_rms=np.sqrt(rss / acc.rows), iterations=iterations)
