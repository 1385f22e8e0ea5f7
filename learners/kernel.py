"""Kernel regressors on feature arrays: a sparse Gaussian process and random-Fourier-features ridge.

Both learn ``Y (N, n) = f(X (N, d))`` with one independent model per output column (per joint) and standardise
``X`` and ``Y`` on the training data; the GP also gives a predictive standard deviation in the units of ``Y``.
They know nothing of windows or tasks; :class:`KernelPredictor` (end of the module) is their window predictor, the
residual learner of the compositions ``gp_residual``, ``rff_residual`` and ``gp`` (:mod:`learners.residual`).

* :class:`SparseGP`: SGPR (Titsias 2009, the collapsed variational bound), ARD squared-exponential kernel
  ``s^2 exp(-|(x - x') / l|^2 / 2)`` per output. Kernel hyperparameters (``l`` per input, ``s``, noise) and the
  ``n_inducing`` inducing inputs are fitted by maximising the bound with GPyTorch (``InducingPointKernel`` +
  ``ExactMarginalLogLikelihood``: the bound's trace term is GPyTorch's added loss) on ``hyper_samples`` random
  training rows, Adam for ``iterations`` steps. The posterior is then computed in closed form (float64 numpy) over
  up to ``max_samples`` training rows with those hyperparameters and inducing inputs: with ``Kuu = L L^T``,
  ``A = L^-1 Kuf / sigma``, ``B = I + A A^T = L_B L_B^T`` and ``c = L_B^-1 A y / sigma``, the prediction at ``x*``
  is ``mean = (L_B^-1 L^-1 k_u*)^T c`` and
  ``var = k** - |L^-1 k_u*|^2 + |L_B^-1 L^-1 k_u*|^2 + sigma^2`` (the noisy predictive variance). Stored state:
  the inducing inputs, ``L``, ``L_B``, ``c`` and the hyperparameters (no training data), ``O(m^2)`` per output.
* :class:`RandomFeatures`: ``D`` random Fourier features ``sqrt(2/D) cos(x W / l + b)`` (``W`` standard normal,
  an isotropic RBF kernel of bandwidth ``l`` on the standardised inputs) and ridge regression in closed form
  (one eigendecomposition of ``Phi^T Phi`` per bandwidth). Bandwidth (multiples of ``sqrt(d)``) and ridge weight
  (multiples of ``N``) are chosen per output on the validation rows. Stored state: ``W``, ``b`` and ``D``
  coefficients per output.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners.base import Predictor
from learners.windows import WindowSet, is_forecast


def _standardise(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = a.mean(axis=0)
    std = a.std(axis=0)
    return mean, np.where(std > 1e-12, std, 1.0)


def _check_xy(x: np.ndarray, y: np.ndarray | None, who: str, d: int | None = None) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"{who}: expected X of shape (N, d), got {x.shape}")
    if d is not None and x.shape[1] != d:
        raise ValueError(f"{who}: was fitted on {d} input features, got X of shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{who}: X contains non-finite values")
    if y is not None:
        if y.ndim != 2 or y.shape[0] != x.shape[0]:
            raise ValueError(f"{who}: expected Y of shape ({x.shape[0]}, n), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ValueError(f"{who}: Y contains non-finite values")
    return x


def ard_rbf(a: np.ndarray, b: np.ndarray, lengthscale: np.ndarray, outputscale: float) -> np.ndarray:
    """ARD squared-exponential kernel matrix ``(len(a), len(b))``."""
    a = a / lengthscale
    b = b / lengthscale
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return outputscale * np.exp(-0.5 * np.maximum(d2, 0.0))


class SparseGP:
    """Sparse GP regression (SGPR), one per output column; see the module docstring.

    ``n_inducing``: inducing inputs per output; ``hyper_samples``: training rows for the hyperparameter fit;
    ``iterations``, ``lr``: Adam on the negative bound; ``max_samples``: training rows of the closed-form posterior
    (None: all); ``seed``: subsets and initial inducing inputs.
    """

    def __init__(self, *, n_inducing: int = 256, hyper_samples: int = 3000, iterations: int = 150, lr: float = 0.05,
                 max_samples: int | None = 60000, seed: int = 0) -> None:
        self.n_inducing = n_inducing
        self.hyper_samples = hyper_samples
        self.iterations = iterations
        self.lr = lr
        self.max_samples = max_samples
        self.seed = seed

    def fit(self, x: np.ndarray, y: np.ndarray) -> SparseGP:
        """Fit on ``x`` (N, d) and ``y`` (N, n) [units of y]."""
        import torch

        x = _check_xy(x, y, "SparseGP")
        y = np.asarray(y, dtype=np.float64)
        rng = np.random.default_rng(self.seed)
        self.x_mean_, self.x_std_ = _standardise(x)
        self.y_mean_, self.y_std_ = _standardise(y)
        xs = (x - self.x_mean_) / self.x_std_
        ys = (y - self.y_mean_) / self.y_std_
        n, d = xs.shape
        hyp = rng.choice(n, size=min(n, self.hyper_samples), replace=False)
        post = np.arange(n) if self.max_samples is None or n <= self.max_samples else \
            np.sort(rng.choice(n, size=self.max_samples, replace=False))
        m = min(self.n_inducing, hyp.size)
        self.n_inputs_ = d
        self.lengthscale_ = np.empty((y.shape[1], d))
        self.outputscale_ = np.empty(y.shape[1])
        self.noise_ = np.empty(y.shape[1])
        self.inducing_ = np.empty((y.shape[1], m, d))
        self.chol_uu_ = np.empty((y.shape[1], m, m))
        self.chol_b_ = np.empty((y.shape[1], m, m))
        self.c_ = np.empty((y.shape[1], m))
        self.bound_ = np.empty(y.shape[1])
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            for j in range(y.shape[1]):
                z0 = xs[rng.choice(hyp, size=m, replace=False)]
                ls, os_, noise, z, bound = _fit_hyper(xs[hyp], ys[hyp, j], z0, self.iterations, self.lr)
                self.lengthscale_[j], self.outputscale_[j], self.noise_[j], self.inducing_[j] = ls, os_, noise, z
                self.bound_[j] = bound
                self.chol_uu_[j], self.chol_b_[j], self.c_[j] = _posterior(xs[post], ys[post, j], z, ls, os_, noise)
        return self

    def predict(self, x: np.ndarray, return_std: bool = False, chunk: int = 8192):
        """Predictive mean (N, n) [units of y]; with ``return_std`` also the predictive std (N, n) (noise
        included)."""
        from scipy.linalg import solve_triangular

        if not hasattr(self, "c_"):
            raise ValueError("SparseGP is not fitted: call fit(X, Y) first")
        x = _check_xy(x, None, "SparseGP", self.n_inputs_)
        xs = (x - self.x_mean_) / self.x_std_
        k = self.c_.shape[0]
        mean = np.empty((len(xs), k))
        var = np.empty((len(xs), k))
        for s in range(0, len(xs), chunk):
            xc = xs[s:s + chunk]
            for j in range(k):
                kus = ard_rbf(self.inducing_[j], xc, self.lengthscale_[j], self.outputscale_[j])
                t1 = solve_triangular(self.chol_uu_[j], kus, lower=True)
                t2 = solve_triangular(self.chol_b_[j], t1, lower=True)
                mean[s:s + len(xc), j] = t2.T @ self.c_[j]
                var[s:s + len(xc), j] = (self.outputscale_[j] - (t1 * t1).sum(0) + (t2 * t2).sum(0)
                                         + self.noise_[j])
        out = mean * self.y_std_ + self.y_mean_
        if not return_std:
            return out
        return out, np.sqrt(np.maximum(var, 1e-12)) * self.y_std_

    _STATE = ("x_mean_", "x_std_", "y_mean_", "y_std_", "n_inputs_", "lengthscale_", "outputscale_", "noise_",
              "inducing_", "chol_uu_", "chol_b_", "c_", "bound_")

    def get_state(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._STATE}

    def set_state(self, state: dict[str, Any]) -> SparseGP:
        for k in self._STATE:
            setattr(self, k, state[k])
        return self


def _fit_hyper(x: np.ndarray, y: np.ndarray, z0: np.ndarray, iterations: int, lr: float):
    """SGPR hyperparameters of one output by GPyTorch (standardised data); returns lengthscale (d,), outputscale,
    noise variance, inducing inputs (m, d) and the final bound per sample."""
    import gpytorch
    import torch

    xt = torch.as_tensor(x, dtype=torch.float64)
    yt = torch.as_tensor(y, dtype=torch.float64)
    d = x.shape[1]

    class _SGPR(gpytorch.models.ExactGP):
        def __init__(self, lik):
            super().__init__(xt, yt, lik)
            self.mean_module = gpytorch.means.ZeroMean()
            base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=d))
            base.base_kernel.lengthscale = np.sqrt(d)
            base.outputscale = 1.0
            self.covar_module = gpytorch.kernels.InducingPointKernel(
                base, inducing_points=torch.as_tensor(z0, dtype=torch.float64).clone(), likelihood=lik)

        def forward(self, a):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(a), self.covar_module(a))

    lik = gpytorch.likelihoods.GaussianLikelihood().double()
    lik.noise = 0.1
    model = _SGPR(lik).double()
    model.train()
    lik.train()
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    loss = torch.tensor(float("nan"))
    with gpytorch.settings.cholesky_jitter(1e-6):
        for _ in range(iterations):
            opt.zero_grad()
            loss = -mll(model(xt), yt)
            loss.backward()
            opt.step()
    base = model.covar_module.base_kernel
    return (base.base_kernel.lengthscale.detach().numpy().reshape(-1).copy(), float(base.outputscale.detach()),
            float(lik.noise.detach()), model.covar_module.inducing_points.detach().numpy().copy(),
            -float(loss.detach()))


def _posterior(x: np.ndarray, y: np.ndarray, z: np.ndarray, ls: np.ndarray, os_: float, noise: float,
               chunk: int = 8192):
    """Closed-form SGPR posterior (module docstring): ``L``, ``L_B``, ``c``."""
    from scipy.linalg import cholesky, solve_triangular

    m = z.shape[0]
    kuu = ard_rbf(z, z, ls, os_)
    jitter = 1e-6 * os_
    lu = cholesky(kuu + jitter * np.eye(m), lower=True)
    aat = np.zeros((m, m))
    ay = np.zeros(m)
    sigma = np.sqrt(noise)
    for s in range(0, len(x), chunk):
        a = solve_triangular(lu, ard_rbf(z, x[s:s + chunk], ls, os_), lower=True) / sigma
        aat += a @ a.T
        ay += a @ y[s:s + chunk]
    lb = cholesky(np.eye(m) + aat, lower=True)
    c = solve_triangular(lb, ay, lower=True) / sigma
    return lu, lb, c


class RandomFeatures:
    """Random-Fourier-features ridge, one output per column; see the module docstring.

    ``n_features``: D; ``bandwidths``: candidate ``l / sqrt(d)``; ``alphas``: candidate ``lambda / N``; ``seed``:
    the random features. ``fit(x, y, x_val, y_val)`` chooses per output on the validation rows (without them: the
    last 20 % of the training rows). No predictive std.
    """

    def __init__(self, *, n_features: int = 1000, bandwidths: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0),
                 alphas: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0), seed: int = 0) -> None:
        self.n_features = n_features
        self.bandwidths = bandwidths
        self.alphas = alphas
        self.seed = seed

    def _phi(self, xs: np.ndarray, bw: float) -> np.ndarray:
        d = xs.shape[1]
        return np.sqrt(2.0 / self.n_features) * np.cos(xs @ self.w_ / (bw * np.sqrt(d)) + self.b_)

    def fit(self, x: np.ndarray, y: np.ndarray, x_val: np.ndarray | None = None,
            y_val: np.ndarray | None = None) -> RandomFeatures:
        x = _check_xy(x, y, "RandomFeatures")
        y = np.asarray(y, dtype=np.float64)
        if x_val is None:
            n_val = max(1, int(round(0.2 * len(x))))
            x, x_val, y, y_val = x[:-n_val], x[-n_val:], y[:-n_val], y[-n_val:]
        x_val = _check_xy(x_val, np.asarray(y_val), "RandomFeatures (validation)", x.shape[1])
        y_val = np.asarray(y_val, dtype=np.float64)
        rng = np.random.default_rng(self.seed)
        self.x_mean_, self.x_std_ = _standardise(x)
        self.y_mean_, self.y_std_ = _standardise(y)
        xs = (x - self.x_mean_) / self.x_std_
        xv = (x_val - self.x_mean_) / self.x_std_
        ys = (y - self.y_mean_) / self.y_std_
        yv = (y_val - self.y_mean_) / self.y_std_
        n, d = xs.shape
        self.n_inputs_ = d
        self.w_ = rng.standard_normal((d, self.n_features))
        self.b_ = rng.uniform(0.0, 2.0 * np.pi, self.n_features)
        k = y.shape[1]
        best = np.full(k, np.inf)
        self.bandwidth_ = np.zeros(k)
        self.alpha_ = np.zeros(k)
        self.coef_ = np.zeros((k, self.n_features))
        for bw in self.bandwidths:
            g = np.zeros((self.n_features, self.n_features))
            h = np.zeros((self.n_features, k))
            for s in range(0, n, 8192):
                p = self._phi(xs[s:s + 8192], bw)
                g += p.T @ p
                h += p.T @ ys[s:s + 8192]
            e, v = np.linalg.eigh(g)
            e = np.maximum(e, 0.0)
            pv = self._phi(xv, bw) @ v
            vh = v.T @ h
            for a in self.alphas:
                lam = a * n
                coef_v = vh / (e + lam)[:, None]  # coefficients in the eigenbasis
                mse = ((pv @ coef_v - yv) ** 2).mean(0)
                for j in np.flatnonzero(mse < best):
                    best[j] = mse[j]
                    self.bandwidth_[j], self.alpha_[j] = bw, a
                    self.coef_[j] = v @ coef_v[:, j]
        self.val_mse_ = best * self.y_std_ ** 2
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Prediction (N, n) [units of y]."""
        if not hasattr(self, "coef_"):
            raise ValueError("RandomFeatures is not fitted: call fit(X, Y) first")
        x = _check_xy(x, None, "RandomFeatures", self.n_inputs_)
        xs = (x - self.x_mean_) / self.x_std_
        mean = np.empty((len(xs), self.coef_.shape[0]))
        for bw in np.unique(self.bandwidth_):
            js = np.flatnonzero(self.bandwidth_ == bw)
            for s in range(0, len(xs), 8192):
                mean[s:s + 8192, js] = self._phi(xs[s:s + 8192], float(bw)) @ self.coef_[js].T
        return mean * self.y_std_ + self.y_mean_

    _STATE = ("x_mean_", "x_std_", "y_mean_", "y_std_", "n_inputs_", "w_", "b_", "bandwidth_", "alpha_", "coef_",
              "val_mse_")

    def get_state(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._STATE}

    def set_state(self, state: dict[str, Any]) -> RandomFeatures:
        for k in self._STATE:
            setattr(self, k, state[k])
        return self


# --- the window predictor of both kernels ---------------------------------------------------------------------------
KERNELS = ("gp", "rff")
FEATURES = ("state", "history", "physics")
#: velocity scale of the smooth Coulomb sign feature tanh(qd / QD_SIGN) [rad/s]
QD_SIGN = 0.02


def features(ws: WindowSet, kind: str = "state", cls: np.ndarray | None = None) -> np.ndarray:
    """Inputs of the kernel learners ``(B, F)``, from the window only (every predictor sees the information set of
    its task; the kinematics are those of the window's last row: ``t+1`` in inverse dynamics and
    ``forecast_planned``, ``t`` in the causal forecast):

    * ``"state"``: ``sin q, cos q, qd, qdd, tanh(qd / QD_SIGN)`` per joint (5 n); forecast tasks add the measured
      ``tau(t)`` and ``tau(t) - tau(t-1)`` (7 n).
    * ``"history"``: ``"state"`` + per joint the window's mean velocity (a filtered past velocity) and the velocity
      at the window's first row (the motion history the window holds) (+ 2 n).
    * ``"physics"``: ``"history"`` + per joint the identified model's torque ``cls`` [Nm] (B, n) at the last row
      and ``|cls| tanh(qd / QD_SIGN)`` (a load-dependent friction term, as in harmonic drives) (+ 2 n).
    """
    if kind not in FEATURES:
        raise ValueError(f"features must be one of {FEATURES}, got {kind!r}")
    if kind == "physics" and cls is None:
        raise ValueError("features='physics' needs the identified model's torque: a composition with "
                         "mean='physics' hands it over (WindowSet.prior)")
    n = ws.n_joints
    last = np.asarray(ws.x[:, -1], dtype=np.float64)
    q, qd, qdd = last[:, :n], last[:, n:2 * n], last[:, 2 * n:3 * n]
    cols = [np.sin(q), np.cos(q), qd, qdd, np.tanh(qd / QD_SIGN)]
    if is_forecast(ws.task):
        tau = last[:, 3 * n:4 * n]
        cols += [tau, tau - np.asarray(ws.x[:, -2, 3 * n:4 * n], dtype=np.float64)]
    if kind in ("history", "physics"):
        qd_all = np.asarray(ws.x[:, :, n:2 * n], dtype=np.float64)
        cols += [qd_all.mean(axis=1), qd_all[:, 0]]
    if kind == "physics":
        cols += [cls, np.abs(cls) * np.tanh(qd / QD_SIGN)]
    return np.concatenate(cols, axis=1)


class KernelPredictor(Predictor):
    """A kernel model of the window's target [Nm] on :func:`features`: ``kernel="gp"`` a :class:`SparseGP`
    (``n_inducing``, ``hyper_samples``, ``iterations``), ``kernel="rff"`` a :class:`RandomFeatures` ridge
    (``n_features``; bandwidth and ridge weight chosen on the validation windows). ``max_fit_samples``: training
    windows it is fitted on (a fixed random subset drawn with ``seed``; None: all). Without validation windows
    the last 20 % of the training windows validate and the model is fitted on the rest.

    On its own it learns the torque; as the residual learner of :class:`learners.residual.ResidualModel` it learns
    the mean's residual, and ``features="physics"`` reads the mean's torque the composition hands over
    (``WindowSet.prior``)."""

    family = "other"  # a part of the kernel compositions (learners.registry.PARTS), not a benchmark row

    def __init__(self, *, kernel: str = "gp", features: str = "state", n_inducing: int = 96,
                 hyper_samples: int = 1500, iterations: int = 60, n_features: int = 500,
                 max_fit_samples: int | None = 60000, seed: int = 0) -> None:
        self.kernel = kernel
        self.features = features
        self.n_inducing = n_inducing
        self.hyper_samples = hyper_samples
        self.iterations = iterations
        self.n_features = n_features
        self.max_fit_samples = max_fit_samples
        self.seed = seed

    @property
    def needs_prior(self) -> bool:
        """Does it read the mean's torque ``WindowSet.prior`` (``features="physics"``)?"""
        return self.features == "physics"

    def _learner(self) -> SparseGP | RandomFeatures:
        if self.kernel == "gp":
            return SparseGP(n_inducing=self.n_inducing, hyper_samples=self.hyper_samples,
                            iterations=self.iterations, lr=0.08, max_samples=None, seed=self.seed)
        return RandomFeatures(n_features=self.n_features, seed=self.seed)

    def _x(self, ws: WindowSet) -> np.ndarray:
        if self.needs_prior and ws.prior is None:
            raise ValueError(f"{type(self).__name__}: features='physics' needs the mean's torque (WindowSet.prior): "
                             f"use it as the residual of a composition with mean='physics'")
        return features(ws, self.features, ws.prior)

    def fit(self, train: WindowSet, val: WindowSet | None = None) -> KernelPredictor:
        for name, value, allowed in (("kernel", self.kernel, KERNELS), ("features", self.features, FEATURES)):
            if value not in allowed:
                raise ValueError(f"{type(self).__name__}: {name} must be one of {allowed}, got {value!r}")
        self._check_fit(train, val, need_tau_last=False)
        idx = np.arange(len(train))
        x_all, y_all = self._x(train), np.asarray(train.y, dtype=np.float64)
        if val is None:  # the last block validates, as the networks do
            n_val = max(1, int(round(0.2 * len(train))))
            idx, idx_val = idx[:-n_val], idx[-n_val:]
            x_val, y_val = x_all[idx_val], y_all[idx_val]
        else:
            x_val, y_val = self._x(val), np.asarray(val.y, dtype=np.float64)
        if self.max_fit_samples is not None and idx.size > self.max_fit_samples:
            rng = np.random.default_rng(self.seed)
            idx = np.sort(rng.choice(idx, size=self.max_fit_samples, replace=False))
        learner = self._learner()
        if self.kernel == "gp":
            learner.fit(x_all[idx], y_all[idx])
        else:
            learner.fit(x_all[idx], y_all[idx], x_val, y_val)
        self.learner_ = learner
        self.task_, self.n_joints_, self.window_ = train.task, train.n_joints, int(train.x.shape[1])
        return self

    def predict(self, ws: WindowSet) -> np.ndarray:
        """The target [Nm] (B, n)."""
        self._check_fitted()
        self._check(ws)
        return self.learner_.predict(self._x(ws))

    def predict_std(self, ws: WindowSet) -> np.ndarray | None:
        """The GP's noisy predictive std [Nm] (B, n) (uncalibrated); None for the ridge."""
        self._check_fitted()
        self._check(ws)
        if not isinstance(self.learner_, SparseGP):
            return None
        return self.learner_.predict(self._x(ws), return_std=True)[1]

    def _get_state(self) -> dict[str, Any]:
        return {"task_": self.task_, "n_joints_": self.n_joints_, "window_": self.window_,
                "learner_": self.learner_.get_state()}

    def _set_state(self, state: dict[str, Any]) -> None:
        self.task_, self.n_joints_, self.window_ = state["task_"], state["n_joints_"], state["window_"]
        self.learner_ = self._learner().set_state(state["learner_"])
