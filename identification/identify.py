"""Dynamic identification: OLS and WLS on the base parameters, physically consistent LMI on the standard ones.

Model (per sample, per joint, torques in Nm)::

    tau = Y(q, qd, qdd) theta_rb + F(qd) theta_f [+ diag(qdd) theta_ia] + noise

``theta_rb`` are the ``10 n`` standard inertial parameters (order of :mod:`identification.parameters`), ``theta_f``
the linear friction coefficients of the chosen model (:mod:`identification.friction`, ``[fv1, fc1, fo1, fv2, ...]``),
and optionally ``theta_ia`` the reflected rotor inertias [kg m^2] (``rotor_inertia=True``). The full parameter
vector is laid out in that order: ``[theta_rb | theta_f | theta_ia]``.

Compression. The stacked regressor (``N n`` rows) is never held in memory: it is built in chunks of samples and
folded, joint by joint, into the triangular factor of a QR decomposition of ``[W_j | tau_j]``, giving per joint
``R_j`` (p x p), ``z_j = Q_j^T tau_j`` and the irreducible residual ``||tau_j||^2 - ||z_j||^2``. Every estimator
below works on these ``p x p`` factors; the residual of any ``theta`` on joint ``j`` is
``||R_j theta - z_j||^2 + rss0_j``. This is what makes the cvxpy problem small enough for Clarabel.

Methods (:data:`METHODS`):

* ``ols``: ordinary least squares on the base parameters (QR with pivoting, :mod:`identification.base`).
  Standard errors ``sigma^2 (W_b^T W_b)^{-1}`` with ``sigma^2 = RSS / (N n - r)``.
* ``wls``: weighted least squares; rows of joint ``j`` weighted by ``1 / sigma_j``, with ``sigma_j`` either given
  (``weights``: per-joint noise std [Nm]) or estimated from the OLS residual, ``sigma_j^2 = RSS_j / (N - r / n)``
  (Gautier's per-joint estimate with the parameter count shared over joints). Standard errors
  ``(W_b^T Sigma^{-1} W_b)^{-1}``.
* ``lmi``: standard parameters by semidefinite programming in cvxpy, solver Clarabel::

      minimise  sum_j w_j^2 ||W_j theta - tau_j||^2  +  lambda ||theta - theta_prior||^2
      s.t.      J_k(theta) - eps_pd I  PSD for every body k   (4x4 pseudo-inertia, Wensing, Kim, Slotine 2017)
                Coulomb and viscous coefficients >= 0, rotor inertias >= 0   (offsets free)
                [optional, ``bounds``: m_min,k <= m_k <= m_max,k;  M_lo <= sum_k m_k <= M_hi;
                 c_min,k m_k <= h_k <= c_max,k m_k  (COM c_k = h_k / m_k inside a box of body k's joint frame)]

  The first term is the (weighted) sum of squared torque residuals over all ``M = N n`` rows [Nm^2 with unit
  weights]; the second is a ridge (Gaussian prior, MAP) regulariser with ``lambda`` = ``regularization``
  (default :data:`DEFAULT_REGULARIZATION`, in Nm^2 per squared SI parameter unit; with unit weights and torque
  noise ``sigma`` it is a prior of standard deviation ``sigma / sqrt(lambda)`` on every parameter, e.g.
  0.05 kg / kg m / kg m^2 for ``sigma = 0.5`` Nm). Because the data term grows with ``M`` and the prior does not,
  the prior decides the directions the data cannot (the non-identifiable combinations of standard parameters) and
  fades from the identifiable ones as data accumulates. The solver sees the problem divided by ``M`` (same
  minimiser). The norm runs over the inertial parameters and rotor inertias only: friction coefficients are
  identifiable and their prior is weak, so they are not pulled unless ``friction_regularization`` (a lambda of
  their own, default 0) says so. ``theta_prior`` defaults to the robot's own nominal inertial parameters, its
  friction prior (``RobotModel.viscous`` / ``coulomb``, from URDF ``<dynamics>``; 0 for CURA6) and its nominal
  rotor inertia.
  ``eps_pd`` (default 1e-6) keeps every body strictly physical (mass > 0) despite solver tolerance.
  Measured on the UR10e (48,768 samples): lambda from 1e-3 to 1e3 changes the validation RMSE by < 0.2 % while the
  link masses move toward the URDF's; lambda = 0 fits the torques as well but gives link masses of 540 and 980 kg:
  the base parameters are identifiable, the standard ones are not.

  **Why lambda = 100** (:data:`DEFAULT_REGULARIZATION`): :func:`prior_weight_sweep` on simulated CURA6 runs (truth
  = nominal perturbed like the twin, masses +-15 %, COM +-2 cm, inertias +-25 %; prior = nominal; torque noise
  0.5/0.5/0.4/0.1/0.1/0.1 Nm; training 2 x 10 s of a random feasible 5-harmonic trajectory at 100 Hz with amplitude
  ``fill`` x the limits; held out: 3 other trajectories at full amplitude). Held-out relative error
  (:func:`relative_error_pct`) above the noise floor (the noise-free truth scores 1.548 %), mean of seeds 0-4,
  in percentage points::

      lambda      0      1     10     30    100    300   1000   1e4
      fill 1.0  0.008  0.008  0.008  0.008  0.008  0.007  0.007  0.076
      fill 0.5  0.058  0.052  0.046  0.042  0.036  0.032  0.047  0.332
      fill 0.3  0.213  0.184  0.152  0.134  0.122  0.141  0.250  0.759

  Well excited, lambda does not matter up to 1e3; weakly excited, the held-out error is lowest near lambda = 100
  (300 at fill 0.5), and 1e3 or more starts to bias the fit. Without a prior (lambda = 0) the largest link-mass
  error is 2,400-19,000 % (masses of hundreds of kg), at lambda >= 1 it is the truth's own 16 % deviation from
  the prior (masses are not identifiable one by one); the largest COM error falls from 0.21-0.37 m to 0.035 m at
  100. The best lambda grows with the noise variance (MAP: lambda = sigma^2 / sigma_prior^2): with 3x the noise it
  is >= 1e3 at fill 0.3. Physical ``bounds`` (:func:`physical_bounds`) leave these numbers unchanged for
  lambda >= 1e-2 and cap the lambda = 0 mass errors at the bounds.

**Physical bounds** (``bounds``, LMI only, none by default): per-body mass bounds, a total-mass bound and the COM of
each body inside a box of its joint frame (:class:`PhysicalBounds`); :func:`physical_bounds` gives the documented
defaults (mass x [0.5, 2] of the prior, total +-20 %, COM in the URDF collision/visual geometry box + 1 cm, else the
prior's COM +- 0.1 m). They keep the standard parameters plausible where the data and the prior leave them free
(weak excitation, lambda = 0): ``tests/test_lmi_bounds.py`` shows a last-link COM 1.9 m outside its box without
them and inside with them, at the same residual.

**Relative error**: :func:`relative_error_pct` = ``100 ||tau_pred - tau||_F / ||tau||_F`` [%] over all samples and
joints (:meth:`IdentifiedModel.relative_error`); :attr:`IdentifiedModel.residual_rms` is the per-joint RMS [Nm].

Friction models are named by :data:`identification.friction.FRICTION_MODELS`; polynomial ones (``cubic``) are
clamped to the training velocity range (:attr:`IdentifiedModel.friction_velocity_range`).

Stribeck friction is nonlinear: the rigid body is identified with viscous + Coulomb + offset columns, the Stribeck
curve is fitted per joint on the residual ``tau - Y theta_rb`` (:func:`identification.friction.fit_stribeck`), the
rigid body is re-identified on ``tau - tau_f`` and the curve refitted (``stribeck_iterations`` alternations).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from identification.base import BaseParameters, base_parameters_of_regressor, random_states
from identification.friction import (
    COULOMB_KINDS,
    FRICTION_MODELS,
    VISCOUS_KINDS,
    FrictionModel,
    JointFriction,
    fit_stribeck,
    friction_model,
    stribeck_torque,
)
from identification.normal_equations import (
    DEFAULT_CHUNK,
    NormalEquations,
    accumulate_normal,
    regressor_product,
    torque_moments,
)
from identification.parameters import N_INERTIAL, min_pseudo_inertia_eigs, parameter_names
from identification.regressor import DEFAULT_COULOMB_EPS, torque_regressor

DEFAULT_REGULARIZATION = 100.0  # lambda [Nm^2 per squared parameter unit], chosen by the sweep of the module docstring
DEFAULT_PD_MARGIN = 1e-6  # eps_pd: smallest allowed pseudo-inertia eigenvalue [kg m^2 / kg]


# --- layout and regressor ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Layout:
    """Column layout of the full parameter vector ``[theta_rb (10 n) | theta_f (n k) | theta_ia (n)?]``."""

    n: int
    friction: FrictionModel
    rotor_inertia: bool
    coulomb_eps: float

    @property
    def n_inertial(self) -> int:
        return N_INERTIAL * self.n

    @property
    def n_friction(self) -> int:
        return self.n * len(self.friction.kinds)

    @property
    def p(self) -> int:
        return self.n_inertial + self.n_friction + (self.n if self.rotor_inertia else 0)

    @property
    def friction_slice(self) -> slice:
        return slice(self.n_inertial, self.n_inertial + self.n_friction)

    @property
    def rotor_slice(self) -> slice:
        return slice(self.n_inertial + self.n_friction, self.p)

    def names(self) -> list[str]:
        out = parameter_names(self.n) + self.friction.names(self.n)
        if self.rotor_inertia:
            out += [f"ia{j + 1}" for j in range(self.n)]
        return out

    def joint_columns(self, j: int) -> np.ndarray:
        """Columns that can be non-zero in the rows of joint ``j`` (0-based): the inertial parameters of bodies
        ``j..n`` (the rigid-body rows are upper block-triangular), joint ``j``'s friction columns and rotor inertia."""
        k = len(self.friction.kinds)
        cols = [np.arange(N_INERTIAL * j, self.n_inertial), self.n_inertial + j * k + np.arange(k)]
        if self.rotor_inertia:
            cols.append(np.array([self.n_inertial + self.n_friction + j]))
        return np.concatenate(cols).astype(int)

    def nonnegative(self) -> np.ndarray:
        """Mask of the non-inertial coefficients constrained >= 0 (friction kinds, rotor inertias)."""
        mask = np.zeros(self.p, dtype=bool)
        mask[self.friction_slice] = self.friction.nonnegative(self.n)
        if self.rotor_inertia:
            mask[self.rotor_slice] = True
        return mask

    def regressor(self, robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                  velocity_range: np.ndarray | None = None) -> np.ndarray:
        """Full regressor (N, n, p) [Nm per parameter unit]; ``velocity_range`` (n, 2) [rad/s] clamps the polynomial
        friction columns (:mod:`identification.friction`)."""
        parts = [torque_regressor(robot, q, qd, qdd)]
        if self.n_friction:
            parts.append(self.friction.columns(qd, self.coulomb_eps, velocity_range))
        if self.rotor_inertia:
            qdd = np.atleast_2d(np.asarray(qdd, dtype=float))
            ia = np.zeros((qdd.shape[0], self.n, self.n))
            ia[:, np.arange(self.n), np.arange(self.n)] = qdd
            parts.append(ia)
        return np.concatenate(parts, axis=2)


def _check_arrays(robot, q, qd, qdd, tau=None) -> tuple[np.ndarray, ...]:
    n = robot.n
    out = []
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)):
        if x is None:
            continue
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != n:
            raise ValueError(f"{name} must have shape (N, {n}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            k = int(np.argwhere(~np.isfinite(x))[0, 0])
            raise ValueError(f"{name} holds a non-finite value at sample {k}")
        out.append(x)
    if len({x.shape for x in out}) != 1:
        raise ValueError(f"q, qd, qdd, tau must have equal shapes, got {[x.shape for x in out]}")
    if out[0].shape[0] == 0:
        raise ValueError("no samples given")
    return tuple(out)


class CompressedLS:
    """Per-joint QR compression of ``[W_j | tau_j]`` accumulated over chunks of rows (see the module docstring)."""

    def __init__(self, n: int, p: int) -> None:
        self.n, self.p = n, p
        self._r = [np.zeros((0, p + 1)) for _ in range(n)]
        self.rows = 0  # samples (rows per joint)

    def add(self, y: np.ndarray, tau: np.ndarray) -> None:
        """Fold a chunk: regressor ``y`` (N, n, p), torque ``tau`` (N, n)."""
        for j in range(self.n):
            a = np.vstack([self._r[j], np.column_stack([y[:, j, :], tau[:, j]])])
            self._r[j] = np.linalg.qr(a, mode="r")[: self.p + 1]
        self.rows += y.shape[0]

    def factors(self, j: int) -> tuple[np.ndarray, np.ndarray, float]:
        """``(R_j (p, p), z_j (p,), rss0_j)`` of joint ``j``."""
        ra = np.zeros((self.p + 1, self.p + 1))
        ra[: self._r[j].shape[0]] = self._r[j]
        return ra[: self.p, : self.p], ra[: self.p, self.p], float(ra[self.p, self.p] ** 2)

    def stacked(self, weights: np.ndarray, cols: np.ndarray | None = None,
                transform: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Weighted stacked factors ``(A, b)`` with ``||A x - b||^2 = sum_j w_j^2 ||W_j S x - tau_j||^2 - const``.

        ``cols`` selects columns (base parameters), ``transform`` S (p, q) maps a reduced vector to all columns.
        """
        a_list, b_list = [], []
        for j in range(self.n):
            r, z, _ = self.factors(j)
            if transform is not None:
                r = r @ transform
            if cols is not None:
                r = r[:, cols]
            a_list.append(weights[j] * r)
            b_list.append(weights[j] * z)
        return np.vstack(a_list), np.concatenate(b_list)

    def solve(self, weights: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted least squares on the columns ``cols``: ``(x, (W_c^T Omega W_c)^+)`` (QR, as lstsq)."""
        a, b = self.stacked(weights, cols=cols)
        x, *_ = np.linalg.lstsq(a, b, rcond=None)
        return x, np.linalg.pinv(a.T @ a)

    def factor(self, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R (p, p), c)`` with ``||R x - c||^2 = sum_j w_j^2 ||W_j x - tau_j||^2 - const`` (QR of the stack)."""
        a, b = self.stacked(weights)
        q_mat, r_mat = np.linalg.qr(a)
        return r_mat, q_mat.T @ b

    def condition(self, cols: np.ndarray) -> float:
        """Condition number of the stacked regressor on the columns ``cols`` (unit weights)."""
        return float(np.linalg.cond(self.stacked(np.ones(self.n), cols=cols)[0]))

    def rss(self, x: np.ndarray, cols: np.ndarray | None = None, transform: np.ndarray | None = None
            ) -> np.ndarray:
        """Residual sum of squares per joint (n,) [Nm^2] of parameters ``x`` (on ``cols`` / via ``transform``)."""
        out = np.zeros(self.n)
        for j in range(self.n):
            r, z, rss0 = self.factors(j)
            if transform is not None:
                r = r @ transform
            if cols is not None:
                r = r[:, cols]
            out[j] = float(np.sum((r @ x - z) ** 2) + rss0)
        return out


#: what the estimators take: per-joint normal equations (the default) or the QR compression (the reference)
LeastSquaresData = NormalEquations | CompressedLS
#: ``identify(accumulation=...)``: how the least-squares data is accumulated over the samples
ACCUMULATIONS = ("normal", "qr")


def accumulate(robot, layout: Layout, q, qd, qdd, tau, chunk: int = DEFAULT_CHUNK,
               extra: Callable[[slice], np.ndarray] | None = None, acc: CompressedLS | None = None
               ) -> CompressedLS:
    """Fold samples into a :class:`CompressedLS` (regressor built in chunks of ``chunk`` samples).

    ``extra(sl)`` may return additional columns (len(sl), n, e) appended after the layout's ``p`` columns.
    """
    acc_out = acc
    for s in range(0, q.shape[0], chunk):
        sl = slice(s, min(s + chunk, q.shape[0]))
        y = layout.regressor(robot, q[sl], qd[sl], qdd[sl])
        if extra is not None:
            y = np.concatenate([y, extra(sl)], axis=2)
        if acc_out is None:
            acc_out = CompressedLS(layout.n, y.shape[2])
        acc_out.add(y, tau[sl])
    assert acc_out is not None
    return acc_out


_BASE_CACHE: dict[tuple, BaseParameters] = {}


def structural_base(robot, layout: Layout, n_samples: int = 1000, seed: int = 0) -> BaseParameters:
    """Base parameters of the full layout from random states within the robot's limits (cached per kinematics)."""
    from identification.regressor import chain_of

    ch = chain_of(robot)
    key = (ch.rot.tobytes(), ch.pos.tobytes(), ch.axis.tobytes(), ch.gravity.tobytes(), robot.q_min.tobytes(),
           robot.q_max.tobytes(), robot.qd_max.tobytes(), robot.qdd_max.tobytes(), layout, n_samples, seed)
    if key not in _BASE_CACHE:
        q, qd, qdd = random_states(robot, n_samples, seed)
        w = layout.regressor(robot, q, qd, qdd).reshape(-1, layout.p)
        _BASE_CACHE[key] = base_parameters_of_regressor(w, layout.names())
    return _BASE_CACHE[key]


# --- result --------------------------------------------------------------------------------------------------------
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


# --- estimators ----------------------------------------------------------------------------------------------------
def _solve_base(acc: LeastSquaresData, base: BaseParameters, weights: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares on the base columns: ``(x, (W_b^T Omega W_b)^-1)``."""
    return acc.solve(weights, base.base_idx)


def _ols(acc: LeastSquaresData, base: BaseParameters, n: int, **_: object) -> dict:
    w = np.ones(n)
    x, cov_u = _solve_base(acc, base, w)
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows * n - base.rank, 1)
    sigma2 = rss.sum() / dof
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u) * sigma2), theta=None, weights=w, rss=rss)


def _noise_std(acc: LeastSquaresData, base: BaseParameters, n: int) -> np.ndarray:
    x, _ = _solve_base(acc, base, np.ones(n))
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows - base.rank / n, 1.0)
    return np.sqrt(np.maximum(rss / dof, 1e-300))


def _weights(acc: LeastSquaresData, base: BaseParameters, n: int, weights, default: str) -> np.ndarray:
    """Per-joint row weights ``1 / sigma_j`` from ``weights`` (noise std per joint [Nm]) or estimated/unit."""
    if weights is None:
        if default == "unit":
            return np.ones(n)
        return 1.0 / _noise_std(acc, base, n)
    sigma = np.broadcast_to(np.asarray(weights, dtype=float), (n,))
    if np.any(~(sigma > 0)):
        raise ValueError(f"weights are per-joint noise standard deviations [Nm] and must be > 0, got {sigma}")
    return 1.0 / sigma


def _wls(acc: LeastSquaresData, base: BaseParameters, n: int, weights=None, **_: object) -> dict:
    w = _weights(acc, base, n, weights, default="estimate")
    x, cov_u = _solve_base(acc, base, w)
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u)), theta=None, weights=w,
                rss=acc.rss(x, cols=base.base_idx))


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
         solver: str = "CLARABEL", solver_options: dict | None = None, **_: object) -> dict:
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


class SampleCache:
    """Normal equations of sample arrays per column layout, shared by :func:`identify` calls on the same arrays.

    Keyed by the identity of the robot and of the ``q, qd, qdd, tau`` arrays (references are kept, so an id is
    never reused while cached) and by the :class:`Layout`; pass one cache only with arrays that are not modified.
    """

    def __init__(self) -> None:
        self._store: dict[tuple, tuple] = {}

    def normal_equations(self, robot, layout: Layout, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                         tau: np.ndarray, chunk: int = DEFAULT_CHUNK) -> NormalEquations:
        key = (id(robot), layout, id(q), id(qd), id(qdd), id(tau))
        if key not in self._store:
            self._store[key] = (robot, q, qd, qdd, tau, accumulate_normal(robot, layout, q, qd, qdd, tau, chunk))
        return self._store[key][-1]


#: method name -> estimator(acc, base, n, **kw) -> dict
METHODS: dict[str, Callable[..., dict]] = {"ols": _ols, "wls": _wls, "lmi": _lmi}


def identify(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, *, method: str = "lmi",
             friction: str | Sequence[str] = "viscous_coulomb", prior=None, weights=None, rotor_inertia: bool = False,
             coulomb_eps: float = DEFAULT_COULOMB_EPS, regularization: float = DEFAULT_REGULARIZATION,
             pd_margin: float = DEFAULT_PD_MARGIN, stribeck_iterations: int = 2, chunk: int = DEFAULT_CHUNK,
             verbose: bool = False, bounds: PhysicalBounds | str | dict | None = None,
             friction_regularization: float = 0.0, cache: SampleCache | None = None, accumulation: str = "normal",
             solver: str = "CLARABEL", solver_options: dict | None = None) -> IdentifiedModel:
    """Identify a torque model of ``robot`` from samples (N, n): ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2],
    measured joint torque ``tau`` [Nm].

    ``method``: ``"ols"``, ``"wls"`` (base parameters) or ``"lmi"`` (physically consistent standard parameters);
    ``friction``: a name of :data:`identification.friction.FRICTION_MODELS` (or an alias, or a column-kind tuple,
    see :func:`identification.friction.friction_model`; ``"ia"`` in a tuple sets ``rotor_inertia``); ``prior``: the
    LMI regulariser's target (None: the robot's nominal parameters, friction prior and rotor inertia; a RobotModel;
    or a vector of ``10 n`` or ``p`` entries); ``weights``: per-joint noise standard deviations [Nm] (rows weighted
    by their inverse; WLS estimates them from the OLS residual when None); ``rotor_inertia``: add reflected rotor
    inertia columns ``qdd_j``; ``regularization``: lambda of the LMI regulariser (module docstring);
    ``friction_regularization``: the same for the friction coefficients toward the prior's (default 0: not pulled);
    ``pd_margin``: eps_pd; ``bounds`` (LMI only): physical bounds, None (none), ``"default"``
    (:func:`physical_bounds` of ``robot``), a dict of :func:`physical_bounds` options, or a :class:`PhysicalBounds`.

    Polynomial friction models (``cubic``) record the training velocity range per joint
    (:attr:`IdentifiedModel.friction_velocity_range`), which clamps their polynomial terms in every prediction.

    ``cache``: a :class:`SampleCache` shared by calls on the same sample arrays (e.g. every variant of one run), so
    that their normal equations are accumulated once per column layout. ``chunk``: samples per regressor chunk.
    ``accumulation``: ``"normal"`` (per-joint normal equations, :mod:`identification.normal_equations`) or
    ``"qr"`` (the QR compression :class:`CompressedLS`: slower, the reference of the tests). ``solver``,
    ``solver_options``: the cvxpy solver of the LMI and its keyword options (e.g. tolerances).
    """
    if method not in METHODS:
        raise ValueError(f"unknown identification method {method!r}; expected one of {sorted(METHODS)}")
    if accumulation not in ACCUMULATIONS:
        raise ValueError(f"unknown accumulation {accumulation!r}; expected one of {ACCUMULATIONS}")
    fm, rotor_from_spec = friction_model(friction)
    rotor_inertia = bool(rotor_inertia) or rotor_from_spec
    q, qd, qdd, tau = _check_arrays(robot, q, qd, qdd, tau)
    n = robot.n
    bnd = _resolve_bounds(robot if prior is None or not hasattr(prior, "params") else prior, bounds)
    if bnd is not None and method != "lmi":
        raise ValueError(f"physical bounds apply to method='lmi' only, not {method!r}")
    layout = Layout(n, fm, rotor_inertia, float(coulomb_eps))
    base = structural_base(robot, layout)
    kw = dict(robot=robot, layout=layout, prior=prior, weights=weights, regularization=regularization,
              pd_margin=pd_margin, verbose=verbose, bounds=bnd, friction_regularization=friction_regularization,
              solver=solver, solver_options=solver_options)

    if q.shape[0] * n < base.rank:
        raise ValueError(f"{q.shape[0]} samples x {n} joints < {base.rank} base parameters: too few samples")
    if accumulation == "normal":
        acc0 = acc = (cache or SampleCache()).normal_equations(robot, layout, q, qd, qdd, tau, chunk)
    else:
        acc0 = acc = accumulate(robot, layout, q, qd, qdd, tau, chunk)
    res = METHODS[method](acc, base, n, **kw)
    stribeck = None
    if fm.nonlinear:
        for _ in range(max(int(stribeck_iterations), 1)):
            tmp = IdentifiedModel(robot, method, fm.name, layout, base, res["theta_base"], None, res["theta"],
                                  np.zeros(n), res["weights"], q.shape[0])
            x_full = tmp.full_linear_params()
            rigid = regressor_product(robot, layout, x_full, q, qd, qdd, chunk) - tmp.friction_torque(qd)
            stribeck = fit_stribeck(qd, tau - rigid, coulomb_eps, init=stribeck)
            # re-identify on tau - tau_f (same regressor, new torque moments); the linear friction columns absorb
            # what the curve leaves
            tau_s = tau - stribeck_torque(qd, stribeck, coulomb_eps)
            if isinstance(acc0, NormalEquations):
                acc = acc0.with_torque(torque_moments(robot, layout, q, qd, qdd, tau_s, chunk))
            else:
                acc = accumulate(robot, layout, q, qd, qdd, tau_s, chunk)
            res = METHODS[method](acc, base, n, **kw)

    info = dict(res.get("info", {}))
    info["cond_base_regressor"] = acc.condition(base.base_idx)  # cond of the stacked base regressor W_b
    v_range = None
    if fm.polynomial:
        v_range = np.column_stack([qd.min(axis=0), qd.max(axis=0)])
        info["friction_velocity_range"] = v_range.tolist()
    model = IdentifiedModel(robot, method, fm.name, layout, base, res["theta_base"], res["theta_base_se"],
                            res["theta"], np.sqrt(res["rss"] / q.shape[0]), res["weights"], q.shape[0],
                            stribeck=stribeck, info=info, friction_velocity_range=v_range)
    return model


# --- metric --------------------------------------------------------------------------------------------------------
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


# --- prior-weight sweep on held-out data ----------------------------------------------------------------------------
SWEEP_NOISE = (0.5, 0.5, 0.4, 0.1, 0.1, 0.1)  # Nm per joint: torque noise of the sweep (UR10e at rest)
SWEEP_FRICTION = ((2.0, 2.0, 1.5, 0.5, 0.5, 0.3), (3.0, 3.0, 2.0, 1.0, 1.0, 0.5),
                  (0.2, -0.3, 0.1, 0.05, -0.05, 0.02))  # fv [Nm s/rad], fc [Nm], fo [Nm] per joint
SWEEP_LAMBDAS = (0.0, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)


def perturbed_robot(robot, seed: int = 0, mass_dev: float = 0.15, com_dev: float = 0.02,
                    inertia_dev: float = 0.25):
    """A physically consistent "true" arm off ``robot``'s nominal inertias: masses x (1 + U(+-mass_dev)), COM
    + U(+-com_dev) [m] per axis, inertias about the COM x (1 + U(+-inertia_dev)) (the CURA6 twin's deviations)."""
    from dataclasses import replace

    from identification.parameters import perturbed_model

    model = perturbed_model(robot.model, np.random.default_rng([seed, 7]), mass_dev, com_dev, inertia_dev)
    return replace(robot, model=model, name=f"{robot.name}_true")


def simulate_run(truth, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, noise: Sequence[float] = SWEEP_NOISE,
                 friction: Sequence[Sequence[float]] = SWEEP_FRICTION, seed: int = 0,
                 coulomb_eps: float = DEFAULT_COULOMB_EPS) -> np.ndarray:
    """Measured torque (N, n) [Nm] of ``truth`` on a trajectory: rigid body + viscous/Coulomb/offset friction
    (``friction`` = (fv, fc, fo) per joint) + Gaussian noise of std ``noise`` [Nm] per joint."""
    fv, fc, fo = (np.asarray(x, dtype=float) for x in friction)
    tau = truth.rnea(q, qd, qdd) + fv * qd + fc * np.tanh(qd / coulomb_eps) + fo
    return tau + np.asarray(noise, dtype=float) * np.random.default_rng(seed).standard_normal(tau.shape)


def prior_weight_sweep(lambdas: Sequence[float] = SWEEP_LAMBDAS, *, fill: float = 1.0, periods: float = 2.0,
                       rate_hz: float = 100.0, n_test: int = 3, seed: int = 0, bounds=None,
                       friction: str = "viscous_coulomb") -> list[dict]:
    """Held-out error of the LMI identification of CURA6 against its prior weight ``lambda`` (``regularization``).

    A simulated run: the truth is :func:`perturbed_robot` of the nominal :func:`identification.robot.cura6`, torque
    by :func:`simulate_run` (noise :data:`SWEEP_NOISE`). Training: ``periods`` periods of a random feasible 5-harmonic
    Fourier trajectory (10 s period, ``rate_hz``) scaled to ``fill`` of the largest amplitude the limits allow
    (``fill < 1``: weak excitation). Held out: ``n_test`` other random trajectories at full amplitude, one period
    each. The prior is the nominal CURA6 (never the truth). Per ``lambda``: train and held-out relative error
    :func:`relative_error_pct` [%], held-out RMSE per joint [Nm], the noise floor (the same error of the noise-free
    truth) [%], the largest link-mass error [%] and COM error [m] against the truth, and the solve time [s].

    The measured table (seeds 0-4) and the choice of :data:`DEFAULT_REGULARIZATION` it supports are in the module
    docstring; ``python -m identification.identify`` prints seed 0 (about 2 s on 2 cores).
    """
    from identification.excitation import random_feasible_trajectory
    from identification.robot import cura6

    nominal = cura6()
    truth = perturbed_robot(nominal, seed)
    rng = np.random.default_rng([seed, 11])

    def run(fill_: float, n_periods: float, k: int) -> tuple[np.ndarray, ...]:
        traj = random_feasible_trajectory(nominal, harmonics=5, rng=rng, fill=fill_)
        t = np.arange(int(n_periods * traj.period_s * rate_hz)) / rate_hz
        q, qd, qdd = traj.sample(t)
        return q, qd, qdd, simulate_run(truth, q, qd, qdd, seed=seed * 100 + k)

    train = run(fill, periods, 0)
    tests = [run(1.0, 1.0, k + 1) for k in range(n_test)]
    q_t, qd_t, qdd_t, tau_t = (np.concatenate([t[i] for t in tests]) for i in range(4))
    fv, fc, fo = (np.asarray(x, dtype=float) for x in SWEEP_FRICTION)
    clean = truth.rnea(q_t, qd_t, qdd_t) + fv * qd_t + fc * np.tanh(qd_t / DEFAULT_COULOMB_EPS) + fo
    floor = relative_error_pct(clean, tau_t)
    m_true = truth.params()[::N_INERTIAL]
    c_true = np.array([np.asarray(truth.model.inertias[j].lever) for j in range(1, truth.n + 1)])
    out = []
    for lam in lambdas:
        t0 = time.perf_counter()
        model = identify(nominal, *train, method="lmi", friction=friction, regularization=float(lam), bounds=bounds)
        elapsed = time.perf_counter() - t0
        theta = model.standard_params()
        m = theta[::N_INERTIAL]
        c = theta.reshape(-1, N_INERTIAL)[:, 1:4] / m[:, None]
        pred = model.predict(q_t, qd_t, qdd_t)
        out.append(dict(regularization=float(lam), train_rel_err_pct=model.relative_error(*train),
                        test_rel_err_pct=relative_error_pct(pred, tau_t), noise_floor_pct=floor,
                        test_rmse=np.sqrt(np.mean((pred - tau_t) ** 2, axis=0)).tolist(),
                        max_mass_err_pct=float(100 * np.max(np.abs(m / m_true - 1))),
                        max_com_err_m=float(np.max(np.linalg.norm(c - c_true, axis=1))), fit_s=elapsed))
    return out


def format_sweep(rows: Sequence[dict]) -> str:
    """The rows of :func:`prior_weight_sweep` as a text table."""
    lines = [f"{'lambda':>8} {'train %':>8} {'test %':>8} {'floor %':>8} {'mass err %':>10} {'COM err m':>9}"]
    for r in rows:
        lines.append(f"{r['regularization']:8.0e} {r['train_rel_err_pct']:8.3f} {r['test_rel_err_pct']:8.3f} "
                     f"{r['noise_floor_pct']:8.3f} {r['max_mass_err_pct']:10.1f} {r['max_com_err_m']:9.3f}")
    return "\n".join(lines)


if __name__ == "__main__":  # python -m identification.identify: the prior-weight sweep of the module docstring
    for fill_ in (1.0, 0.3):
        print(f"fill = {fill_} (training excitation amplitude; held out at full amplitude)")
        print(format_sweep(prior_weight_sweep(fill=fill_)))
