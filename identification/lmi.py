"""Physically consistent identification of the standard parameters (method ``lmi`` of
:func:`identification.identify.identify`): a semidefinite program in cvxpy, solver Clarabel by default::

    minimise  sum_j w_j^2 ||W_j theta - tau_j||^2  +  lambda ||theta - theta_prior||^2
    s.t.      J_k(theta) - eps_pd I  PSD for every body k   (4x4 pseudo-inertia, Wensing, Kim, Slotine 2017)
              Coulomb and viscous coefficients >= 0, rotor inertias >= 0   (offsets free)
              [optional, ``bounds``: m_min,k <= m_k <= m_max,k;  M_lo <= sum_k m_k <= M_hi;
               c_min,k m_k <= h_k <= c_max,k m_k  (COM c_k = h_k / m_k inside a box of body k's joint frame)]

The first term is the (weighted) sum of squared torque residuals over all ``M = N n`` rows [Nm^2 with unit
weights], given to the solver as ``||R theta - c||^2`` with ``R`` of at most ``p`` rows from the accumulated
least-squares data (:mod:`identification.least_squares`; the normal equations' eigen-factor, or the QR factor of the
stacked regressor), so the problem size does not grow with ``N``. The second is a ridge (Gaussian prior, MAP)
regulariser with ``lambda`` = ``regularization`` (default :data:`DEFAULT_REGULARIZATION`, in Nm^2 per squared SI
parameter unit; with unit weights and torque noise ``sigma`` it is a prior of standard deviation
``sigma / sqrt(lambda)`` on every parameter, e.g. 0.05 kg / kg m / kg m^2 for ``sigma = 0.5`` Nm). Because the data
term grows with ``M`` and the prior does not, the prior decides the directions the data cannot (the
non-identifiable combinations of standard parameters) and fades from the identifiable ones as data accumulates. The
solver sees the problem divided by ``M`` (same minimiser). The norm runs over the inertial parameters and rotor
inertias only: friction coefficients are identifiable and their prior is weak, so they are not pulled unless
``friction_regularization`` (a lambda of their own, default 0) says so. ``theta_prior`` defaults to the robot's own
nominal inertial parameters, its friction prior (``RobotModel.viscous`` / ``coulomb``, from URDF ``<dynamics>``; 0
for CURA6) and its nominal rotor inertia. ``eps_pd`` (default 1e-6) keeps every body strictly physical (mass > 0)
despite solver tolerance. ``solver`` / ``solver_options``: any cvxpy solver that takes semidefinite constraints and
its keyword options (default Clarabel at its default tolerances).

**Why lambda = 100** (:data:`DEFAULT_REGULARIZATION`): the prior-weight sweep on simulated CURA6 runs
(:mod:`benchmark.tools.prior_sweep`); the measured tables and the command that regenerates them are in
``docs/identification.md``. In short: well excited, lambda does not matter up to 1e3; weakly excited, the held-out
error is lowest near lambda = 100, and without a prior the link masses are off by hundreds of kg.

**Physical bounds** (``bounds``, none by default): per-body mass bounds, a total-mass bound and the COM of each body
inside a box of its joint frame (:class:`PhysicalBounds`); :func:`physical_bounds` gives the documented defaults
(mass x [0.5, 2] of the prior, total +-20 %, COM in the URDF collision/visual geometry box + 1 cm, else the prior's
COM +- 0.1 m). They keep the standard parameters plausible where the data and the prior leave them free (weak
excitation, lambda = 0): ``tests/test_lmi_bounds.py`` shows a last-link COM 1.9 m outside its box without them and
inside with them, at the same residual.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from identification.base import BaseParameters
from identification.friction import COULOMB_KINDS, VISCOUS_KINDS
from identification.least_squares import Layout, LeastSquaresData
from identification.ols import _weights
from identification.parameters import N_INERTIAL

DEFAULT_REGULARIZATION = 100.0  # lambda [Nm^2 per squared parameter unit], chosen by benchmark.tools.prior_sweep
DEFAULT_PD_MARGIN = 1e-6  # eps_pd: smallest allowed pseudo-inertia eigenvalue [kg m^2 / kg]
DEFAULT_SOLVER = "CLARABEL"  # cvxpy solver of the LMI problem


def _prior_vector(robot, layout: Layout, prior) -> np.ndarray:
    """Prior parameter vector (p,) from None / a RobotModel / an array of 10 n or p entries.

    From a RobotModel: its inertial parameters, its friction prior (viscous into the ``fv``/``c1`` entries, Coulomb
    into ``fc``/``c0``; 0 elsewhere) and its reflected rotor inertia.
    """
    if prior is None or hasattr(prior, "params"):
        src = robot if prior is None else prior
        out = np.zeros(layout.p)
        out[: layout.n_inertial] = src.params()
        fp = getattr(src, "friction_prior", None)
        if fp is not None and layout.n_friction:
            k = len(layout.friction.kinds)
            f = np.zeros((layout.n, k))
            for c, kind in enumerate(layout.friction.kinds):
                if kind in VISCOUS_KINDS:
                    f[:, c] = fp[:, 0]
                elif kind in COULOMB_KINDS:
                    f[:, c] = fp[:, 1]
            out[layout.friction_slice] = f.ravel()
        if layout.rotor_inertia:
            out[layout.rotor_slice] = np.asarray(getattr(src, "rotor_inertia", np.zeros(layout.n)), dtype=float)
        return out
    prior = np.asarray(prior, dtype=float).ravel()
    if prior.shape[0] == layout.p:
        return prior.copy()
    if prior.shape[0] == layout.n_inertial:
        out = np.zeros(layout.p)
        out[: layout.n_inertial] = prior
        return out
    raise ValueError(f"prior must be a RobotModel or a vector of {layout.n_inertial} or {layout.p} entries, "
                     f"got {prior.shape[0]}")


# --- physical bounds of the LMI problem ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PhysicalBounds:
    """Physical bounds on the standard parameters of the LMI identification; every entry optional.

    ``mass_min``/``mass_max`` (n,) [kg] per body (``inf``/``-inf``/NaN entries: unbounded); ``total_mass`` ``(lo, hi)``
    [kg] on the sum of the body masses (payload included); ``com_min``/``com_max`` (n, 3) [m]: the centre of mass of
    each body inside this axis-aligned box of its joint frame (NaN rows: unbounded). All are linear in the standard
    parameters (``m_min <= m``, ``com_min m <= h <= com_max m`` with the first moments ``h = m c``, exact because
    ``m > 0``), so the problem stays a semidefinite program.
    """

    mass_min: np.ndarray | None = None
    mass_max: np.ndarray | None = None
    total_mass: tuple[float, float] | None = None
    com_min: np.ndarray | None = None
    com_max: np.ndarray | None = None

    def violations(self, theta: np.ndarray, n: int, tol: float = 1e-6) -> list[str]:
        """What standard parameters ``theta`` (first 10 n entries) break, as readable lines (empty: none)."""
        theta = np.asarray(theta, dtype=float)
        m = theta[: N_INERTIAL * n : N_INERTIAL]
        out = []
        for k in range(n):
            if self.mass_min is not None and m[k] < self.mass_min[k] - tol:
                out.append(f"body {k + 1}: mass {m[k]:.4g} kg < {self.mass_min[k]:.4g}")
            if self.mass_max is not None and m[k] > self.mass_max[k] + tol:
                out.append(f"body {k + 1}: mass {m[k]:.4g} kg > {self.mass_max[k]:.4g}")
            if self.com_min is not None and self.com_max is not None and m[k] > 0:
                c = theta[N_INERTIAL * k + 1 : N_INERTIAL * k + 4] / m[k]
                lo, hi = self.com_min[k], self.com_max[k]
                bad = (c < lo - tol) | (c > hi + tol)
                if np.any(bad & np.isfinite(lo) & np.isfinite(hi)):
                    out.append(f"body {k + 1}: COM {np.round(c, 4)} m outside [{np.round(lo, 4)}, {np.round(hi, 4)}]")
        if self.total_mass is not None:
            lo, hi = self.total_mass
            if not lo - tol <= m.sum() <= hi + tol:
                out.append(f"total mass {m.sum():.4g} kg outside [{lo:.4g}, {hi:.4g}]")
        return out


DEFAULT_MASS_FACTOR = (0.5, 2.0)  # per-body mass bounds, as factors of the prior's body mass
DEFAULT_TOTAL_MASS_TOL = 0.2  # total mass within +-20 % of the prior's total
DEFAULT_COM_MARGIN = 0.01  # m, added on every side of a geometry box
DEFAULT_COM_HALF_WIDTH = 0.1  # m, half-width of the COM box around the prior's COM where a body has no geometry


def physical_bounds(robot, *, mass_factor: tuple[float, float] | None = DEFAULT_MASS_FACTOR,
                    total_mass_tol: float | None = DEFAULT_TOTAL_MASS_TOL, com_box: np.ndarray | str | None = "auto",
                    com_margin: float = DEFAULT_COM_MARGIN, com_half_width: float = DEFAULT_COM_HALF_WIDTH
                    ) -> PhysicalBounds:
    """Documented default :class:`PhysicalBounds` for ``robot`` (the prior), each part can be switched off (None).

    * Mass per body in ``mass_factor`` x its prior mass (default ``[0.5, 2]``; bodies with no prior mass, e.g. after
      ``remove_bodies``, are bounded below by 0 only).
    * Total mass within ``+-total_mass_tol`` (default 20 %) of the prior's total (payload included).
    * COM box (``com_box="auto"``): per body, the bounding box of its URDF collision/visual geometry
      (``robot.body_boxes``), united with the payload's box on the last body and with the prior's own COM, grown by
      ``com_margin`` (default 1 cm) on every side; where a body has no geometry (CURA6, URDFs without shapes), the
      prior's COM +- ``com_half_width`` (default 0.1 m) on each axis. Or an array (n, 2, 3) ``[min, max]`` [m] in
      the joint frames; or None (no COM bound).
    """
    n = robot.n
    theta = robot.params()
    m0 = theta[::N_INERTIAL][:n]
    mass_min = mass_max = total = com_min = com_max = None
    if mass_factor is not None:
        lo, hi = mass_factor
        if not 0 <= lo <= hi:
            raise ValueError(f"mass_factor must be 0 <= lo <= hi, got {mass_factor}")
        mass_min = np.where(m0 > 0, lo * m0, 0.0)
        mass_max = np.where(m0 > 0, hi * m0, np.inf)
    if total_mass_tol is not None:
        if not 0 <= total_mass_tol:
            raise ValueError(f"total_mass_tol must be >= 0, got {total_mass_tol}")
        total = ((1.0 - total_mass_tol) * m0.sum(), (1.0 + total_mass_tol) * m0.sum())
    if isinstance(com_box, str):
        if com_box != "auto":
            raise ValueError(f"com_box must be 'auto', an (n, 2, 3) array or None, got {com_box!r}")
        c0 = np.array([theta[N_INERTIAL * k + 1 : N_INERTIAL * k + 4] / m0[k] if m0[k] > 0 else np.full(3, np.nan)
                       for k in range(n)])
        boxes = getattr(robot, "body_boxes", None)
        boxes = np.full((n, 2, 3), np.nan) if boxes is None else np.array(boxes, dtype=float)
        payload = getattr(robot, "payload", None)
        if payload is not None and payload.mass > 0 and np.all(np.isfinite(boxes[n - 1])):
            half = 0.5 * np.asarray(payload.size, dtype=float)
            pc = np.asarray(payload.com, dtype=float)
            boxes[n - 1, 0] = np.minimum(boxes[n - 1, 0], pc - half)
            boxes[n - 1, 1] = np.maximum(boxes[n - 1, 1], pc + half)
        com_min, com_max = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        for k in range(n):
            if np.all(np.isfinite(boxes[k])):
                lo, hi = boxes[k, 0], boxes[k, 1]
                if np.all(np.isfinite(c0[k])):
                    lo, hi = np.minimum(lo, c0[k]), np.maximum(hi, c0[k])
                com_min[k], com_max[k] = lo - com_margin, hi + com_margin
            elif np.all(np.isfinite(c0[k])):
                com_min[k], com_max[k] = c0[k] - com_half_width, c0[k] + com_half_width
    elif com_box is not None:
        box = np.asarray(com_box, dtype=float)
        if box.shape != (n, 2, 3):
            raise ValueError(f"com_box must have shape ({n}, 2, 3) = [min, max] per body, got {box.shape}")
        com_min, com_max = box[:, 0].copy(), box[:, 1].copy()
    return PhysicalBounds(mass_min, mass_max, total, com_min, com_max)


def _resolve_bounds(robot, bounds) -> PhysicalBounds | None:
    if bounds is None or isinstance(bounds, PhysicalBounds):
        return bounds
    if isinstance(bounds, str) and bounds == "default":
        return physical_bounds(robot)
    if isinstance(bounds, dict):
        return physical_bounds(robot, **bounds)
    raise ValueError(f"bounds must be None, 'default', a dict of physical_bounds() options or a PhysicalBounds, "
                     f"got {bounds!r}")


def _bound_constraints(js: list, bounds: PhysicalBounds) -> list:
    """cvxpy constraints of ``bounds`` on the pseudo-inertia variables ``js`` (mass ``J[3, 3]``, ``h = J[:3, 3]``)."""
    cons = []
    n = len(js)
    for k, jm in enumerate(js):
        m = jm[3, 3]
        if bounds.mass_min is not None and np.isfinite(bounds.mass_min[k]):
            cons.append(m >= float(bounds.mass_min[k]))
        if bounds.mass_max is not None and np.isfinite(bounds.mass_max[k]):
            cons.append(m <= float(bounds.mass_max[k]))
        if bounds.com_min is not None and bounds.com_max is not None:
            for a in range(3):
                lo, hi = float(bounds.com_min[k, a]), float(bounds.com_max[k, a])
                if np.isfinite(lo):
                    cons.append(jm[a, 3] >= lo * m)
                if np.isfinite(hi):
                    cons.append(jm[a, 3] <= hi * m)
    if bounds.total_mass is not None:
        total = sum(js[k][3, 3] for k in range(n))
        cons += [total >= float(bounds.total_mass[0]), total <= float(bounds.total_mass[1])]
    return cons


def _lmi(acc: LeastSquaresData, base: BaseParameters, n: int, *, robot, layout: Layout, prior=None, weights=None,
         regularization: float = DEFAULT_REGULARIZATION, pd_margin: float = DEFAULT_PD_MARGIN,
         verbose: bool = False, bounds: PhysicalBounds | None = None, friction_regularization: float = 0.0,
         solver: str = DEFAULT_SOLVER, solver_options: dict | None = None, **_: object) -> dict:
    import cvxpy as cp

    if not regularization >= 0:
        raise ValueError(f"regularization must be >= 0, got {regularization}")
    if not friction_regularization >= 0:
        raise ValueError(f"friction_regularization must be >= 0, got {friction_regularization}")
    w = _weights(acc, base, n, weights, default="unit")
    m_rows = acc.rows * n
    # the weighted data term as ||R x - c||^2 + const, R (k x p), k <= p
    r_mat, c = acc.factor(w)
    scale = 1.0 / np.sqrt(m_rows)
    theta0 = _prior_vector(robot, layout, prior)

    js = [cp.Variable((4, 4), symmetric=True, name=f"J{k + 1}") for k in range(n)]
    other = cp.Variable(layout.p - layout.n_inertial, name="friction") if layout.p > layout.n_inertial else None
    parts = []
    for jm in js:
        sxx, syy, szz = jm[0, 0], jm[1, 1], jm[2, 2]
        parts += [jm[3, 3], jm[0, 3], jm[1, 3], jm[2, 3], syy + szz, -jm[0, 1], sxx + szz, -jm[0, 2], -jm[1, 2],
                  sxx + syy]
    theta = cp.hstack(parts + ([other] if other is not None else []))
    cons = [jm - pd_margin * np.eye(4) >> 0 for jm in js]
    if bounds is not None:
        cons += _bound_constraints(js, bounds)
    nonneg = layout.nonnegative()[layout.n_inertial:]
    if other is not None and nonneg.any():
        cons.append(other[np.flatnonzero(nonneg)] >= 0)
    objective = cp.sum_squares(scale * (r_mat @ theta - c))
    if regularization > 0:
        # friction coefficients are identifiable and their prior weakly informative: not regularised here
        reg = np.ones(layout.p)
        reg[layout.friction_slice] = 0.0
        sel = np.flatnonzero(reg)
        objective = objective + (regularization / m_rows) * cp.sum_squares(theta[sel] - theta0[sel])
    if friction_regularization > 0 and layout.n_friction:
        fs = layout.friction_slice
        objective = objective + (friction_regularization / m_rows) * cp.sum_squares(theta[fs] - theta0[fs])
    prob = cp.Problem(cp.Minimize(objective), cons)
    t0 = time.perf_counter()
    prob.solve(solver=solver, verbose=verbose, **(solver_options or {}))
    elapsed = time.perf_counter() - t0
    if prob.status not in ("optimal", "optimal_inaccurate") or theta.value is None:
        hint = " (the physical bounds may be infeasible together)" if bounds is not None else ""
        raise RuntimeError(f"LMI identification failed: {solver} status {prob.status!r}{hint}")
    x = np.asarray(theta.value, dtype=float)
    info = dict(solver=solver, status=prob.status, solve_time_s=elapsed, regularization=regularization,
                pd_margin=pd_margin, bounded=bounds is not None)
    if friction_regularization:
        info["friction_regularization"] = friction_regularization
    return dict(theta_base=base.combination @ x, theta_base_se=None, theta=x, weights=w, rss=acc.rss(x), info=info)
