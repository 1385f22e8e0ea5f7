"""Deep Lagrangian Network (DeLaN) predictor with a dissipative friction head.

After Lutter, Ritter & Peters, "Deep Lagrangian Networks: Using Physics as Model Prior for Deep Learning", ICLR
2019. The network does not map states to torques directly: it learns the two functions of the Lagrangian of a rigid
body, ``L(q, qd) = 1/2 qd^T M(q) qd - V(q)``, and the torque follows from the Euler-Lagrange equation

    tau = M(q) qdd + c(q, qd) + g(q) + tau_f(qd)                                            [Nm]

* mass matrix ``M(q) = D L(q) L(q)^T D + eps I`` [kg m^2]: ``L`` lower triangular with a positive diagonal
  (softplus plus a small offset), the output of an MLP on ``[sin q, cos q]``; ``D`` a fixed positive diagonal scale
  from the training data (``sqrt`` of torque std over acceleration RMS, a reparametrisation that keeps the
  structure); ``eps`` [kg m^2] makes ``M`` symmetric positive definite at every ``q`` by construction;
* potential ``V(q)`` [J], a scalar MLP on ``[sin q, cos q]`` (times a fixed energy scale); gravity
  ``g(q) = dV/dq`` [Nm] by automatic differentiation;
* Coriolis and centrifugal torques ``c(q, qd) = dM/dt qd - 1/2 d/dq (qd^T M qd)`` [Nm] by automatic
  differentiation: ``dM/dt = Ld L^T + L Ld^T`` with ``Ld = dL/dt`` the forward-mode derivative of ``L`` along
  ``qd`` (written out for the MLP, equal to :func:`torch.func.jvp`), the gradient of the quadratic form by
  :func:`torch.autograd.grad` (with ``create_graph`` while training, so the loss differentiates through it).
  ``qd^T c = 1/2 qd^T dM/dt qd``, so the unforced, frictionless model conserves ``1/2 qd^T M qd + V`` (tested by
  a rollout);
* friction head (``friction=True``, per joint): ``tau_f = b_v qd + b_c tanh(qd / v_s)`` with ``b_v`` [Nm s/rad],
  ``b_c`` [Nm] and the smoothing velocity ``v_s`` [rad/s] positive by softplus (``v_s`` learned, from 0.05 rad/s,
  floor 1e-3 rad/s). Each term has the sign of ``qd``, so ``tau_f qd >= 0`` joint by joint: the head can only
  dissipate energy, never add it. The motivation: Trinh, Geist et al. (Trimpe, Brecher; "Newtonian and
  Lagrangian Neural Networks: A Comparison Towards Efficient Inverse Dynamics Identification", 2025,
  arXiv:2506.17994) found Lagrangian networks less effective than Newtonian ones on an industrial robot whose
  torques are estimated from the motor currents, because they do not model the dissipative torques explicitly;
  ``friction=False`` is DeLaN as the paper (``delan_nofriction``).

Inputs: only ``q, qd, qdd`` [rad, rad/s, rad/s^2] of the window's last row, in physical units (the structure needs
the raw quantities; nothing is standardised). ``sin q, cos q`` make ``M`` and ``V`` 2 pi-periodic: revolute joints.
In ``inverse_dynamics`` the last row holds the kinematics at ``t+1``; in ``forecast_planned`` the planned
kinematics at ``t+1``; in the causal ``forecast`` the kinematics at ``t`` (nothing of ``t+1`` is known: as a
residual learner over classical + residual persistence it models what of the residual at ``t+1`` the state at ``t``
tells). The measured torque columns are never used. The loss is the MSE of the torque in Nm divided
by one scale (the RMS of the joints' torque spreads), so joints weigh by their torque as in the identification's least
squares and the tables' sum of MAE over joints (dividing each joint by its own spread left the large joints of the
UR10e at 1.6x the error); the prediction is the torque itself [Nm].

The friction head starts from the data (:func:`friction_start`: non-negative least squares of the torque on the
friction features, per joint) rather than at a small constant: Adam moves a coefficient by about the learning rate
per step, and on the UR10e, whose Coulomb friction is of the order of the joints' torque spread, early stopping ended
training long before a small start got there (sum of MAE 56 Nm against 18 Nm from the data start, fold 1 of
``excitation_iid``, inverse dynamics).

Training is the project's loop (:func:`learners.trainer.train_module`: Adam, early stopping, learning curve, the one
convergence criterion of :mod:`learners.convergence`) on a tensor ``(B, 3 n)`` of last rows; ``training_`` holds its
record as for every network. The targets are whatever ``y`` the windows carry, so the model also fits a residual
(an identified model's error) when a composition hands it one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from learners.base import Predictor
from learners.convergence import TrainingFailed
from learners.trainer import DEFAULT_TRAINING, resolve_device, train_module
from learners.training import Training, fit_scope

#: offset added to the softplus of ``L``'s diagonal (units of the scaled ``L``): a floor on its diagonal
DIAG_OFFSET = 1e-3
#: the smoothing velocity of the Coulomb term starts here [rad/s] and never goes below ``VS_FLOOR``
VS_INIT = 0.05
VS_FLOOR = 1e-3
#: the diagonal of ``L`` starts at this value, so ``M`` starts at ``DIAG_INIT^2 D^2``
DIAG_INIT = 1.0
#: the friction coefficients start at this share of the torque scale (``b_c``) / torque over velocity (``b_v``)
FRICTION_INIT = 0.05


def _inv_softplus(y: float) -> float:
    return float(np.log(np.expm1(y)))


def _mlp(n_in: int, n_out: int, hidden: int, depth: int, bias: bool = True) -> nn.Sequential:
    """``depth`` hidden layers of ``hidden`` tanh units (smooth: its derivatives enter the torque); ``bias``: of
    the output layer."""
    layers: list[nn.Module] = []
    width = n_in
    for _ in range(depth):
        layers += [nn.Linear(width, hidden), nn.Tanh()]
        width = hidden
    layers.append(nn.Linear(width, n_out, bias=bias))
    return nn.Sequential(*layers)


def friction_start(qd: np.ndarray, tau: np.ndarray, v_s: float = VS_INIT) -> tuple[np.ndarray, np.ndarray]:
    """A data-driven start of the friction head: per joint, the non-negative least-squares fit of the training
    torque [Nm] on ``[qd, tanh(qd / v_s)]`` with a free offset (which absorbs the mean gravity load and is then
    dropped): ``(b_v [Nm s/rad], b_c [Nm])``, each (n,) and >= 0.

    Without it the head starts at a few per cent of the torque scale and Adam moves its coefficients by about the
    learning rate per step: on a real arm whose friction is a large share of the torque (the UR10e: Coulomb
    friction of the order of the joint's torque spread) the early stopping ended training long before the head got
    there. The fit is a start only; training moves it freely."""
    from scipy.optimize import nnls

    n = qd.shape[1]
    b_v, b_c = np.zeros(n), np.zeros(n)
    for j in range(n):
        a = np.column_stack([qd[:, j], np.tanh(qd[:, j] / v_s), np.ones(len(qd)), -np.ones(len(qd))])
        coef = nnls(a, tau[:, j])[0]
        b_v[j], b_c[j] = coef[0], coef[1]
    return b_v, b_c


class DelanNet(nn.Module):
    """The Lagrangian model of ``n`` joints; float64; inputs and outputs in SI units.

    ``forward(x)`` takes last rows ``x`` (B, 3 n) = ``[q, qd, qdd]`` and returns the torque divided by
    ``out_scale`` (the training loss's scale, the same for every joint); :meth:`torque` returns it in Nm. Both also
    work inside ``torch.inference_mode`` / ``no_grad`` (the derivatives of ``M`` and ``V`` are taken with a local
    graph, and the result is detached there).
    """

    def __init__(self, n_joints: int, hidden: int, depth: int, eps: float, friction: bool,
                 tau_scale: np.ndarray | None = None, qd_scale: np.ndarray | None = None,
                 qdd_scale: np.ndarray | None = None) -> None:
        super().__init__()
        n = self.n = int(n_joints)
        self.eps = float(eps)
        self.has_friction = bool(friction)
        ones = np.ones(n)
        tau_s = np.asarray(ones if tau_scale is None else tau_scale, dtype=np.float64)
        qd_s = np.asarray(ones if qd_scale is None else qd_scale, dtype=np.float64)
        qdd_s = np.asarray(ones if qdd_scale is None else qdd_scale, dtype=np.float64)
        t = torch.float64
        # [Nm] the loss's scale, one for every joint (the RMS of the joints' torque spreads): the loss is the
        # torque error in Nm, as the identification's least squares and the tables' sum of MAE over joints
        common = float(np.sqrt(np.mean(tau_s ** 2)))
        self.register_buffer("out_scale", torch.full((n,), common, dtype=t))
        self.register_buffer("d_scale", torch.as_tensor(np.sqrt(tau_s / qdd_s), dtype=t))  # sqrt(kg m^2)
        self.register_buffer("v_scale", torch.as_tensor(float(np.mean(tau_s)), dtype=t))  # [J] = [Nm rad]
        self.register_buffer("tril_rows", torch.tril_indices(n, n, -1)[0], persistent=False)
        self.register_buffer("tril_cols", torch.tril_indices(n, n, -1)[1], persistent=False)
        self.l_net = _mlp(2 * n, n + n * (n - 1) // 2, hidden, depth)
        self.v_net = _mlp(2 * n, 1, hidden, depth, bias=False)  # V up to a constant: no output bias
        with torch.no_grad():  # start at M = D^2 (softplus(b) = 1 on the diagonal), small off-diagonal terms
            last = self.l_net[-1]
            last.bias[:n] = _inv_softplus(DIAG_INIT)
            last.bias[n:] = 0.0
        if self.has_friction:
            self.register_buffer("fv_scale", torch.as_tensor(tau_s / qd_s, dtype=t))  # [Nm s/rad]
            self.register_buffer("fc_scale", torch.as_tensor(tau_s, dtype=t))  # [Nm]
            self.raw_bv = nn.Parameter(torch.full((n,), _inv_softplus(FRICTION_INIT), dtype=t))
            self.raw_bc = nn.Parameter(torch.full((n,), _inv_softplus(FRICTION_INIT), dtype=t))
            self.raw_vs = nn.Parameter(torch.full((n,), _inv_softplus(VS_INIT - VS_FLOOR), dtype=t))
        self.double()

    # --- the parts ----------------------------------------------------------------------------------------------
    @staticmethod
    def features(q: torch.Tensor) -> torch.Tensor:
        return torch.cat([torch.sin(q), torch.cos(q)], dim=-1)

    def _lower(self, out: torch.Tensor, diag: torch.Tensor) -> torch.Tensor:
        """``D`` times the lower triangular matrix with ``diag`` on the diagonal and ``out[:, n:]`` below it."""
        low = torch.diag_embed(diag)
        if self.n > 1:
            rows = torch.arange(out.shape[0], device=out.device)[:, None]
            low = low.index_put((rows, self.tril_rows, self.tril_cols), out[:, self.n:])
        return self.d_scale[:, None] * low

    def cholesky_factor(self, q: torch.Tensor) -> torch.Tensor:
        """``D L(q)`` (B, n, n), lower triangular with a positive diagonal [sqrt(kg m^2)]."""
        out = self.l_net(self.features(q))
        return self._lower(out, nn.functional.softplus(out[:, :self.n]) + DIAG_OFFSET)

    def cholesky_factor_and_rate(self, q: torch.Tensor, qd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``D L(q)`` and its time derivative ``d(D L)/dt`` along ``qd`` (B, n, n): forward-mode differentiation
        written out for the tanh MLP (the same as ``torch.func.jvp``, tested, at a tenth of its overhead)."""
        s, c = torch.sin(q), torch.cos(q)
        h, dh = torch.cat([s, c], dim=-1), torch.cat([c * qd, -s * qd], dim=-1)
        for layer in self.l_net:
            if isinstance(layer, nn.Linear):
                h, dh = layer(h), dh @ layer.weight.T
            else:  # tanh
                h = torch.tanh(h)
                dh = (1.0 - h * h) * dh
        n = self.n
        low = self._lower(h, nn.functional.softplus(h[:, :n]) + DIAG_OFFSET)
        low_dot = self._lower(dh, torch.sigmoid(h[:, :n]) * dh[:, :n])
        return low, low_dot

    def mass(self, q: torch.Tensor) -> torch.Tensor:
        """``M(q)`` (B, n, n) [kg m^2], symmetric positive definite (smallest eigenvalue >= ``eps``)."""
        low = self.cholesky_factor(q)
        return low @ low.transpose(1, 2) + self.eps * torch.eye(self.n, dtype=q.dtype, device=q.device)

    def potential(self, q: torch.Tensor) -> torch.Tensor:
        """``V(q)`` (B,) [J]."""
        return self.v_scale * self.v_net(self.features(q))[:, 0]

    def friction_coefficients(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(b_v [Nm s/rad], b_c [Nm], v_s [rad/s])``, each (n,) and positive; ``friction=False``: zeros."""
        if not self.has_friction:
            z = self.out_scale.new_zeros(self.n)
            return z, z, z + 1.0
        sp = nn.functional.softplus
        return sp(self.raw_bv) * self.fv_scale, sp(self.raw_bc) * self.fc_scale, sp(self.raw_vs) + VS_FLOOR

    def init_friction(self, b_v: np.ndarray, b_c: np.ndarray) -> None:
        """Start the friction head at ``b_v`` [Nm s/rad] and ``b_c`` [Nm] (each (n,), floored at a small positive
        share of their scales, so the softplus stays invertible and the head dissipative)."""
        if not self.has_friction:
            return
        with torch.no_grad():
            for raw, value, scale in ((self.raw_bv, b_v, self.fv_scale), (self.raw_bc, b_c, self.fc_scale)):
                share = np.maximum(np.asarray(value, dtype=np.float64) / scale.cpu().numpy(), 1e-3)
                raw.copy_(torch.as_tensor([_inv_softplus(float(x)) for x in share], dtype=raw.dtype))

    def friction(self, qd: torch.Tensor) -> torch.Tensor:
        """``tau_f(qd)`` (B, n) [Nm]; ``tau_f * qd >= 0`` elementwise."""
        if not self.has_friction:
            return torch.zeros_like(qd)
        b_v, b_c, v_s = self.friction_coefficients()
        return b_v * qd + b_c * torch.tanh(qd / v_s)

    def terms(self, q: torch.Tensor, qd: torch.Tensor, graph: bool) -> dict[str, torch.Tensor]:
        """``M`` (B, n, n), ``c``, ``g`` (B, n) [Nm], kinetic ``T`` and potential ``V`` energy (B,) [J].

        Call with grad mode enabled; ``graph``: keep the graph of the derivatives (training)."""
        q = q if q.requires_grad else q.detach().requires_grad_(True)
        qd_col = qd.unsqueeze(-1)
        low, low_dot = self.cholesky_factor_and_rate(q, qd)  # D L and d(D L)/dt along qd
        lt_qd = low.transpose(1, 2) @ qd_col  # (B, n, 1)
        # dM/dt qd = (Ld L^T + L Ld^T) qd
        m_dot_qd = (low_dot @ lt_qd + low @ (low_dot.transpose(1, 2) @ qd_col))[..., 0]
        kinetic = 0.5 * (lt_qd[..., 0].square().sum(-1) + self.eps * qd.square().sum(-1))
        potential = self.potential(q)
        dt_dq, = torch.autograd.grad(kinetic.sum(), q, create_graph=graph, retain_graph=True)
        dv_dq, = torch.autograd.grad(potential.sum(), q, create_graph=graph, retain_graph=graph)
        eye = torch.eye(self.n, dtype=q.dtype, device=q.device)
        return {"M": low @ low.transpose(1, 2) + self.eps * eye, "c": m_dot_qd - dt_dq, "g": dv_dq,
                "T": kinetic, "V": potential}

    # --- torque -------------------------------------------------------------------------------------------------
    def torque(self, x: torch.Tensor) -> torch.Tensor:
        """``tau = M qdd + c + g + tau_f`` (B, n) [Nm] of last rows ``x`` (B, 3 n) = ``[q, qd, qdd]``."""
        graph = torch.is_grad_enabled() and not torch.is_inference_mode_enabled()
        n = self.n
        with torch.inference_mode(False), torch.enable_grad():
            x = x.clone()  # a normal tensor also when x was made in inference mode
            q, qd, qdd = x[:, :n], x[:, n:2 * n], x[:, 2 * n:3 * n]
            t = self.terms(q, qd, graph)
            tau = (t["M"] @ qdd.unsqueeze(-1))[..., 0] + t["c"] + t["g"] + self.friction(qd)
        return tau if graph else tau.detach()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.torque(x) / self.out_scale


class DelanPredictor(Predictor):
    """Deep Lagrangian Network (module docstring): ``M(q) = L L^T + eps I``, a learned potential, Coriolis by
    automatic differentiation and (``friction=True``) a dissipative viscous + Coulomb friction head.

    Hyperparameters: ``hidden`` (units per hidden layer) and ``depth`` (hidden layers) of the two MLPs (``L`` and
    ``V``, tanh); ``eps`` [kg m^2] added to the diagonal of ``M``; ``friction``: the friction head; ``seed``: weight
    initialisation, batch order and the ``max_train_windows`` subset; ``training``: a
    :class:`learners.training.Training` (``train_mode="sequence"`` is refused: the model sees one row).

    Learned state: ``module_`` (:class:`DelanNet`), ``task_``, ``n_joints_``, ``training_`` (the learning curve and
    status, as every network's record), ``history_``. Physics of the fitted model (numpy in and out, SI units):
    :meth:`mass_matrix`, :meth:`gravity`, :meth:`coriolis`, :meth:`friction_torque`, :meth:`friction_parameters`,
    :meth:`energy`, :meth:`dynamics_terms`, :meth:`inverse_dynamics`, :meth:`forward_dynamics`.
    """

    tasks = ("inverse_dynamics", "forecast_planned", "forecast")
    is_network = True
    needs_robot = False
    #: comparison family (``learners.base.FAMILIES``): a network carrying the structure of the equations of motion
    family = "structured_network"

    def __init__(self, *, hidden: int = 64, depth: int = 2, eps: float = 1e-3, friction: bool = True, seed: int = 0,
                 training: Training = DEFAULT_TRAINING) -> None:
        self.hidden = hidden
        self.depth = depth
        self.eps = eps
        self.friction = friction
        self.seed = seed
        self.training = training

    # --- helpers ------------------------------------------------------------------------------------------------
    def _training(self) -> Training:
        tr = self.training
        if not isinstance(tr, Training):
            raise ValueError(f"{type(self).__name__}: training must be a learners.training.Training, got "
                             f"{type(tr).__name__} (learners.registry.make maps flat settings onto one)")
        if tr.train_mode == "sequence":
            raise ValueError(f"{type(self).__name__}: train_mode='sequence' needs a convolutional network over the "
                             "window; DeLaN sees the last row only: use train_mode='window' or 'auto'")
        return tr

    def _check_hyperparameters(self) -> None:
        who = type(self).__name__
        for name in ("hidden", "depth"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < (1 if name == "hidden" else 0):
                raise ValueError(f"{who}: {name} must be an integer >= {1 if name == 'hidden' else 0}, got {v!r}")
        if not isinstance(self.eps, (int, float)) or isinstance(self.eps, bool) or not self.eps > 0:
            raise ValueError(f"{who}: eps must be a number > 0 [kg m^2], got {self.eps!r}")
        if not isinstance(self.friction, bool):
            raise ValueError(f"{who}: friction must be True or False, got {self.friction!r}")

    def _build(self, n_joints: int, **scales: np.ndarray | None) -> DelanNet:
        return DelanNet(n_joints, self.hidden, self.depth, float(self.eps), self.friction, **scales)

    def _rows(self, ws: Any) -> torch.Tensor:
        """The last rows ``[q, qd, qdd]`` (B, 3 n) of the windows, float64 [rad, rad/s, rad/s^2]."""
        k = 3 * ws.n_joints
        return torch.from_numpy(np.array(ws.x[:, -1, :k], dtype=np.float64, order="C"))  # a writable copy

    def _tensor(self, a: np.ndarray, cols: int) -> torch.Tensor:
        self._check_fitted()
        a = np.asarray(a, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != cols:
            raise ValueError(f"{type(self).__name__}: expected an array of shape (B, {cols}), got {a.shape}")
        return torch.from_numpy(np.array(a, order="C"))

    # --- fit / predict ------------------------------------------------------------------------------------------
    def fit(self, train: Any, val: Any | None = None) -> DelanPredictor:
        """Train on ``train`` (early stopping on ``val``, else on the last ``training.val_fraction`` of ``train``).
        Threads and torch's random state are scoped to this call (:func:`learners.training.fit_scope`)."""
        tr = self._training()
        self._check_hyperparameters()
        self._check_fit(train, val, same_window=False)
        device = resolve_device(tr.device)
        with fit_scope(tr.n_threads, self.seed, device):
            self._fit(train, val, tr, device)
        return self

    def _fit(self, train: Any, val: Any | None, tr: Training, device: str) -> None:
        rng = np.random.default_rng(self.seed)
        idx_train = np.arange(len(train))
        idx_val = idx_train[:0]
        if val is None:
            n_val = int(round(len(train) * tr.val_fraction))
            idx_val, idx_train = idx_train[len(train) - n_val:], idx_train[:len(train) - n_val]
        if tr.max_train_windows is not None and idx_train.size > tr.max_train_windows:
            idx_train = np.sort(rng.choice(idx_train, size=tr.max_train_windows, replace=False))
        if idx_train.size == 0:
            raise ValueError(f"{type(self).__name__}: no training windows left")
        n = train.n_joints
        rows = self._rows(train)
        y = torch.from_numpy(np.array(train.y, dtype=np.float64))
        xt, yt = rows[idx_train], y[idx_train]

        def spread(a: torch.Tensor, rms: bool = False) -> np.ndarray:
            a = a.numpy()
            s = np.sqrt(np.mean(a ** 2, axis=0)) if rms else a.std(axis=0)
            return np.where(s > 1e-9, s, 1.0)

        scales = {"tau_scale": spread(yt), "qd_scale": spread(xt[:, n:2 * n], rms=True),
                  "qdd_scale": spread(xt[:, 2 * n:], rms=True)}
        self.task_ = train.task
        self.n_joints_ = n
        self.module_ = self._build(n, **scales)  # torch's stream seeded by fit_scope
        if self.friction:
            self.module_.init_friction(*friction_start(xt[:, n:2 * n].numpy(), yt.numpy()))
        out_scale = self.module_.out_scale
        if val is not None:
            xv, yv = self._rows(val), torch.from_numpy(np.array(val.y, dtype=np.float64)) / out_scale
        elif idx_val.size:
            xv, yv = rows[idx_val], y[idx_val] / out_scale
        else:
            xv = yv = None
        report = train_module(self.module_, xt, yt / out_scale, xv, yv, lr=tr.lr, batch_size=tr.batch_size,
                              max_epochs=tr.max_epochs, patience=tr.patience,
                              min_rel_improvement=tr.min_rel_improvement, lr_schedule=tr.lr_schedule,
                              weight_decay=tr.weight_decay, seed=self.seed, progress=tr.progress,
                              desc=self.name or type(self).__name__, epoch_windows=tr.epoch_windows,
                              device=device)
        self.training_ = {**report.to_dict(), "train_mode": "window"}
        self.history_ = report.history
        if report.failed:
            raise TrainingFailed(report.stop_reason, report)

    def predict(self, ws: Any, chunk: int = 8192) -> np.ndarray:
        """Joint torques at t+1 [Nm], ``(B, n)``, from the last row of each window."""
        self._check(ws)
        return self._torque(self._rows(ws), chunk)

    def _torque(self, rows: torch.Tensor, chunk: int = 8192) -> np.ndarray:
        self.module_.eval()
        out = np.empty((rows.shape[0], self.n_joints_), dtype=np.float64)
        with torch.no_grad():
            for s in range(0, rows.shape[0], chunk):
                out[s:s + chunk] = self.module_.torque(rows[s:s + chunk]).numpy()
        return out

    @property
    def n_parameters_(self) -> int:
        return sum(p.numel() for p in self.module_.parameters() if p.requires_grad)

    # --- physics of the fitted model (numpy, SI units) ---------------------------------------------------------
    def _terms(self, q: np.ndarray, qd: np.ndarray | None = None) -> dict[str, np.ndarray]:
        n = getattr(self, "n_joints_", None)
        qt = self._tensor(q, n)
        qdt = torch.zeros_like(qt) if qd is None else self._tensor(qd, n)
        if qdt.shape != qt.shape:
            raise ValueError(f"{type(self).__name__}: q {tuple(qt.shape)} and qd {tuple(qdt.shape)} differ in shape")
        self.module_.eval()
        with torch.enable_grad():
            t = self.module_.terms(qt, qdt, graph=False)
            t["f"] = self.module_.friction(qdt)
        return {k: v.detach().numpy() for k, v in t.items()}

    def dynamics_terms(self, q: np.ndarray, qd: np.ndarray) -> dict[str, np.ndarray]:
        """All terms at once: ``M`` (B, n, n) [kg m^2], ``c``, ``g``, ``tau_f`` (B, n) [Nm], kinetic ``T`` and
        potential ``V`` energy (B,) [J], at ``q`` [rad], ``qd`` [rad/s] (B, n)."""
        t = self._terms(q, qd)
        return {"M": t["M"], "c": t["c"], "g": t["g"], "tau_f": t["f"], "T": t["T"], "V": t["V"]}

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (B, n, n) [kg m^2] of joint angles ``q`` (B, n) [rad]."""
        return self._terms(q)["M"]

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``g(q) = dV/dq`` (B, n) [Nm]."""
        return self._terms(q)["g"]

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``c(q, qd) = dM/dt qd - 1/2 d/dq (qd^T M qd)`` (B, n) [Nm]; ``qd`` [rad/s]."""
        return self._terms(q, qd)["c"]

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """``tau_f(qd)`` (B, n) [Nm]; ``tau_f * qd >= 0`` elementwise (zero without the friction head)."""
        qdt = self._tensor(qd, self.n_joints_)
        with torch.no_grad():
            return self.module_.friction(qdt).numpy()

    def friction_parameters(self) -> dict[str, np.ndarray]:
        """``b_v`` [Nm s/rad], ``b_c`` [Nm], ``v_s`` [rad/s] per joint (zeros, and ``v_s`` 1, without the head)."""
        self._check_fitted()
        with torch.no_grad():
            b_v, b_c, v_s = self.module_.friction_coefficients()
        return {"b_v": b_v.numpy().copy(), "b_c": b_c.numpy().copy(), "v_s": v_s.numpy().copy()}

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic plus potential energy ``1/2 qd^T M qd + V(q)`` (B,) [J] (``V`` up to a constant)."""
        t = self._terms(q, qd)
        return t["T"] + t["V"]

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``tau = M qdd + c + g + tau_f`` (B, n) [Nm] (what :meth:`predict` returns for these rows)."""
        rows = np.concatenate([np.asarray(a, dtype=np.float64) for a in (q, qd, qdd)], axis=1)
        return self._torque(self._tensor(rows, 3 * self.n_joints_))

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray | None = None,
                         friction: bool = True) -> np.ndarray:
        """``qdd = M^-1 (tau - c - g - tau_f)`` (B, n) [rad/s^2]; ``tau`` [Nm] (None: zero);
        ``friction=False`` leaves ``tau_f`` out (the conservative model)."""
        t = self._terms(q, qd)
        rhs = -t["c"] - t["g"] - (t["f"] if friction else 0.0)
        if tau is not None:
            rhs = rhs + np.asarray(tau, dtype=np.float64)
        return np.linalg.solve(t["M"], rhs[..., None])[..., 0]

    # --- save / load --------------------------------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        return {"task_": self.task_, "n_joints_": self.n_joints_, "history_": self.history_,
                "training_": self.training_,
                "module_": {k: v.detach().cpu().clone() for k, v in self.module_.state_dict().items()}}

    def _set_state(self, state: dict[str, Any]) -> None:
        self.task_ = state["task_"]
        self.n_joints_ = int(state["n_joints_"])
        self.history_ = state["history_"]
        self.training_ = state.get("training_")
        self.module_ = self._build(self.n_joints_)  # the data scales are buffers: loaded with the weights
        self.module_.load_state_dict(state["module_"])
        self.module_.eval()
