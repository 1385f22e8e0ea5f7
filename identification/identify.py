"""Dynamic identification: OLS and WLS on the base parameters, physically consistent LMI on the standard ones.

Model (per sample, per joint, torques in Nm)::

    tau = Y(q, qd, qdd) theta_rb + F(qd) theta_f [+ diag(qdd) theta_ia] + noise

``theta_rb`` are the ``10 n`` standard inertial parameters (order of :mod:`identification.parameters`), ``theta_f``
the linear friction coefficients of the chosen model (:mod:`identification.friction`, ``[fv1, fc1, fo1, fv2, ...]``),
and optionally ``theta_ia`` the reflected rotor inertias [kg m^2] (``rotor_inertia=True``). The full parameter
vector is laid out in that order: ``[theta_rb | theta_f | theta_ia]`` (:class:`Layout`).

:func:`identify` is the entry point. The work is split by concern:

* :mod:`identification.least_squares`: the column layout and the least-squares data accumulated over chunks of
  samples (per-joint normal equations, :mod:`identification.normal_equations`; or a QR compression), never the
  whole regressor;
* :mod:`identification.ols`: ``ols`` and ``wls``; :mod:`identification.lmi`: ``lmi`` and its physical bounds;
* :mod:`identification.model`: the result, :class:`IdentifiedModel`, and :func:`relative_error_pct`;
* :mod:`identification.simulate` (simulated runs) and :mod:`benchmark.tools.prior_sweep` (the sweep that chose the
  LMI prior weight; measured tables in ``docs/identification.md``).

The names of those modules are re-exported here, so ``from identification.identify import ...`` keeps working.

Methods (:data:`METHODS`):

* ``ols``: ordinary least squares on the base parameters (:mod:`identification.base`).
  Standard errors ``sigma^2 (W_b^T W_b)^{-1}`` with ``sigma^2 = RSS / (N n - r)``.
* ``wls``: weighted least squares; rows of joint ``j`` weighted by ``1 / sigma_j``, with ``sigma_j`` either given
  (``weights``: per-joint noise std [Nm]) or estimated from the OLS residual, ``sigma_j^2 = RSS_j / (N - r / n)``
  (Gautier's per-joint estimate with the parameter count shared over joints). Standard errors
  ``(W_b^T Sigma^{-1} W_b)^{-1}``.
* ``lmi``: standard parameters by semidefinite programming (:mod:`identification.lmi`).

Friction models are named by :data:`identification.friction.FRICTION_MODELS`; polynomial ones (``cubic``) are
clamped to the training velocity range (:attr:`IdentifiedModel.friction_velocity_range`).

Stribeck friction is nonlinear: the rigid body is identified with viscous + Coulomb + offset columns, the Stribeck
curve is fitted per joint on the residual ``tau - Y theta_rb`` (:func:`identification.friction.fit_stribeck`), the
rigid body is re-identified on ``tau - tau_f`` (the same regressor products, new torque moments: one regressor pass)
and the curve refitted (``stribeck_iterations`` alternations). The curve is fitted on at most
``stribeck_max_samples`` samples (a strided subsample, :func:`identification.friction.stribeck_subsample`; its
residual is computed on those rows only), the rigid body on all of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from identification.friction import (
    STRIBECK_MAX_SAMPLES,
    fit_stribeck,
    friction_model,
    stribeck_subsample,
    stribeck_torque,
)
from identification.least_squares import (  # noqa: F401  (re-exported)
    ACCUMULATIONS,
    CompressedLS,
    Layout,
    LeastSquaresData,
    SampleCache,
    _check_arrays,
    accumulate,
    structural_base,
)
from identification.lmi import (  # noqa: F401  (re-exported)
    DEFAULT_COM_HALF_WIDTH,
    DEFAULT_COM_MARGIN,
    DEFAULT_MASS_FACTOR,
    DEFAULT_PD_MARGIN,
    DEFAULT_REGULARIZATION,
    DEFAULT_SOLVER,
    DEFAULT_TOTAL_MASS_TOL,
    PhysicalBounds,
    _lmi,
    _prior_vector,
    _resolve_bounds,
    physical_bounds,
)
from identification.model import IdentifiedModel, relative_error_pct  # noqa: F401  (re-exported)
from identification.normal_equations import (  # noqa: F401  (re-exported)
    DEFAULT_CHUNK,
    NormalEquations,
    accumulate_normal,
    regressor_product,
    torque_moments,
)
from identification.ols import _ols, _wls
from identification.regressor import DEFAULT_COULOMB_EPS
from identification.simulate import SWEEP_FRICTION, SWEEP_NOISE, perturbed_robot, simulate_run  # noqa: F401

#: method name -> estimator(acc, base, n, **kw) -> dict
METHODS: dict[str, Callable[..., dict]] = {"ols": _ols, "wls": _wls, "lmi": _lmi}


def identify(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, *, method: str = "lmi",
             friction: str | Sequence[str] = "viscous_coulomb", prior=None, weights=None, rotor_inertia: bool = False,
             coulomb_eps: float = DEFAULT_COULOMB_EPS, regularization: float = DEFAULT_REGULARIZATION,
             pd_margin: float = DEFAULT_PD_MARGIN, stribeck_iterations: int = 2, chunk: int = DEFAULT_CHUNK,
             verbose: bool = False, bounds: PhysicalBounds | str | dict | None = None,
             friction_regularization: float = 0.0, cache: SampleCache | None = None, accumulation: str = "normal",
             solver: str = DEFAULT_SOLVER, solver_options: dict | None = None,
             stribeck_max_samples: int | None = STRIBECK_MAX_SAMPLES) -> IdentifiedModel:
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

    ``stribeck_iterations``: alternations of the Stribeck curve fit and the rigid-body re-identification;
    ``stribeck_max_samples``: the curve is fitted on at most this many samples, a strided subsample
    (:func:`identification.friction.stribeck_subsample`; None: all samples; below it nothing changes, bit for bit),
    while the rigid body is identified and re-identified on every sample. Its measured effect on the result is in
    :func:`identification.friction.fit_stribeck` (at 1e6 samples: held-out torque changed by 1.4e-4 of its RMS);
    at 1e6 x 7 samples it takes the LMI + Stribeck identification to 0.38x the time and 0.56x the peak memory of
    the all-sample fit (``python -m benchmark.tools.perf --only scale``).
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
        res, acc, stribeck = _stribeck_alternation(robot, method, fm, layout, base, res, acc0, (q, qd, qdd, tau),
                                                   coulomb_eps=coulomb_eps, iterations=stribeck_iterations,
                                                   max_samples=stribeck_max_samples, chunk=chunk, kw=kw)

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


def _stribeck_alternation(robot, method: str, fm, layout: Layout, base, res: dict, acc0, samples: tuple, *,
                          coulomb_eps: float, iterations: int, max_samples: int | None, chunk: int,
                          kw: dict) -> tuple:
    """The Stribeck alternation of :func:`identify`: fit the curve to ``tau - rigid`` (on a strided subsample of
    at most ``max_samples`` rows), re-identify the rigid body on ``tau - tau_f`` (every row; same regressor, new
    torque moments of ``acc0``), ``iterations`` times (at least once). Returns ``(res, acc, stribeck)``."""
    q, qd, qdd, tau = samples
    n = robot.n
    stribeck = None
    acc = acc0
    sub = stribeck_subsample(q.shape[0], max_samples)
    fit_rows = (q, qd, qdd, tau) if sub.step == 1 else (q[sub], qd[sub], qdd[sub], tau[sub])  # views, no copy
    for _ in range(max(int(iterations), 1)):
        tmp = IdentifiedModel(robot, method, fm.name, layout, base, res["theta_base"], None, res["theta"],
                              np.zeros(n), res["weights"], q.shape[0])
        x_full = tmp.full_linear_params()
        # the residual tau - rigid, on the rows the curve is fitted on only (all of them up to
        # max_samples), in place
        rigid = regressor_product(robot, layout, x_full, *fit_rows[:3], chunk)
        rigid -= tmp.friction_torque(fit_rows[1])
        np.subtract(fit_rows[3], rigid, out=rigid)
        stribeck = fit_stribeck(fit_rows[1], rigid, coulomb_eps, init=stribeck, max_samples=None)
        del rigid
        # re-identify on tau - tau_f (same regressor, new torque moments); the linear friction columns absorb
        # what the curve leaves
        tau_s = stribeck_torque(qd, stribeck, coulomb_eps)
        np.subtract(tau, tau_s, out=tau_s)
        if isinstance(acc0, NormalEquations):
            acc = acc0.with_torque(torque_moments(robot, layout, q, qd, qdd, tau_s, chunk))
        else:
            acc = accumulate(robot, layout, q, qd, qdd, tau_s, chunk)
        del tau_s  # not held through the next curve fit
        res = METHODS[method](acc, base, n, **kw)
    return res, acc, stribeck

