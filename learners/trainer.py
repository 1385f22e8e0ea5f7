"""Training of the network predictors, as the paper plus the usual safeguards.

* Adam, batch 512, MSE loss on standardised targets (the paper).
* Standardisation: per-feature mean/std of the inputs and per-joint mean/std of the targets, fitted on the
  training windows only (a feature with zero spread gets std 1).
* Validation: the ``val`` windows when given; otherwise the *last* ``val_fraction`` (default 20%, the paper's
  80/20) of the training windows in their given order, a contiguous block, because overlapping windows of a random
  split would leak. Early stopping on the validation loss with ``patience`` epochs; the best weights are restored.
* Learning-rate schedule ``lr_schedule="plateau"`` (default): halve the rate when the validation loss has not
  improved for ``max(1, patience // 3)`` epochs, floor ``lr / 64``; ``"none"`` keeps it constant.
* ``max_train_windows``: a fixed random subset (by ``seed``) of the training windows, for quick budgets.
* Settings: one :class:`learners.training.Training` (the ``training`` hyperparameter of every network).
* Fixed seeds: ``seed`` sets the weight initialisation, batch order and dropout; on CPU the results are
  deterministic for a given thread count. Seeds and threads are scoped to ``fit``
  (:func:`learners.training.fit_scope`: torch's global random state forked and seeded, BLAS and torch threads
  limited to ``n_threads``, by default the CPUs this process may use; all restored afterwards).
* Progress bar (tqdm, stderr): epoch, train/validation loss, learning rate, elapsed time.

Targets: ``target="absolute"`` learns ``tau(t+1)``; ``target="increment"`` (forecast task only) learns
``tau(t+1) - tau(t)`` and ``predict`` adds ``tau(t)`` back. The hybrid (``hybrid``, a
:class:`learners.residual.ResidualModel`) trains a CNN-TCN of this module on the residual of an identified model.
"""

from __future__ import annotations

import copy
import sys
import time
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from learners.base import Predictor
from learners.convergence import (
    DEFAULT_MIN_REL_IMPROVEMENT,
    DEFAULT_PATIENCE,
    EarlyStopping,
    TrainingFailed,
    TrainingReport,
)
from learners.scaling import Standardizer  # noqa: F401 (re-exported; the one definition)
from learners.sequence import Slices, make_slices, receptive_field, sequence_output
from learners.threads import pin
from learners.threads import resolve as resolve_threads
from learners.training import (  # noqa: F401 (DEVICES, LR_SCHEDULES, TRAIN_MODES, available_cpus re-exported)
    DEVICES,
    LR_SCHEDULES,
    TRAIN_MODES,
    Training,
    available_cpus,
    fit_scope,
)
from learners.windows import WindowSet, is_forecast

TARGETS = ("absolute", "increment")


def configure_threads(n_threads: int | None = None) -> int:
    """Set torch's intra-op threads (default: the available CPUs) for the rest of the process, when they differ
    (:func:`learners.threads.pin`, torch only); returns the number set."""
    n = resolve_threads(n_threads)
    if torch.get_num_threads() != n:
        pin(n, pools="none")
    return n


def resolve_device(device: str) -> str:
    """``"auto"`` -> ``"cuda"`` when a GPU is visible, else ``"cpu"``; others checked against :data:`DEVICES`."""
    if device not in DEVICES:
        raise ValueError(f"device must be one of {DEVICES}, got {device!r}")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device='cuda' asked for, but torch sees no CUDA device")
    return device


def to_channels_first(x: np.ndarray, scaler: Standardizer, idx: np.ndarray | None = None,
                      chunk: int = 16384) -> torch.Tensor:
    """Standardised float32 tensor ``(B, F, W)`` (contiguous) of the windows ``x[idx]`` (``x``: (N, W, F), may
    be a strided view), built chunk by chunk so no float64 copy of all windows is made."""
    n = x.shape[0] if idx is None else idx.size
    _, w, f = x.shape
    out = torch.empty((n, f, w), dtype=torch.float32)
    mean, std = scaler.mean.astype(np.float32), scaler.std.astype(np.float32)
    for s in range(0, n, chunk):
        c = x[s:s + chunk] if idx is None else x[idx[s:s + chunk]]
        c = (np.asarray(c, dtype=np.float32) - mean) / std
        out[s:s + c.shape[0]] = torch.from_numpy(np.ascontiguousarray(c.transpose(0, 2, 1)))
    return out


#: rows per forward pass where a network is only evaluated (validation loss, prediction) on the CPU: a batch whose
#: activations stay in the CPU caches. Per row the same arithmetic as one pass over 8192 rows (the same output bits,
#: checked on the paper profile's units); measured 1.2-2x faster per pass (issue 26, item 8)
EVAL_BATCH = 1024


def forward_rows(module: nn.Module, x: torch.Tensor, batch: int = EVAL_BATCH) -> torch.Tensor:
    """``module(x)`` computed ``batch`` rows at a time on the CPU (one pass elsewhere: a GPU wants large batches);
    call under ``torch.inference_mode()`` or ``no_grad``."""
    if x.device.type != "cpu" or x.shape[0] <= batch:
        return module(x)
    return torch.cat([module(x[s:s + batch]) for s in range(0, x.shape[0], batch)])


def _evaluate(module: nn.Module, x: torch.Tensor, y: torch.Tensor, device: torch.device | str = "cpu",
              chunk: int = 8192) -> float:
    """Mean squared error of ``module`` on ``(x, y)``: summed over chunks of ``chunk`` rows (the summation order
    every learning curve was recorded with), each chunk's outputs computed :data:`EVAL_BATCH` rows at a time."""
    module.eval()
    tot = 0.0
    with torch.inference_mode():
        for s in range(0, x.shape[0], chunk):
            out = forward_rows(module, x[s:s + chunk].to(device))
            tot += float(((out - y[s:s + chunk].to(device)) ** 2).sum())
    return tot / max(1, y.numel())


GATE_INIT = 0.1


class SkipNet(nn.Module):
    """``net(x) + A vec(x) + b``: a network with a linear skip path over the whole standardised window.

    The skip path is the ARX model inside the network: initialised at the ridge solution (:func:`init_skip`), with
    the network branch behind a learnable per-output gate initialised at :data:`GATE_INIT`, the network starts close
    to where the linear baseline ends, and training only learns what is not linear (the skip path stays at the ridge
    solution). Measured on a synthetic target with a quadratic part (tests): the skip CNN-TCN reached half the MSE
    of the bare one in the same epochs; a zero gate stalled (no gradient reaches the branch), a gate of 1 started
    from ARX plus an untrained network's noise.
    ``mask`` (n_out, F, W) restricts output ``i`` to some input features (the optimised input of the paper)."""

    def __init__(self, net: nn.Module, n_features: int, window: int, n_out: int,
                 mask: torch.Tensor | None = None) -> None:
        super().__init__()
        self.net = net
        self.n_features, self.window = int(n_features), int(window)
        self.skip = nn.Linear(n_features * window, n_out)
        #: per-output gate on the network branch, small at the start: epoch 0 is the linear model plus a small
        #: perturbation (0 would block the branch's gradients; 1 adds an untrained network's noise to ARX)
        self.gate = nn.Parameter(torch.full((n_out,), GATE_INIT))
        if mask is not None:
            self.register_buffer("mask", mask.reshape(n_out, n_features * window).float())
        else:
            self.mask = None

    def _skip_weight(self) -> torch.Tensor:
        return self.skip.weight if self.mask is None else self.skip.weight * self.mask

    def linear(self, x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.linear(x.flatten(1), self._skip_weight(), self.skip.bias)

    def linear_sequence(self, x: torch.Tensor) -> torch.Tensor:
        """The skip path at every step of a sequence that has a full window behind it: a ``W``-tap convolution,
        ``(B, F, T) -> (B, n_out, T - W + 1)``, output ``j`` equal to :meth:`linear` on the window ending at step
        ``j + W - 1``."""
        w = self._skip_weight()
        return torch.nn.functional.conv1d(x, w.reshape(w.shape[0], self.n_features, self.window), self.skip.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.gate * self.net(x) + self.linear(x)

    def forward_plain(self, x: torch.Tensor) -> torch.Tensor:
        return self.gate * self.net.forward_plain(x) + self.linear(x)


INPUTS = ("auto", "raw", "trig")


class TrigInput(nn.Module):
    """Appends ``sin q`` and ``cos q`` of every joint at every step to the standardised window: ``(B, F, T) ->
    (B, F + 2 n, T)``, the new channels after the ``F`` given ones (signal-major, as :mod:`learners.windows`).

    ``q`` is the first ``n`` channels, un-standardised with the training scaler (``q_mean``, ``q_std`` [rad],
    buffers saved with the weights). Per step and elementwise, so causal, with the receptive field of ``inner``:
    gravity and the configuration-dependent inertia are trigonometric in ``q``, which a network of ReLUs on ``q``
    alone approximates only piecewise linearly."""

    def __init__(self, inner: nn.Module, n_joints: int, q_mean: np.ndarray, q_std: np.ndarray) -> None:
        super().__init__()
        self.inner = inner
        self.n = int(n_joints)
        self.register_buffer("q_mean", torch.as_tensor(np.asarray(q_mean, dtype=np.float32)).reshape(1, -1, 1))
        self.register_buffer("q_std", torch.as_tensor(np.asarray(q_std, dtype=np.float32)).reshape(1, -1, 1))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        q = x[:, :self.n] * self.q_std + self.q_mean
        return torch.cat([x, torch.sin(q), torch.cos(q)], dim=1)

    @property
    def receptive_field(self) -> int | None:
        return getattr(getattr(self.inner, "net", self.inner), "receptive_field", None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.inner(self.features(x))

    def forward_plain(self, x: torch.Tensor) -> torch.Tensor:
        return self.inner.forward_plain(self.features(x))


def init_skip(skip: SkipNet, xt: torch.Tensor, yt: torch.Tensor, xv: torch.Tensor | None, yv: torch.Tensor | None,
              max_rows: int = 65536, seed: int = 0, features=None) -> float:
    """Set the skip path to the ridge solution on (a fixed subset of) the training windows, the weight chosen on
    the validation windows; returns the chosen weight. ``features``: a map applied to the selected windows first
    (the :class:`TrigInput` in front of the skip network)."""
    from learners.linear import solve_ridge

    def rows(x: torch.Tensor, idx: torch.Tensor) -> np.ndarray:
        sel = x.index_select(0, idx)
        if features is not None:
            with torch.no_grad():
                sel = features(sel)
        return sel.flatten(1).double().numpy()

    g = torch.Generator().manual_seed(seed)
    idx = torch.randperm(xt.shape[0], generator=g)[:max_rows]
    z = rows(xt, idx)
    y = yt.index_select(0, idx).double().numpy()
    if xv is None:
        zv, yv_ = z, y
    else:
        vi = torch.randperm(xv.shape[0], generator=g)[:max_rows]
        zv, yv_ = rows(xv, vi), yv.index_select(0, vi).double().numpy()
    one = np.ones((z.shape[0], 1))
    z1, zv1 = np.concatenate([z, one], 1), np.concatenate([zv, np.ones((zv.shape[0], 1))], 1)
    n_out = y.shape[1]
    coef = np.zeros((z1.shape[1], n_out))
    mask = None if skip.mask is None else skip.mask.numpy().astype(bool)
    alpha = 0.0
    for cols, outs in ([(np.arange(z1.shape[1]), np.arange(n_out))] if mask is None else
                       [(np.append(np.flatnonzero(mask[i]), z1.shape[1] - 1), np.array([i])) for i in range(n_out)]):
        zc, zvc = z1[:, cols], zv1[:, cols]
        c, alpha, _ = solve_ridge(zc.T @ zc, zc.T @ y[:, outs], zc.shape[0], zvc, yv_[:, outs])
        coef[np.ix_(cols, outs)] = c
    with torch.no_grad():
        skip.skip.weight.copy_(torch.from_numpy(coef[:-1].T.copy()))
        skip.skip.bias.copy_(torch.from_numpy(coef[-1].copy()))
    skip.skip.requires_grad_(False)  # Adam's unit-size steps would only pull the least-squares optimum off it
    return alpha


def train_module(module: nn.Module, xt: torch.Tensor, yt: torch.Tensor, xv: torch.Tensor | None,
                 yv: torch.Tensor | None, *, lr: float = 1e-3, batch_size: int = 512, max_epochs: int = 100,
                 patience: int = DEFAULT_PATIENCE, min_rel_improvement: float = DEFAULT_MIN_REL_IMPROVEMENT,
                 lr_schedule: str = "plateau", weight_decay: float = 0.0, seed: int = 0, progress: bool = True,
                 desc: str = "train", epoch_windows: int | None = None, device: str = "cpu",
                 untrained_val_loss: float | None = None, slices: Slices | None = None) -> TrainingReport:
    """Adam + MSE with early stopping on ``(xv, yv)`` (:mod:`learners.convergence`); restores the best weights;
    returns the :class:`~learners.convergence.TrainingReport` (learning curve, best epoch, stop reason).

    ``xt``: (N, F, W) standardised inputs, ``yt``: (N, n) standardised targets. ``epoch_windows``: windows drawn
    (without replacement, afresh each epoch) per epoch; None: every window every epoch. Without validation data
    the training loss stands in for it. ``device``: where the batches are computed ("cpu" or "cuda").
    ``slices``: train in sequence mode (:mod:`learners.sequence`) on these slices instead of on ``xt, yt``:
    ``batch_size`` targets per step as ``batch_size // L`` slices, ``epoch_windows`` targets per epoch; validation
    stays windowed.
    """
    if lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {lr_schedule!r}")
    gen = torch.Generator().manual_seed(seed)
    dev = torch.device(device)
    module.to(dev)
    opt = torch.optim.Adam([p for p in module.parameters() if p.requires_grad], lr=lr, weight_decay=weight_decay)
    n, n_ep, per_step = _epoch_plan(xt, slices, batch_size, epoch_windows)
    smask = None if slices is None else slices.mask.to(dev)
    steps = max(1, -(-n_ep // per_step))
    sched = _scheduler(opt, lr_schedule, lr, patience, steps, max_epochs, xv is not None)
    report = TrainingReport(max_epochs=int(max_epochs))
    xe, ye = (xv, yv) if xv is not None else (xt, yt)
    report.initial_val_loss = report.best_val_loss = _evaluate(module, xe, ye, dev)
    report.untrained_val_loss = report.initial_val_loss if untrained_val_loss is None else float(untrained_val_loss)
    stopper = EarlyStopping(patience=patience, min_rel_improvement=min_rel_improvement,
                            best=report.initial_val_loss if np.isfinite(report.initial_val_loss) else np.inf)
    best_state = copy.deepcopy(module.state_dict())
    seen = 0
    t0 = time.perf_counter()
    bar = tqdm(range(1, max_epochs + 1), desc=desc, file=sys.stderr, disable=not progress, leave=False,
               dynamic_ncols=True)
    for epoch in bar:
        module.train()
        perm = torch.randperm(n, generator=gen)[:n_ep]
        tot, counted = _train_epoch(module, opt, sched, perm, per_step, (xt, yt), slices, smask, dev)
        seen += counted
        train_loss = tot / max(1, counted)
        val_loss = _evaluate(module, xv, yv, dev) if xv is not None else train_loss
        lr_now = opt.param_groups[0]["lr"]
        report.history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss, "lr": lr_now,
                               "samples_seen": seen, "time_s": time.perf_counter() - t0})
        bar.set_postfix(train=f"{train_loss:.4g}", val=f"{val_loss:.4g}", lr=f"{lr_now:.2g}")
        if not (np.isfinite(train_loss) and np.isfinite(val_loss)):
            report.stop_reason = "non_finite"
            break
        if isinstance(sched, torch.optim.lr_scheduler.ReduceLROnPlateau):
            sched.step(val_loss)
        if val_loss < report.best_val_loss:  # the best weights (restored at the end), by the plain comparison
            best_state = copy.deepcopy(module.state_dict())
            report.best_epoch, report.best_val_loss = epoch, val_loss
        if not stopper.update(val_loss) and stopper.should_stop:
            report.stop_reason = "early_stop"
            break
    bar.close()
    module.load_state_dict(best_state)
    module.to("cpu")
    module.eval()
    return report.finish()


def _epoch_plan(xt: torch.Tensor, slices: Slices | None, batch_size: int,
                epoch_windows: int | None) -> tuple[int, int, int]:
    """``(n, n_ep, per_step)``: the items an epoch draws from (windows, or slices in sequence mode), the items per
    epoch, the items per step (a slice holds ``L`` targets: ``batch_size // L`` slices per step, and as many slices
    per epoch as hold ``epoch_windows`` targets)."""
    if slices is None:
        n = xt.shape[0]
        return n, (n if epoch_windows is None else min(n, int(epoch_windows))), batch_size
    seq_len = slices.y.shape[-1]
    per_step = max(1, batch_size // seq_len)  # slices per step
    n = len(slices)
    per_slice = slices.n_targets / n
    want = slices.n_targets if epoch_windows is None else min(slices.n_targets, int(epoch_windows))
    n_ep = max(1, min(n, int(round(want / per_slice))))  # slices per epoch
    return n, n_ep, per_step


def _scheduler(opt, lr_schedule: str, lr: float, patience: int, steps: int, max_epochs: int, has_val: bool):
    """The learning-rate schedule: halve on a validation plateau (``"plateau"``, with validation data), one cycle
    over every step (``"onecycle"``), or None."""
    if lr_schedule == "plateau" and has_val:
        return torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(1, patience // 3),
                                                          min_lr=lr / 64)
    if lr_schedule == "onecycle" and lr > 0 and max_epochs > 0:
        return torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps * max_epochs)
    return None


def _train_epoch(module: nn.Module, opt, sched, perm: torch.Tensor, per_step: int, data: tuple,
                 slices: Slices | None, smask: torch.Tensor | None, dev: torch.device) -> tuple[float, int]:
    """One epoch of Adam steps over ``perm`` (``per_step`` items a step) on ``data = (xt, yt)`` or, in sequence
    mode, on ``slices`` (masked targets); a one-cycle schedule steps with every step. Returns ``(sum of the
    per-step losses x their target counts, targets counted)``."""
    xt, yt = data
    tot = 0.0
    counted = 0
    for s in range(0, perm.numel(), per_step):
        idx = perm[s:s + per_step]
        opt.zero_grad(set_to_none=True)
        if slices is None:
            xb, yb = xt.index_select(0, idx).to(dev), yt.index_select(0, idx).to(dev)
            loss = torch.mean((module(xb) - yb) ** 2)
            k = idx.numel()
        else:
            xb, yb = slices.x.index_select(0, idx).to(dev), slices.y.index_select(0, idx).to(dev)
            mb = smask.index_select(0, idx)
            k = int(mb.sum())
            err = (sequence_output(module, xb, slices.context) - yb) ** 2
            loss = (err * mb[:, None, :]).sum() / max(1, k * yb.shape[1])
        loss.backward()
        opt.step()
        if isinstance(sched, torch.optim.lr_scheduler.OneCycleLR):
            sched.step()
        tot += float(loss.detach()) * k
        counted += k
    return tot, counted


#: the training settings a network predictor gets by default
DEFAULT_TRAINING = Training()


class NetworkPredictor(Predictor):
    """Base of the neural predictors: standardisation, targets, training loop, save/load.

    Every subclass lists its hyperparameters in its own keyword-only ``__init__`` (no ``**kwargs``), which only
    stores them: its architecture, and the parameters common to every network:

    * ``target``: ``"absolute"`` or ``"increment"`` (``tau(t+1) - tau(t)``, forecast tasks only);
    * ``inputs``: ``"raw"`` (default: the window as it is), ``"trig"`` (``sin q``, ``cos q`` of every step
      appended, :class:`TrigInput`) or ``"auto"`` (``"trig"`` in inverse dynamics, ``"raw"`` in the forecasts);
    * ``linear_skip`` (default True): a linear path over the whole window (after ``inputs``) added to the network's
      output and initialised at the ridge solution (ARX on the raw window), see :class:`SkipNet`; False gives the
      bare architecture of the paper; ``"auto"``: in the forecasts only;
    * ``fast``: the pruned last-step evaluation where the network has one (same results as the plain evaluation);
    * ``seed``: weight initialisation, batch order, dropout and the ``max_train_windows`` subset;
    * ``training``: a :class:`learners.training.Training` (budget, optimiser, convergence criterion, threads,
      device, progress bar).

    Subclasses implement ``_build_module(n_features, n_joints) -> nn.Module`` taking ``(B, F, W)``.
    """

    family = "network"

    is_network = True

    # --- hooks -------------------------------------------------------------------------------------------------
    def _build_module(self, n_features: int, n_joints: int) -> nn.Module:  # pragma: no cover - abstract
        raise NotImplementedError

    def _skip_mask(self, n_features: int, n_joints: int, window: int) -> torch.Tensor | None:
        """Which input features the skip path of each output may use (None: all)."""
        return None

    def _trig(self) -> bool:
        """Are ``sin q, cos q`` network inputs (:class:`TrigInput`)? ``inputs="auto"``: in inverse dynamics."""
        if self.inputs not in INPUTS:
            raise ValueError(f"{type(self).__name__}: inputs must be one of {INPUTS}, got {self.inputs!r}")
        return self.inputs == "trig" or (self.inputs == "auto" and self.task_ == "inverse_dynamics")

    def _skip(self) -> bool:
        """Is there a linear skip path? ``linear_skip="auto"``: in the forecast tasks, where the torque history
        makes the linear (ARX) fit the right start; not in inverse dynamics, where that fit is a weak linear model
        of a function trigonometric in ``q`` (UR10e: ARX 36-42 Nm against the rigid body's 10-11.5)."""
        if self.linear_skip not in (True, False, "auto"):
            raise ValueError(f"{type(self).__name__}: linear_skip must be True, False or 'auto', got "
                             f"{self.linear_skip!r}")
        return self.linear_skip is True or (self.linear_skip == "auto" and is_forecast(self.task_))

    def _module(self, n_features: int, n_joints: int) -> nn.Module:
        trig = self._trig()
        f = n_features + (2 * n_joints if trig else 0)
        net = self._build_module(f, n_joints)
        if self._skip():
            net = SkipNet(net, f, self.window_, n_joints, self._skip_mask(f, n_joints, self.window_))
        if trig:
            net = TrigInput(net, n_joints, self.x_scaler_.mean[:n_joints], self.x_scaler_.std[:n_joints])
        return net

    def _needs_tau_last(self, task: str) -> bool:
        return self.target == "increment"

    def _offset(self, ws: WindowSet) -> np.ndarray:
        """What is added to the network output [Nm]: 0 (absolute target) or tau(t) (increment)."""
        if self.target == "increment":
            return np.asarray(ws.tau_last, dtype=np.float64)
        return np.zeros(ws.y.shape, dtype=np.float64)

    def _training(self) -> Training:
        tr = self.training
        if not isinstance(tr, Training):
            raise ValueError(f"{type(self).__name__}: training must be a learners.training.Training, got "
                             f"{type(tr).__name__} (learners.registry.make maps flat settings onto one)")
        return tr

    def _resolve_train_mode(self, subset: bool) -> str:
        """"window" or "sequence" for the built module (:mod:`learners.sequence`); ``subset``: only some training
        windows are used (``max_train_windows``), where slices of whole runs would mostly compute unused steps."""
        mode = self._training().train_mode
        if mode == "window":
            return "window"
        rf = receptive_field(self.module_)
        exact = rf is not None and rf <= self.window_
        if mode == "sequence" and not exact:
            why = ("it has no finite receptive field (recurrent)" if rf is None else
                   f"its receptive field of {rf} steps exceeds the window of {self.window_}: a pass over a slice "
                   f"would see beyond the window, a longer-context model")
            raise ValueError(f"{type(self).__name__}: train_mode='sequence' needs a causal convolutional network "
                             f"that sees only its window, but {why}; use train_mode='window'"
                             + (f" or a window of at least {rf}" if rf is not None else ""))
        if mode == "auto" and (not exact or subset):
            return "window"
        return "sequence"

    # --- fit / predict -----------------------------------------------------------------------------------------
    def fit(self, train: WindowSet, val: WindowSet | None = None) -> NetworkPredictor:
        """Train on ``train`` (early stopping on ``val``, else on the last ``training.val_fraction`` of ``train``).
        Threads and torch's random state are scoped to this call (:func:`learners.training.fit_scope`)."""
        tr = self._training()
        if self.target not in TARGETS:
            raise ValueError(f"{type(self).__name__}: target must be one of {TARGETS}, got {self.target!r}")
        if self.target == "increment" and not is_forecast(train.task):
            raise ValueError(f"{type(self).__name__}: target='increment' needs the forecast task (tau(t) in the "
                             f"input), got task {train.task!r}")
        self._check_fit(train, val, need_tau_last=self._needs_tau_last(train.task))
        device = resolve_device(tr.device)
        with fit_scope(tr.n_threads, self.seed, device):
            self._fit(train, val, tr, device)
        return self

    def _fit(self, train: WindowSet, val: WindowSet | None, tr: Training, device: str) -> None:
        rng = np.random.default_rng(self.seed)
        idx_train = np.arange(len(train))
        if val is None:
            n_val = int(round(len(train) * tr.val_fraction))
            idx_val, idx_train = idx_train[len(train) - n_val:], idx_train[:len(train) - n_val]
        subsampled = tr.max_train_windows is not None and idx_train.size > tr.max_train_windows
        if subsampled:
            idx_train = np.sort(rng.choice(idx_train, size=tr.max_train_windows, replace=False))
        if idx_train.size == 0:
            raise ValueError(f"{type(self).__name__}: no training windows left")

        self.task_ = train.task
        self.n_joints_ = train.n_joints
        self.window_ = int(train.x.shape[1])
        self.n_features_ = int(train.x.shape[2])
        off = self._offset(train)
        target = np.asarray(train.y, dtype=np.float64) - off
        self.x_scaler_ = Standardizer.fit_windows(train.x, idx_train)
        self.y_scaler_ = Standardizer.fit(target[idx_train])
        xt = to_channels_first(train.x, self.x_scaler_, idx_train)
        yt = torch.from_numpy(self.y_scaler_.transform(target[idx_train]).astype(np.float32))
        if val is not None:
            xv = to_channels_first(val.x, self.x_scaler_)
            yv = torch.from_numpy(self.y_scaler_.transform(val.y - self._offset(val)).astype(np.float32))
        elif idx_val.size:
            xv = to_channels_first(train.x, self.x_scaler_, idx_val)
            yv = torch.from_numpy(self.y_scaler_.transform(target[idx_val]).astype(np.float32))
        else:
            xv = yv = None
        self.module_ = self._module(self.n_features_, self.n_joints_)  # torch's stream seeded by fit_scope
        untrained = None
        skip = getattr(self.module_, "inner", self.module_)
        if isinstance(skip, SkipNet):
            untrained = _evaluate(self.module_, xv, yv) if xv is not None else _evaluate(self.module_, xt, yt)
            feats = self.module_.features if isinstance(self.module_, TrigInput) else None
            self.skip_alpha_ = init_skip(skip, xt, yt, xv, yv, seed=self.seed, features=feats)
        mode = self._resolve_train_mode(subsampled)
        slices = None
        if mode == "sequence":
            slices = make_slices(train, self.x_scaler_, self.y_scaler_.transform(target).astype(np.float32),
                                 idx_train)
        report = train_module(self.module_, xt, yt, xv, yv, lr=tr.lr, batch_size=tr.batch_size,
                              max_epochs=tr.max_epochs, patience=tr.patience,
                              min_rel_improvement=tr.min_rel_improvement, lr_schedule=tr.lr_schedule,
                              weight_decay=tr.weight_decay, seed=self.seed, progress=tr.progress,
                              desc=self.name or type(self).__name__, epoch_windows=tr.epoch_windows,
                              device=device, untrained_val_loss=untrained, slices=slices)
        self.train_mode_ = mode
        self.training_ = {**report.to_dict(), "train_mode": mode}
        self.history_ = report.history
        if report.failed:
            raise TrainingFailed(report.stop_reason, report)

    def predict_standardised(self, ws: WindowSet, chunk: int = 8192) -> np.ndarray:
        """Raw network output (standardised target units) ``(B, n)``."""
        self._check(ws, need_tau_last=self._needs_tau_last(getattr(ws, "task", None)))
        self.module_.eval()
        out = np.empty((len(ws), self.n_joints_), dtype=np.float32)
        with torch.inference_mode():
            for s in range(0, len(ws), chunk):
                xt = to_channels_first(ws.x[s:s + chunk], self.x_scaler_)
                out[s:s + xt.shape[0]] = forward_rows(self.module_, xt).numpy()
        return out

    def predict(self, ws: WindowSet) -> np.ndarray:
        """Joint torques at t+1 [Nm], ``(B, n)``."""
        z = self.predict_standardised(ws)
        return self.y_scaler_.inverse(z) + self._offset(ws)

    @property
    def n_parameters_(self) -> int:
        return sum(p.numel() for p in self.module_.parameters())

    # --- save / load -------------------------------------------------------------------------------------------
    def _get_state(self) -> dict[str, Any]:
        return {"task_": self.task_, "n_joints_": self.n_joints_, "window_": self.window_,
                "n_features_": self.n_features_, "history_": self.history_, "training_": self.training_,
                "x_scaler_": (self.x_scaler_.mean, self.x_scaler_.std),
                "y_scaler_": (self.y_scaler_.mean, self.y_scaler_.std),
                "module_": {k: v.detach().cpu().clone() for k, v in self.module_.state_dict().items()}}

    def _set_state(self, state: dict[str, Any]) -> None:
        for k in ("task_", "n_joints_", "window_", "n_features_", "history_"):
            setattr(self, k, state[k])
        self.training_ = state.get("training_")
        self.x_scaler_ = Standardizer(*state["x_scaler_"])
        self.y_scaler_ = Standardizer(*state["y_scaler_"])
        self.module_ = self._module(self.n_features_, self.n_joints_)
        self.module_.load_state_dict(state["module_"])
        self.module_.eval()
