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

  The first term is the (weighted) sum of squared torque residuals over all ``M = N n`` rows [Nm^2 with unit
  weights]; the second is a ridge (Gaussian prior, MAP) regulariser with ``lambda`` = ``regularization``
  (default :data:`DEFAULT_REGULARIZATION`, in Nm^2 per squared SI parameter unit; with unit weights and torque
  noise ``sigma`` it is a prior of standard deviation ``sigma / sqrt(lambda)`` on every parameter, e.g.
  0.16 kg / kg m / kg m^2 for ``sigma = 0.5`` Nm). Because the data term grows with ``M`` and the prior does not,
  the prior decides the directions the data cannot (the non-identifiable combinations of standard parameters) and
  fades from the identifiable ones as data accumulates. The solver sees the problem divided by ``M`` (same
  minimiser). The norm runs over the inertial parameters and rotor inertias only: friction coefficients are
  identifiable and their prior (zero) says nothing, so they are not pulled. ``theta_prior`` defaults to the
  robot's own nominal inertial parameters and nominal rotor inertia (its friction entries are unused).
  ``eps_pd`` (default 1e-6) keeps every body strictly physical (mass > 0) despite solver tolerance.
  Measured on the UR10e (48,768 samples): lambda from 1e-3 to 1e3 changes the validation RMSE by < 0.2 % while the
  link masses move toward the URDF's; lambda = 0 fits the torques as well but gives link masses of 540 and 980 kg:
  the base parameters are identifiable, the standard ones are not.

Stribeck friction is nonlinear: the rigid body is identified with viscous + Coulomb + offset columns, the Stribeck
curve is fitted per joint on the residual ``tau - Y theta_rb`` (:func:`identification.friction.fit_stribeck`), the
rigid body is re-identified on ``tau - tau_f`` and the curve refitted (``stribeck_iterations`` alternations).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from identification.base import BaseParameters, base_parameters_of_regressor, random_states
from identification.friction import FrictionModel, fit_stribeck, get_friction_model, stribeck_torque
from identification.parameters import N_INERTIAL, min_pseudo_inertia_eigs, parameter_names
from identification.regressor import DEFAULT_COULOMB_EPS, torque_regressor

DEFAULT_REGULARIZATION = 10.0  # lambda [Nm^2 per squared parameter unit], see the module docstring
DEFAULT_PD_MARGIN = 1e-6  # eps_pd: smallest allowed pseudo-inertia eigenvalue [kg m^2 / kg]
DEFAULT_CHUNK = 4000  # samples per regressor chunk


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

    def nonnegative(self) -> np.ndarray:
        """Mask of the non-inertial coefficients constrained >= 0 (friction kinds, rotor inertias)."""
        mask = np.zeros(self.p, dtype=bool)
        mask[self.friction_slice] = self.friction.nonnegative(self.n)
        if self.rotor_inertia:
            mask[self.rotor_slice] = True
        return mask

    def regressor(self, robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Full regressor (N, n, p) [Nm per parameter unit]."""
        parts = [torque_regressor(robot, q, qd, qdd)]
        if self.n_friction:
            parts.append(self.friction.columns(qd, self.coulomb_eps))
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
            y = self.layout.regressor(self.robot, q[sl], qd[sl], qdd[sl])
            if cols is not None:
                y = y[:, :, cols]
            out[sl] = y @ x
        if self.stribeck is not None:
            out += stribeck_torque(qd, self.stribeck, self.layout.coulomb_eps)
        return out

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque alone (N, n) [Nm] at velocities ``qd`` [rad/s]."""
        qd = np.atleast_2d(np.asarray(qd, dtype=float))
        out = self.layout.friction.torque(qd, np.nan_to_num(self.friction_coeffs), self.layout.coulomb_eps)
        if self.stribeck is not None:
            out += stribeck_torque(qd, self.stribeck, self.layout.coulomb_eps)
        return out

    def standard_params(self) -> np.ndarray:
        """Standard inertial parameters (10 n,); only the LMI method identifies them."""
        if self.theta is None:
            raise ValueError(f"method {self.method!r} identifies base parameters only; use method='lmi' for "
                             "standard (physically consistent) parameters")
        return self.theta[: self.layout.n_inertial].copy()

    def identified_robot(self):
        """The robot model with the identified standard inertial parameters (LMI only)."""
        return self.robot.with_params(self.standard_params(), name=f"{self.robot.name}_identified")

    def to_urdf(self, path: str | os.PathLike | None = None) -> str:
        """URDF text of the identified robot (LMI only), written to ``path`` if given."""
        return self.identified_robot().to_urdf(path)

    def min_pseudo_inertia_eigs(self) -> np.ndarray:
        """Smallest pseudo-inertia eigenvalue per body (LMI only); all >= 0 means physically consistent."""
        return min_pseudo_inertia_eigs(self.standard_params(), self.layout.n)

    def summary(self) -> str:
        rms = " ".join(f"{x:.3g}" for x in self.residual_rms)
        return (f"{self.method.upper()} + {self.friction}: {self.base.rank} base parameters, {self.n_samples} samples,"
                f" residual RMS per joint [Nm]: {rms}")


# --- estimators ----------------------------------------------------------------------------------------------------
def _solve_base(acc: CompressedLS, base: BaseParameters, weights: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    a, b = acc.stacked(weights, cols=base.base_idx)
    x, *_ = np.linalg.lstsq(a, b, rcond=None)
    cov_unscaled = np.linalg.pinv(a.T @ a)
    return x, cov_unscaled


def _ols(acc: CompressedLS, base: BaseParameters, n: int, **_: object) -> dict:
    w = np.ones(n)
    x, cov_u = _solve_base(acc, base, w)
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows * n - base.rank, 1)
    sigma2 = rss.sum() / dof
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u) * sigma2), theta=None, weights=w, rss=rss)


def _noise_std(acc: CompressedLS, base: BaseParameters, n: int) -> np.ndarray:
    x, _ = _solve_base(acc, base, np.ones(n))
    rss = acc.rss(x, cols=base.base_idx)
    dof = max(acc.rows - base.rank / n, 1.0)
    return np.sqrt(np.maximum(rss / dof, 1e-300))


def _weights(acc: CompressedLS, base: BaseParameters, n: int, weights, default: str) -> np.ndarray:
    """Per-joint row weights ``1 / sigma_j`` from ``weights`` (noise std per joint [Nm]) or estimated/unit."""
    if weights is None:
        if default == "unit":
            return np.ones(n)
        return 1.0 / _noise_std(acc, base, n)
    sigma = np.broadcast_to(np.asarray(weights, dtype=float), (n,))
    if np.any(~(sigma > 0)):
        raise ValueError(f"weights are per-joint noise standard deviations [Nm] and must be > 0, got {sigma}")
    return 1.0 / sigma


def _wls(acc: CompressedLS, base: BaseParameters, n: int, weights=None, **_: object) -> dict:
    w = _weights(acc, base, n, weights, default="estimate")
    x, cov_u = _solve_base(acc, base, w)
    return dict(theta_base=x, theta_base_se=np.sqrt(np.diag(cov_u)), theta=None, weights=w,
                rss=acc.rss(x, cols=base.base_idx))


def _prior_vector(robot, layout: Layout, prior) -> np.ndarray:
    """Prior parameter vector (p,) from None / a RobotModel / an array of 10 n or p entries."""
    if prior is None or hasattr(prior, "params"):
        src = robot if prior is None else prior
        out = np.zeros(layout.p)
        out[: layout.n_inertial] = src.params()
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


def _lmi(acc: CompressedLS, base: BaseParameters, n: int, *, robot, layout: Layout, prior=None, weights=None,
         regularization: float = DEFAULT_REGULARIZATION, pd_margin: float = DEFAULT_PD_MARGIN,
         verbose: bool = False, **_: object) -> dict:
    import cvxpy as cp

    if not regularization >= 0:
        raise ValueError(f"regularization must be >= 0, got {regularization}")
    w = _weights(acc, base, n, weights, default="unit")
    a, b = acc.stacked(w)
    m_rows = acc.rows * n
    # second compression: ||A x - b||^2 = ||R x - c||^2 + const, R (p x p)
    q_mat, r_mat = np.linalg.qr(a)
    c = q_mat.T @ b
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
    nonneg = layout.nonnegative()[layout.n_inertial:]
    if other is not None and nonneg.any():
        cons.append(other[np.flatnonzero(nonneg)] >= 0)
    objective = cp.sum_squares(scale * (r_mat @ theta - c))
    if regularization > 0:
        # friction coefficients are identifiable and their prior (0) uninformative: they are not regularised
        reg = np.ones(layout.p)
        reg[layout.friction_slice] = 0.0
        sel = np.flatnonzero(reg)
        objective = objective + (regularization / m_rows) * cp.sum_squares(theta[sel] - theta0[sel])
    prob = cp.Problem(cp.Minimize(objective), cons)
    t0 = time.perf_counter()
    prob.solve(solver=cp.CLARABEL, verbose=verbose)
    elapsed = time.perf_counter() - t0
    if prob.status not in ("optimal", "optimal_inaccurate") or theta.value is None:
        raise RuntimeError(f"LMI identification failed: Clarabel status {prob.status!r}")
    x = np.asarray(theta.value, dtype=float)
    return dict(theta_base=base.combination @ x, theta_base_se=None, theta=x, weights=w, rss=acc.rss(x),
                info=dict(solver="CLARABEL", status=prob.status, solve_time_s=elapsed,
                          regularization=regularization, pd_margin=pd_margin))


#: method name -> estimator(acc, base, n, **kw) -> dict
METHODS: dict[str, Callable[..., dict]] = {"ols": _ols, "wls": _wls, "lmi": _lmi}


def identify(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, *, method: str = "lmi",
             friction: str = "viscous_coulomb", prior=None, weights=None, rotor_inertia: bool = False,
             coulomb_eps: float = DEFAULT_COULOMB_EPS, regularization: float = DEFAULT_REGULARIZATION,
             pd_margin: float = DEFAULT_PD_MARGIN, stribeck_iterations: int = 2, chunk: int = DEFAULT_CHUNK,
             verbose: bool = False) -> IdentifiedModel:
    """Identify a torque model of ``robot`` from samples (N, n): ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2],
    measured joint torque ``tau`` [Nm].

    ``method``: ``"ols"``, ``"wls"`` (base parameters) or ``"lmi"`` (physically consistent standard parameters);
    ``friction``: a name of :data:`identification.friction.FRICTION_MODELS`; ``prior``: the LMI regulariser's target
    (None: the robot's nominal parameters; a RobotModel; or a vector of ``10 n`` or ``p`` entries);
    ``weights``: per-joint noise standard deviations [Nm] (rows weighted by their inverse; WLS estimates them from
    the OLS residual when None); ``rotor_inertia``: add reflected rotor inertia columns ``qdd_j``;
    ``regularization``: lambda of the LMI regulariser (module docstring); ``pd_margin``: eps_pd.
    """
    if method not in METHODS:
        raise ValueError(f"unknown identification method {method!r}; expected one of {sorted(METHODS)}")
    fm = get_friction_model(friction)
    q, qd, qdd, tau = _check_arrays(robot, q, qd, qdd, tau)
    n = robot.n
    layout = Layout(n, fm, bool(rotor_inertia), float(coulomb_eps))
    base = structural_base(robot, layout)
    kw = dict(robot=robot, layout=layout, prior=prior, weights=weights, regularization=regularization,
              pd_margin=pd_margin, verbose=verbose)

    acc = accumulate(robot, layout, q, qd, qdd, tau, chunk)
    if acc.rows * n < base.rank:
        raise ValueError(f"{acc.rows} samples x {n} joints < {base.rank} base parameters: too few samples")
    res = METHODS[method](acc, base, n, **kw)
    stribeck = None
    if fm.nonlinear:
        for _ in range(max(int(stribeck_iterations), 1)):
            tmp = IdentifiedModel(robot, method, friction, layout, base, res["theta_base"], None, res["theta"],
                                  np.zeros(n), res["weights"], q.shape[0], stribeck=stribeck)
            rigid = tmp.predict(q, qd, qdd, chunk) - tmp.friction_torque(qd)
            stribeck = fit_stribeck(qd, tau - rigid, coulomb_eps, init=stribeck)
            # re-identify on tau - tau_f; the linear friction columns absorb what the curve leaves
            acc = accumulate(robot, layout, q, qd, qdd, tau - stribeck_torque(qd, stribeck, coulomb_eps), chunk)
            res = METHODS[method](acc, base, n, **kw)

    a_base, _ = acc.stacked(np.ones(n), cols=base.base_idx)
    info = dict(res.get("info", {}))
    info["cond_base_regressor"] = float(np.linalg.cond(a_base))  # cond of the stacked base regressor W_b
    model = IdentifiedModel(robot, method, friction, layout, base, res["theta_base"], res["theta_base_se"],
                            res["theta"], np.sqrt(res["rss"] / q.shape[0]), res["weights"], q.shape[0],
                            stribeck=stribeck, info=info)
    return model
