"""Kernel regressors on feature arrays: a sparse Gaussian process and random-Fourier-features ridge.

Both learn ``Y (N, n) = f(X (N, d))`` with one independent model per output column (per joint) and standardise
``X`` and ``Y`` on the training data; the GP also gives a predictive standard deviation in the units of ``Y``.
They are the residual learners of :mod:`learners.semiparametric`; they know nothing of windows or tasks.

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
