"""Streaming (controller-rate) inference: one new sample per call, ``step(sample) -> torque (n,)`` [Nm].

A controller calls the predictor once per control period with the newest window row (the row the window contract
of :mod:`learners.windows` puts last: forecast ``[q, qd, qdd, tau](t)``; forecast_planned ``[q, qd, qdd](t+1),
tau(t)``; inverse dynamics ``[q, qd, qdd](t+1)``; raw units, a float array of ``F`` values) and gets the torque at
``t+1`` [Nm] that the fitted predictor's batch ``predict`` gives on the window ending with that row. Until ``window``
samples have been seen there is no full window and ``step`` returns NaN (``ready`` says when it is valid);
:meth:`StreamingPredictor.reset` starts a new stream (a new clip). A runtime is a snapshot of the fitted weights
(refitting the predictor does not change it). :func:`streaming` picks the runtime for a fitted predictor:

* :class:`ExactStreamTCN` (``kind = "exact-stream"``): a causal conv network whose receptive field fits the window
  (``cnn_tcn_rf``; ``cnn_tcn_opt`` at window 16). By the sequence-mode argument (:mod:`learners.sequence`) such a
  network computes at step ``t`` of a long sequence exactly what it computes on the window ending at ``t``, so
  every layer keeps its past activations and each call computes only the newest time step of each layer. Layout:
  a conv of kernel ``k`` and dilation ``d`` keeps ``d`` phase buffers of ``k`` slots (the newest value overwrites
  the oldest slot; the ``k`` rotations of the tap order are ``k`` precomputed weight layouts, so nothing is ever
  shifted), each buffer ends in a constant 1 that carries the bias into the product, and the residual of a block
  rides through its second conv (``relu(u) + res = max(u + res, res)``). ``cnn_tcn_rf``: 17 NumPy calls per step,
  8 of them vector-matrix products; the jointwise ``cnn_tcn_opt`` runs its six nets as one batched product
  (``np.vecmat``) per layer.
* :class:`WindowTCN` (``kind = "window-numpy"``): the paper's CNN-TCN (63-step field > 16-step window: the start of
  each window is zero padding, so it is no streaming model) and the other TCNs. The window is a ring buffer (the new
  sample is written, nothing re-copied) and the single-window forward of :meth:`learners.tcn.TCNNet.forward_last`
  (only the positions the last output depends on) is one matrix product per convolution: every layer is a
  zero-padded ``(pad + L, C + 1)`` buffer whose last column is a constant 1 (the bias rides in the product; the
  padding rows, all 0, contribute nothing), the ``im2col`` matrix is a strided view of it (``ndarray.dot`` gathers
  it), each product writes straight into the next layer's buffer, and the convs with at most 2 outputs are one
  flattened vector-matrix product (OpenBLAS is slow on 2-row products). The two bottom layers keep their
  padding-free positions between calls (exact, see :class:`WindowTCN`). 30 NumPy calls for the paper CNN-TCN.
* :class:`LinearStream` (``kind = "exact-linear"``): ARX, one float64 product of the flattened window.
* :class:`NumpyWindowAdapter` (``kind = "numpy-window"``): a ring buffer + :class:`learners.export.NumpyTCN` on the
  window, for the TCNs the two runtimes above do not cover (a jointwise net whose field exceeds the window).
* :class:`WindowAdapter` (``kind = "adapter"``): any other fitted predictor: a ring buffer + the predictor's own
  ``predict`` on a one-window :class:`~learners.windows.WindowSet` (so latency can be measured for all).

Folded into the network runtimes, so that ``step`` returns torques [Nm] equal to the batch ``predict``: the input
standardisation (into the first layer's and the skip path's weights, with per-tap constants so that zero padding
stays zero in standardised units), ``sin q, cos q`` of :class:`~learners.trainer.TrigInput` (computed per sample),
the linear skip path of :class:`~learners.trainer.SkipNet` (one product over the window ring, merged with the front
conv where there is one) and its gate, the target scaling (``y_std``), and the increment target's ``tau(t)``
(added from the sample, with ``y_mean``, in float64).

Precision: weights and activations are float32 (the networks are trained and batch-predicted in float32; float64
costs 1.3-2x per product here); the final ``+ y_mean (+ tau(t))`` is float64. The outputs agree with the batch
``predict`` to float32 rounding: ``max |step - predict| <= 1e-6 max(1 Nm, max |predict|)`` (tested), typically
2-7e-7, the same size as the batch ``predict``'s own distance to a float64 evaluation of the network (and as the
difference between ``predict`` on one window and on many); an absolute 1e-6 Nm is below float32 resolution at
torques of tens of Nm. A NaN in the window gives NaN, as ``predict`` does.

No per-call allocation except the returned ``(n,)`` float64 array (pass ``out=`` to avoid that one too); one
thread: the products are small enough that BLAS threading would only add overhead (run under
``threadpoolctl.threadpool_limits(1)``). Latencies: :mod:`benchmark.tools.latency`.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np

from learners.windows import WindowSet, is_forecast

#: the compute type of the network runtimes (see the module docstring, "Precision")
DTYPE = np.float32


class StreamingPredictor:
    """One new sample per call. Subclasses fill ``window``, ``n_features``, ``n_joints``, ``task`` and implement
    :meth:`step` and :meth:`reset`.

    ``kind``: ``"exact-stream"`` | ``"window-numpy"`` | ``"exact-linear"`` | ``"numpy-window"`` | ``"adapter"``.
    """

    kind: str = "abstract"
    window: int
    n_features: int
    n_joints: int
    task: str

    def __init__(self) -> None:
        self._t = 0

    @property
    def ready(self) -> bool:
        """Has a full window been seen (is the output of the last :meth:`step` valid)?"""
        return self._t >= self.window

    @property
    def samples_seen(self) -> int:
        """Samples pushed since the last :meth:`reset`."""
        return self._t

    def reset(self) -> None:
        """Forget the stream (a new clip starts): the next ``window - 1`` calls return NaN."""
        self._t = 0

    def step(self, sample: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:  # pragma: no cover
        """Push one window row ``sample`` (F,) (raw units, the window contract's feature layout) and return the
        torque at ``t+1`` [Nm] ``(n,)`` float64 (into ``out`` if given); NaN until ``window`` samples are seen."""
        raise NotImplementedError

    def run(self, samples: np.ndarray) -> np.ndarray:
        """:meth:`step` over the rows of ``samples`` (T, F), continuing the stream: ``(T, n)`` [Nm], NaN rows where
        no full window had been seen yet."""
        samples = np.asarray(samples, dtype=np.float64)
        if samples.ndim != 2 or samples.shape[1] != self.n_features:
            raise ValueError(f"{type(self).__name__}: expected samples of shape (T, {self.n_features}), got "
                             f"{samples.shape}")
        out = np.empty((samples.shape[0], self.n_joints))
        for i in range(samples.shape[0]):
            self.step(samples[i], out[i])
        return out

    def _nan(self, out: np.ndarray | None) -> np.ndarray:
        if out is None:
            return np.full(self.n_joints, np.nan)
        out[...] = np.nan
        return out

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(kind={self.kind!r}, task={self.task!r}, window={self.window}, "
                f"n_features={self.n_features}, n_joints={self.n_joints})")


# --- the fitted network, as plain arrays ----------------------------------------------------------------------------
class _NetSpec:
    """One TCNNet as float64 arrays: ``idx`` (its input features among the ``F'`` standardised ones), ``front``
    (w (C0, F_g, k0), b) or None, ``blocks`` [(w1, b1, w2, b2, wd, bd)], ``head`` (w (n_g, C), b), ``outs`` (which
    of the ``n`` outputs it produces), ``dilations``, ``kernel``, ``channels``."""

    def __init__(self, net: Any, idx: np.ndarray, outs: np.ndarray) -> None:
        def a(t: Any) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float64)

        self.idx = np.asarray(idx, dtype=np.int64)
        self.outs = np.asarray(outs, dtype=np.int64)
        self.dilations = tuple(int(d) for d in net.dilations)
        self.kernel = int(net.kernel_size)
        self.can_prune = bool(net.can_prune)
        self.receptive_field = int(net.receptive_field)
        self.front = None if net.front is None else (a(net.front.weight), a(net.front.bias))
        self.blocks = []
        for blk in net.blocks:
            down = blk.downsample
            self.blocks.append((a(blk.conv1.weight), a(blk.conv1.bias), a(blk.conv2.weight), a(blk.conv2.bias),
                                None if down is None else a(down.weight)[:, :, 0],
                                None if down is None else a(down.bias)))
        self.channels = self.blocks[0][0].shape[0]
        self.head = (a(net.head.weight), a(net.head.bias))


class _Spec:
    """A fitted (CNN-)TCN predictor unwrapped: input map, skip path, nets, output scaling (all float64)."""

    def __init__(self, predictor: Any) -> None:
        from learners.tcn import JointwiseTCNNet, TCNNet
        from learners.trainer import NetworkPredictor, SkipNet, TrigInput

        if not isinstance(predictor, NetworkPredictor):
            raise ValueError(f"{type(predictor).__name__} is not one network predictor")
        predictor._check_fitted()
        if type(predictor)._offset is not NetworkPredictor._offset:
            raise ValueError(f"{type(predictor).__name__} adds a model-based offset; not a plain network")
        module = predictor.module_
        self.window = int(predictor.window_)
        self.n_features = int(predictor.n_features_)
        self.n_joints = n = int(predictor.n_joints_)
        self.task = predictor.task_
        self.increment = predictor.target == "increment"
        self.trig = 0
        if isinstance(module, TrigInput):
            self.trig = module.n
            module = module.inner
        self.n_in = self.n_features + 2 * self.trig  # F': the network's input features
        self.skip = None
        self.gate = np.ones(n)
        if isinstance(module, SkipNet):
            w = module.skip.weight.detach() * (1.0 if module.mask is None else module.mask)
            self.skip = (w.numpy().astype(np.float64), module.skip.bias.detach().numpy().astype(np.float64))
            self.gate = module.gate.detach().numpy().astype(np.float64)
            module = module.net
        if isinstance(module, TCNNet):
            self.nets = [_NetSpec(module, np.arange(self.n_in), np.arange(n))]
            self.jointwise = False
        elif isinstance(module, JointwiseTCNNet):
            self.nets = [_NetSpec(net, np.asarray(idx), np.array([g]))
                         for g, (net, idx) in enumerate(zip(module.nets, module.index))]
            self.jointwise = True
        else:
            raise ValueError(f"not a TCN network: {type(module).__name__}")
        mean = np.zeros(self.n_in)
        scale = np.ones(self.n_in)  # 1 / std; the trig channels are appended after standardisation
        mean[:self.n_features] = predictor.x_scaler_.mean
        scale[:self.n_features] = 1.0 / predictor.x_scaler_.std
        self.x_mean, self.x_scale = mean, scale
        self.y_mean = np.asarray(predictor.y_scaler_.mean, dtype=np.float64)
        self.y_std = np.asarray(predictor.y_scaler_.std, dtype=np.float64)
        self.receptive_field = self.nets[0].receptive_field

    def fold(self, w: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A linear map ``w`` (C_out, |idx|) on standardised features ``idx`` as ``(weights (|idx|, C_out) on the
        raw features, the constant (C_out,) it adds)``: ``w z = (w s) x - (w s) m``."""
        ws = w * self.x_scale[idx]
        return ws.T, -(ws @ self.x_mean[idx])

    def skip_rows(self, row_len: int) -> np.ndarray | None:
        """The skip path, scaled by ``y_std``, as weights ``(W row_len, n)`` on the time-major ring rows
        ``[x' (F'), 1, ...]`` (per row its standardisation constant on the 1; the bias on the newest row's 1)."""
        if self.skip is None:
            return None
        a, b = self.skip
        w, f = self.window, self.n_in
        out = np.zeros((w * row_len, self.n_joints))
        a3 = a.reshape(self.n_joints, f, w) * self.y_std[:, None, None]  # channels-first flattening f * W + w
        for r in range(w):
            wt, c = self.fold(a3[:, :, r], np.arange(f))
            out[r * row_len:r * row_len + f] = wt
            out[r * row_len + f] = c
        out[(w - 1) * row_len + f] += b * self.y_std
        return out

    def head_rows(self, offset: int, width: int) -> np.ndarray:
        """Head weights ``(width, n)`` for a buffer whose net ``g`` features start at ``offset + g C``, scaled by
        ``gate y_std`` (the biases are returned separately by :meth:`head_bias`)."""
        out = np.zeros((width, self.n_joints))
        for g, net in enumerate(self.nets):
            c = net.channels
            hw, _ = net.head
            scale = (self.gate * self.y_std)[net.outs]
            out[offset + g * c:offset + (g + 1) * c, net.outs] = hw.T * scale
        return out

    def head_bias(self) -> np.ndarray:
        b = np.zeros(self.n_joints)
        for net in self.nets:
            b[net.outs] = net.head[1] * (self.gate * self.y_std)[net.outs]
        return b


class _Ring:
    """Doubled ring buffer of the last ``W`` samples as float rows ``[x (F), sin q, cos q (trig), 1]``: sample
    ``t`` is written to rows ``t mod W`` and ``t mod W + W`` (one broadcast copy through a precomputed view), so the
    window ``t - W + 1 .. t`` is always the contiguous slice ``[t mod W + 1, t mod W + W]`` (no re-copying)."""

    def __init__(self, window: int, n_features: int, trig: int = 0, ones: bool = True,
                 dtype: type = DTYPE) -> None:
        self.window, self.n_features, self.trig = window, n_features, trig
        self.width = n_features + 2 * trig + (1 if ones else 0)
        self.buf = np.zeros((2 * window, self.width), dtype=dtype)
        if ones:
            self.buf[:, -1] = 1.0
        item = self.buf.itemsize
        row = self.width * item
        st = np.lib.stride_tricks.as_strided

        def pair(phi: int, a: int, b: int) -> np.ndarray:
            return st(self.buf[phi, a:b], shape=(2, b - a), strides=(window * row, item))

        f = n_features
        self.x_views = [pair(p, 0, f) for p in range(window)]
        self.sin_views = [pair(p, f, f + trig) for p in range(window)] if trig else None
        self.cos_views = [pair(p, f + trig, f + 2 * trig) for p in range(window)] if trig else None
        self.windows = [self.buf[p + 1:p + 1 + window] for p in range(window)]  # (W, width) after writing at p
        self.flat = [w.reshape(-1) for w in self.windows]

    def last_rows(self, phi: int, k: int) -> np.ndarray:
        """The newest ``k`` rows after writing at ``phi``, flattened (contiguous view)."""
        return self.buf[phi + self.window - k + 1:phi + self.window + 1].reshape(-1)

    def reset(self) -> None:
        self.buf[:, :self.n_features + 2 * self.trig] = 0.0


def _write(ring: _Ring, phi: int, sample: np.ndarray) -> None:
    np.copyto(ring.x_views[phi], sample)
    if ring.trig:
        q = sample[:ring.trig]
        np.sin(q, out=ring.sin_views[phi])
        np.cos(q, out=ring.cos_views[phi])


class _NetworkStream(StreamingPredictor):
    """Common part of the two network runtimes: ring, per-phase programs (lists of prepared NumPy calls), the
    float64 output offset."""

    def _setup(self, spec: _Spec) -> None:
        StreamingPredictor.__init__(self)
        self.window, self.n_features, self.n_joints, self.task = (spec.window, spec.n_features, spec.n_joints,
                                                                  spec.task)
        self.receptive_field = spec.receptive_field
        self._ring = _Ring(spec.window, spec.n_features, spec.trig)
        self._o32 = np.zeros(spec.n_joints, dtype=DTYPE)
        self._y_mean = spec.y_mean.copy()
        n = spec.n_joints
        self._tau = slice(3 * n, 4 * n) if spec.increment else None
        self._progs: list[list[Any]] = []
        self._period = spec.window

    def step(self, sample: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """See :meth:`StreamingPredictor.step`."""
        t = self._t
        tau = t % self._period
        self._t = t + 1
        ring = self._ring
        phi = tau % ring.window
        np.copyto(ring.x_views[phi], sample)
        if ring.trig:
            q = sample[:ring.trig]
            np.sin(q, out=ring.sin_views[phi])
            np.cos(q, out=ring.cos_views[phi])
        for op in self._progs[tau]:
            op()
        if t + 1 < ring.window:
            return self._nan(out)
        if out is None:
            res = np.add(self._o32, self._y_mean)
        else:
            res = np.add(self._o32, self._y_mean, out)
        if self._tau is not None:
            np.add(res, sample[self._tau], res)
        return res

    def _clear(self) -> None:  # pragma: no cover - per subclass
        raise NotImplementedError

    def reset(self) -> None:
        """See :meth:`StreamingPredictor.reset` (buffers zeroed; the constant-1 columns kept)."""
        StreamingPredictor.reset(self)
        self._ring.reset()
        self._clear()

    @property
    def n_calls(self) -> int:
        """NumPy calls per step in the steady state (the sample write and the output add included)."""
        extra = 1 + (2 if self._ring.trig else 0) + 1 + (1 if self._tau is not None else 0)
        return max(len(p) for p in self._progs) + extra


def _batched_mm(a: np.ndarray, w: np.ndarray, out: np.ndarray) -> Any:
    """``out[g] = a[g] @ w[g]`` for the G nets as one prepared call: ``np.vecmat`` (a gufunc, NumPy >= 2.2; ~7%
    below the batched ``np.matmul`` here), else ``np.matmul`` on ``(G, 1, K)`` views."""
    vecmat = getattr(np, "vecmat", None)
    if vecmat is not None:
        return partial(vecmat, a, w, out)
    return partial(np.matmul, a[:, None, :], w, out[:, None, :])


def _as32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=DTYPE)


class _Ops:
    """Prepared NumPy calls (``functools.partial`` of C functions: ~0.1 us to call; the partial holds its arrays),
    in their cheapest forms here: bound ``ndarray.dot`` with a positional ``out``; ReLU / max as ``np.fmax`` with an
    array operand and a positional ``out`` (0.4 us against 0.8-1.4 us for ``np.maximum(a, 0.0, out=a)``).

    ``np.fmax`` returns the other operand where one is NaN, so it is used only where NaN reaches the output anyway
    (``fast_nan=True``: the network has a skip path, a dense product over the whole window, so a NaN anywhere in the
    window gives NaN, as in the batch ``predict``); otherwise the NaN-propagating ``np.maximum``."""

    def __init__(self, fast_nan: bool) -> None:
        self.fast_nan = fast_nan
        self._zeros: dict[tuple[int, ...], np.ndarray] = {}

    def zeros(self, shape: tuple[int, ...]) -> np.ndarray:
        if shape not in self._zeros:
            self._zeros[shape] = np.zeros(shape, dtype=DTYPE)
        return self._zeros[shape]

    def mm(self, a: np.ndarray, w: np.ndarray, out: np.ndarray) -> Any:
        """``out = a @ w`` (``a`` may be a strided view: ``dot`` gathers it)."""
        return partial(a.dot, w, out)

    def max(self, a: np.ndarray, b: np.ndarray, out: np.ndarray) -> Any:
        """``out = max(a, b)`` elementwise."""
        if self.fast_nan:
            return partial(np.fmax, a, b, out)
        return partial(np.maximum, a, b, out=out)

    def relu(self, a: np.ndarray, out: np.ndarray | None = None) -> Any:
        """``out = max(a, 0)`` (in place by default)."""
        return self.max(a, self.zeros(a.shape), a if out is None else out)


# --- exact streaming (receptive field <= window) --------------------------------------------------------------------
class ExactStreamTCN(_NetworkStream):
    """Exact streaming runtime of a TCN / CNN-TCN / jointwise CNN-TCN whose receptive field fits its window.

    Each call computes only the newest time step of every layer (see the module docstring for the layout); the
    output equals the batch ``predict`` on the window ending at the new sample. ``ValueError`` where the field
    exceeds the window (use :class:`WindowTCN`); ``NotImplementedError`` for layouts it does not cover (a TCN
    without the front conv whose first dilation is not 1, or a jointwise one without the front conv)."""

    kind = "exact-stream"

    def __init__(self, predictor: Any) -> None:
        """Lay out the buffers and compile one straight-line program per phase of the ring.

        Long on purpose (one compiler pass, not steps to split): the buffer layout, the per-phase weight views and
        the program are built from the same ~30 locals (kernel, channels, dilations, ring width, period, batched
        or not, negative residuals) and closures over them; a split would pass all of them along and hide which
        buffer each compiled op writes."""
        spec = predictor if isinstance(predictor, _Spec) else _Spec(predictor)
        if spec.receptive_field > spec.window:
            raise ValueError(f"receptive field {spec.receptive_field} > window {spec.window}: the network is not a "
                             "streaming model (past activations depend on the window start); use WindowTCN")
        self._setup(spec)
        nets = spec.nets
        g_n = len(nets)
        net0 = nets[0]
        k, c = net0.kernel, net0.channels
        ds = net0.dilations
        front = net0.front is not None
        if not front and (g_n > 1 or ds[0] != 1):
            raise NotImplementedError("exact streaming without the front conv needs one net and dilation 1 first")
        self._batched = batched = g_n > 1
        ring = self._ring
        rw = ring.width  # F' + 1
        f_in = spec.n_in
        w = spec.window
        self._period = math.lcm(w, *(d * k for d in ds))

        # -- buffers: per block and phase, conv1 input (G, k C_in + 1) and conv2 input (G, 2 k C + 1), last = 1
        def ones_buf(width: int) -> np.ndarray:
            b = np.zeros((g_n, width), dtype=DTYPE)
            b[:, -1] = 1.0
            return b

        c0 = net0.front[0].shape[0] if front else f_in
        cins = [c0] + [c] * (len(ds) - 1)
        self._in = [[ones_buf(k * cins[i] + 1) for _ in range(d)] if (i > 0 or front) else None
                    for i, d in enumerate(ds)]
        self._mid = [[ones_buf(2 * k * c + 1) for _ in range(d)] for d in ds]
        ns = spec.n_joints if spec.skip is not None else 0
        # the front conv and the skip path as one product over the window (one net with a skip path)
        merged = front and not batched and ns > 0
        lh = max(g_n * c, c0 if merged else 0)
        self._hb = np.zeros(1 + lh + ns, dtype=DTYPE)
        self._hb[0] = 1.0
        h_view = self._hb[1 + lh - g_n * c:1 + lh].reshape(g_n, c)

        # -- weights
        def conv1_w(i: int, r: int) -> np.ndarray:
            """Block i's conv1 for rotation r: (G, k C_in + 1, 2 C) -> [pre-activation, residual]."""
            cin = cins[i]
            out = np.zeros((g_n, k * cin + 1, 2 * c))
            for g, net in enumerate(nets):
                w1, b1, _, _, wd, bd = net.blocks[i]
                for s in range(k):
                    tap = k - 1 - (r - s) % k
                    out[g, s * cin:(s + 1) * cin, :c] = w1[:, :, tap].T
                out[g, r * cin:(r + 1) * cin, c:] = np.eye(c) if wd is None else wd.T
                out[g, -1, :c] = b1
                if bd is not None:
                    out[g, -1, c:] = bd
            return _as32(out)

        def conv1_raw() -> np.ndarray:
            """Block 0's conv1 on the newest k raw ring rows (no front conv; one net): (k rw, 2 C), folded."""
            w1, b1, _, _, wd, bd = net0.blocks[0]
            idx = np.arange(f_in)
            out = np.zeros((k * rw, 2 * c))
            for tap in range(k):
                wt, cst = spec.fold(w1[:, :, tap], idx)
                out[tap * rw:tap * rw + f_in, :c] = wt
                out[tap * rw + f_in, :c] = cst
            wr, cr = spec.fold(np.eye(f_in) if wd is None else wd, idx)
            out[(k - 1) * rw:(k - 1) * rw + f_in, c:] = wr
            out[(k - 1) * rw + f_in, c:] = cr + (0.0 if bd is None else bd)
            out[(k - 1) * rw + f_in, :c] += b1
            return _as32(out)

        def conv2_w(i: int, r: int) -> np.ndarray:
            out = np.zeros((g_n, 2 * k * c + 1, c))
            for g, net in enumerate(nets):
                _, _, w2, b2, _, _ = net.blocks[i]
                for s in range(k):
                    tap = k - 1 - (r - s) % k
                    out[g, 2 * s * c:2 * s * c + c] = w2[:, :, tap].T
                out[g, 2 * r * c + c:2 * (r + 1) * c] = np.eye(c)
                out[g, -1] = b2
            return _as32(out)

        w1s = [[conv1_w(i, r) for r in range(k)] if (i > 0 or front) else conv1_raw() for i in range(len(ds))]
        w2s = [[conv2_w(i, r) for r in range(k)] for i in range(len(ds))]
        # residual may be negative (downsample, or the raw input): the block's outer ReLU is then needed
        neg_res = [net0.blocks[i][4] is not None or (i == 0 and not front) for i in range(len(ds))]

        skip = spec.skip_rows(rw)
        if front:
            k0 = net0.front[0].shape[2]
            wf = np.zeros((k0 * rw, g_n * c0))
            for g, net in enumerate(nets):
                fw, fb = net.front
                for tap in range(k0):
                    wt, cst = spec.fold(fw[:, :, tap], net.idx)
                    rows = tap * rw + net.idx
                    wf[rows, g * c0:(g + 1) * c0] = wt
                    wf[tap * rw + f_in, g * c0:(g + 1) * c0] += cst
                wf[(k0 - 1) * rw + f_in, g * c0:(g + 1) * c0] += fb
            if merged:
                wfs = np.zeros((w * rw, c0 + ns))
                wfs[(w - k0) * rw:, :c0] = wf
                wfs[:, c0:] = skip
                self._wf = _as32(wfs)
            else:
                self._wf = _as32(wf)
                self._ftmp = np.zeros((g_n, c0), dtype=DTYPE)
        self._wskip = None if (skip is None or merged) else _as32(skip)
        wh = spec.head_rows(1 + lh - g_n * c, 1 + lh + ns)
        wh[0] = spec.head_bias()
        if ns:
            wh[1 + lh:] = np.eye(ns)
        self._wh = _as32(wh)

        # -- programs, one per phase t mod period
        ops = _Ops(spec.skip is not None)
        for tau in range(self._period):
            phi = tau % w
            prog: list[Any] = []
            pr = [(tau % d, (tau // d) % k) for d in ds]
            if front:
                p0, r0 = pr[0]
                slot = self._in[0][p0][:, r0 * c0:(r0 + 1) * c0]
                if merged:
                    prog.append(ops.mm(ring.flat[phi], self._wf, self._hb[1 + lh - c0:]))
                    prog.append(ops.relu(self._hb[1 + lh - c0:1 + lh], slot[0]))
                else:
                    prog.append(ops.mm(ring.last_rows(phi, k0), self._wf, self._ftmp.reshape(-1)))
                    prog.append(ops.relu(self._ftmp, slot))
            if self._wskip is not None:
                prog.append(ops.mm(ring.flat[phi], self._wskip, self._hb[1 + lh:]))
            for i in range(len(ds)):
                p, r = pr[i]
                mid = self._mid[i][p]
                pair = mid[:, 2 * r * c:2 * (r + 1) * c]
                s_r = mid[:, 2 * r * c:2 * r * c + c]
                x_r = mid[:, 2 * r * c + c:2 * (r + 1) * c]
                if i + 1 < len(ds):
                    pn, rn = pr[i + 1]
                    dest = self._in[i + 1][pn][:, rn * c:(rn + 1) * c]
                else:
                    dest = h_view
                if not batched:  # one net: vector-matrix products on the 1-D rows
                    pair, s_r, x_r, dest = pair[0], s_r[0], x_r[0], dest[0]
                if self._in[i] is None:  # block 0 on the raw ring rows
                    prog.append(ops.mm(ring.last_rows(phi, k), w1s[0], pair))
                elif batched:
                    prog.append(_batched_mm(self._in[i][p], w1s[i][r], pair))
                else:
                    prog.append(ops.mm(self._in[i][p][0], w1s[i][r][0], pair))
                if batched and not neg_res[i]:
                    # the whole (contiguous) buffer: older slots are ReLU outputs, the residuals >= 0, the 1 stays
                    prog.append(ops.relu(mid))
                else:
                    prog.append(ops.relu(s_r))
                if batched:
                    prog.append(_batched_mm(mid, w2s[i][r], dest))
                else:
                    prog.append(ops.mm(mid[0], w2s[i][r][0], dest))
                prog.append(ops.max(dest, x_r, dest))
                if neg_res[i]:
                    prog.append(ops.relu(dest))
            prog.append(ops.mm(self._hb, self._wh, self._o32))
            self._progs.append(prog)

    def _clear(self) -> None:
        for bufs in (self._in, self._mid):
            for per in bufs:
                for b in per or ():
                    b[:, :-1] = 0.0
        self._hb[1:] = 0.0
        self._o32[:] = 0.0


# --- the single-window forward (receptive field > window) ------------------------------------------------------------
def _conv_weights(taps: list[tuple[np.ndarray, np.ndarray | None]], bias: np.ndarray, positions: list[int],
                  rows: int, one_out: bool) -> np.ndarray:
    """Weights ``(rows (C_in + 1), len(positions) (C + 1))`` of a causal conv (undilated) evaluated at
    ``positions`` of an input of ``rows`` rows laid out ``[x (C_in), 1]``, zero padding before row 0 (a padded
    tap contributes nothing, not even its constant).

    ``taps[j]``: ``(weights (C_in, C), constant (C,) or None)`` of tap ``j`` (tap ``k - 1`` the newest) on a row;
    the bias goes on the newest tap's 1, and ``one_out`` makes the extra output column 1 (the next layer's 1)."""
    k = len(taps)
    cin, c = taps[0][0].shape
    out = np.zeros((rows * (cin + 1), len(positions) * (c + 1)))
    for q, p in enumerate(positions):
        cols = slice(q * (c + 1), q * (c + 1) + c)
        for j, (wt, cst) in enumerate(taps):
            row = p - (k - 1 - j)
            if row < 0:
                continue
            out[row * (cin + 1):row * (cin + 1) + cin, cols] = wt
            if cst is not None:
                out[row * (cin + 1) + cin, cols] += cst
        out[p * (cin + 1) + cin, cols] += bias
        if one_out:
            out[p * (cin + 1) + cin, q * (c + 1) + c] = 1.0
    return out


#: a conv with at most this many output positions, and input rows x outputs, is one flattened vector-matrix
#: product (no im2col gather; OpenBLAS is slow on 2-row products)
_DENSE_OUT, _DENSE_SIZE = 2, 4


class WindowTCN(_NetworkStream):
    """Single-window NumPy runtime of a (CNN-)TCN (one net, dilations that divide each other), one new sample per
    call: the pruned evaluation of :meth:`learners.tcn.TCNNet.forward_last` on the window ring, one matrix product
    per convolution (see the module docstring). Exact for any receptive field.

    ``reuse`` (default True): the two stride-1 layers at the bottom (the front conv's outputs and block 0's first
    conv, when the first dilation is 1) keep their values between calls. A position of such a layer whose own
    receptive field lies inside the window (no zero padding reached) has the same value in the window of the next
    step, one position earlier (the sequence-mode argument, layer by layer), so per call those layers compute only
    their newest position and the few positions near the window start that reach the zero padding (2 + 4 of 32 for
    the paper's CNN-TCN at W = 16); the rest is a one-row shift (two buffers used in turn, so each shift is one
    non-overlapping copy). The deeper layers see the padding almost everywhere and are recomputed."""

    kind = "window-numpy"

    def __init__(self, predictor: Any, reuse: bool = True) -> None:
        """Lay out the pruned-window buffers and compile one straight-line program per phase.

        Long on purpose (one compiler pass, as :class:`ExactStreamTCN`'s): the buffer layout, the reused prefix of
        each layer and the program come from the same locals (strides, offsets, paddings, the two shift buffers)
        and closures over them; a split would pass all of them along and hide which buffer each op writes."""
        spec = predictor if isinstance(predictor, _Spec) else _Spec(predictor)
        if spec.jointwise or not spec.nets[0].can_prune:
            raise NotImplementedError("WindowTCN covers one TCNNet whose dilations divide each other")
        self._setup(spec)
        net = spec.nets[0]
        ring = self._ring
        rw = ring.width
        f_in = spec.n_in
        w = spec.window
        k, c = net.kernel, net.channels
        ds = net.dilations
        pad = k - 1
        st = np.lib.stride_tricks.as_strided
        item = np.dtype(DTYPE).itemsize
        idx = np.arange(f_in)
        ops = _Ops(spec.skip is not None)
        self._bufs: list[np.ndarray] = []
        reuse = bool(reuse) and ds[0] == 1
        n_par = 2 if reuse else 1  # buffers used in turn by the reused layers
        self._period = math.lcm(w, n_par)

        def buf(rows: int, width: int, n: int = 1) -> list[np.ndarray]:
            out = [np.zeros((pad + rows, width), dtype=DTYPE) for _ in range(n)]
            self._bufs += out
            return out

        def cols(src: np.ndarray, start: int, n: int, stride: int, rows_per: int) -> np.ndarray:
            """``n`` im2col rows of ``rows_per`` consecutive rows of ``src``, every ``stride`` rows from ``start``."""
            width = src.shape[1]
            return st(src[start:], shape=(n, rows_per * width), strides=(stride * width * item, item),
                      writeable=False)

        def conv_op(wts: tuple, src: np.ndarray, rows: int, stride: int, dest: np.ndarray) -> Any:
            """The prepared call of a conv over the ``rows`` rows after the ``pad`` zero rows of ``src``, outputs
            every ``stride`` positions counted back from the last, into ``dest`` (n_out, C + 1)."""
            kind, wc, positions = wts
            if kind == "dense":
                return ops.mm(src[pad:pad + rows].reshape(-1), wc, dest.reshape(-1))
            return ops.mm(cols(src, positions[0], len(positions), stride, k), wc, dest)

        def conv_weights(taps: list, bias: np.ndarray, rows: int, stride: int, one_out: bool) -> tuple:
            off = (rows - 1) % stride
            positions = list(range(off, rows, stride))
            if len(positions) <= _DENSE_OUT and rows * len(positions) <= _DENSE_SIZE:
                return "dense", _as32(_conv_weights(taps, bias, positions, rows, one_out)), positions
            return "im2col", _as32(_conv_weights(taps, bias, [k - 1], k, one_out)), positions

        # -- block 0's input sequence (front conv outputs every ds[0] steps, or the raw rows) and its first conv
        off0 = (w - 1) % ds[0]
        pos = list(range(off0, w, ds[0]))
        length = len(pos)
        front = net.front is not None
        w1, b1 = net.blocks[0][0], net.blocks[0][1]
        if front:
            fw, fb = net.front
            c0, _, k0 = fw.shape
            x_bufs = buf(length, c0 + 1, n_par)
            ftaps = [spec.fold(fw[:, :, j], idx) for j in range(k0)]
            n_fx = sum(1 for p in pos if p < k0 - 1)  # positions whose taps reach before the window
            w_fresh = (_as32(_conv_weights(ftaps, fb, pos[:n_fx], pos[n_fx - 1] + 1, True)) if n_fx else None)
            w_one = _as32(_conv_weights(ftaps, fb, [k0 - 1], k0, True))
            taps1 = [(w1[:, :, j].T, None) for j in range(k)]
            rf_a = k0 + (k - 1)  # receptive field of block 0's first conv [steps] (first dilation 1 when reused)
        else:
            x_bufs = buf(length, rw)
            taps1 = [spec.fold(w1[:, :, j], idx) for j in range(k)]
            rf_a = k
        cin = x_bufs[0].shape[1] - 1
        a_bufs = buf(length, c + 1, n_par)
        w_a = conv_weights(taps1, b1, length, 1, True)
        n_fa = min(length, rf_a - 1)  # block 0 conv1 positions that reach the padding (the rest is reused)
        w_a_one = _as32(_conv_weights(taps1, b1, [k - 1], k, True))

        # -- the deeper layers: weights and buffers
        self._hb = np.zeros(c + 1 + (spec.n_joints if spec.skip is not None else 0), dtype=DTYPE)
        layers = []  # per block: (conv1 weights or None for block 0, a buffer, conv2 weights, stride, out, res)
        lin, cin_i, raw = length, cin, not front
        for i, (wa, ba, wb, bb, wd, bd) in enumerate(net.blocks):
            stride = ds[i + 1] // ds[i] if i + 1 < len(ds) else lin
            c1 = None
            if i > 0:
                c1 = conv_weights([(wa[:, :, j].T, None) for j in range(k)], ba, lin, 1, True)
            a_buf = None if i == 0 else buf(lin, c + 1)[0]
            c2 = conv_weights([(wb[:, :, j].T, None) for j in range(k)], bb, lin, stride, False)
            off = (lin - 1) % stride
            n_out = len(range(off, lin, stride))
            last = i + 1 == len(ds)
            nxt = self._hb[:c + 1].reshape(1, c + 1) if last else buf(n_out, c + 1)[0]
            wr = None
            if wd is not None or raw:  # 1x1 downsample (or the raw input's standardisation) as a product
                wr = np.zeros((cin_i + 1, c + 1))
                if raw:
                    wt, cst = spec.fold(np.eye(f_in) if wd is None else wd, idx)
                    wr[:cin_i, :c], wr[cin_i, :c] = wt, cst
                else:
                    wr[:cin_i, :c] = wd.T
                if bd is not None:
                    wr[cin_i, :c] += bd
                wr[cin_i, c] = 1.0
                wr = (_as32(wr), np.zeros((n_out, c + 1), dtype=DTYPE))
            layers.append((c1, a_buf, c2, stride, off, lin, nxt, last, wr))
            lin, cin_i, raw = n_out, c, False

        skip = spec.skip_rows(rw)
        wh = np.zeros((self._hb.size, spec.n_joints))
        wh[:c] = spec.head_rows(0, c)
        wh[c] = spec.head_bias()
        if skip is not None:
            wh[c + 1:] = np.eye(spec.n_joints)
            self._wskip = _as32(skip)
        self._wh = _as32(wh)

        # -- programs, one per phase t mod period
        for tau in range(self._period):
            phi, par = tau % w, tau % n_par
            x_buf, x_old = x_bufs[par % len(x_bufs)], x_bufs[(par + 1) % len(x_bufs)]
            a_buf, a_old = a_bufs[par], a_bufs[(par + 1) % n_par]
            base = ring.buf[phi + 1:]  # the window, oldest row first
            prog: list[Any] = []
            if front:
                if reuse:  # shift by one row, then the newest and the padding-reaching positions
                    prog.append(partial(np.copyto, x_buf[pad:pad + length - 1], x_old[pad + 1:pad + length]))
                    prog.append(ops.mm(ring.last_rows(phi, k0), w_one, x_buf[pad + length - 1]))
                else:
                    prog.append(ops.mm(cols(base, pos[n_fx] - (k0 - 1), length - n_fx, ds[0], k0), w_one,
                                       x_buf[pad + n_fx:]))
                if n_fx:
                    prog.append(ops.mm(base[:pos[n_fx - 1] + 1].reshape(-1), w_fresh,
                                       x_buf[pad:pad + n_fx].reshape(-1)))
                prog.append(ops.relu(x_buf[pad:]))
            else:
                prog.append(partial(np.copyto, x_buf[pad:], ring.windows[phi][off0::ds[0]]))
            if reuse:
                prog.append(partial(np.copyto, a_buf[pad:pad + length - 1], a_old[pad + 1:pad + length]))
                prog.append(ops.mm(x_buf[pad + length - k:pad + length].reshape(-1), w_a_one,
                                   a_buf[pad + length - 1]))
                if n_fa:
                    prog.append(ops.mm(cols(x_buf, 0, n_fa, 1, k), w_a_one, a_buf[pad:pad + n_fa]))
            else:
                prog.append(conv_op(w_a, x_buf, length, 1, a_buf[pad:]))
            prog.append(ops.relu(a_buf[pad:]))
            src = x_buf
            for i, (c1, ab, c2, stride, off, lin, nxt, last, wr) in enumerate(layers):
                if i > 0:
                    prog.append(conv_op(c1, src, lin, 1, ab[pad:]))
                    prog.append(ops.relu(ab[pad:]))
                else:
                    ab = a_buf
                dest = nxt if last else nxt[pad:]
                prog.append(conv_op(c2, ab, lin, stride, dest))
                prog.append(ops.relu(dest))
                res = src[pad + off::stride]
                if wr is None:
                    prog.append(partial(np.add, dest, res, dest))
                else:
                    prog.append(ops.mm(res, wr[0], wr[1]))
                    prog.append(partial(np.add, dest, wr[1], dest))
                    prog.append(ops.relu(dest))
                src = nxt
            if skip is not None:
                prog.append(ops.mm(ring.flat[phi], self._wskip, self._hb[c + 1:]))
            prog.append(ops.mm(self._hb, self._wh, self._o32))
            self._progs.append(prog)

    def _clear(self) -> None:
        for b in self._bufs:
            b[...] = 0.0
        self._hb[...] = 0.0
        self._o32[...] = 0.0


# --- linear, adapters ------------------------------------------------------------------------------------------------
class _RingStream(StreamingPredictor):
    """A float64 ring of raw samples and a per-phase call on the window view."""

    def _setup_ring(self, window: int, n_features: int, n_joints: int, task: str, ones: bool = False) -> None:
        StreamingPredictor.__init__(self)
        self.window, self.n_features, self.n_joints, self.task = window, n_features, n_joints, task
        self._ring = _Ring(window, n_features, 0, ones=ones, dtype=np.float64)

    def reset(self) -> None:
        """See :meth:`StreamingPredictor.reset`."""
        StreamingPredictor.reset(self)
        self._ring.reset()

    def _push(self, sample: np.ndarray) -> int | None:
        """Write ``sample``; the ring phase, or None while no full window has been seen."""
        t = self._t
        self._t = t + 1
        phi = t % self.window
        np.copyto(self._ring.x_views[phi], sample)
        return phi if t + 1 >= self.window else None


class LinearStream(_RingStream):
    """ARX (:class:`learners.arx.ARXPredictor`) as one float64 product of the window ring (standardisation, target
    scaling and the increment's ``tau(t)`` folded in): exact."""

    kind = "exact-linear"

    def __init__(self, predictor: Any) -> None:
        predictor._check_fitted()
        w, n = int(predictor.window_), int(predictor.n_joints_)
        task = predictor.task_
        f = 4 * n if is_forecast(task) else 3 * n
        self._setup_ring(w, f, n, task, ones=True)
        coef = np.asarray(predictor.coef_, dtype=np.float64)  # (W F + 1, n) on the time-major standardised window
        m, s = predictor.x_scaler_.mean, predictor.x_scaler_.std
        ys, self._y_mean = predictor.y_scaler_.std, np.asarray(predictor.y_scaler_.mean, dtype=np.float64)
        a = np.zeros((w * (f + 1), n))
        for r in range(w):
            cr = coef[r * f:(r + 1) * f] / s[:, None]
            a[r * (f + 1):r * (f + 1) + f] = cr
            a[r * (f + 1) + f] = -(m @ cr)
        a[(w - 1) * (f + 1) + f] += coef[-1]
        a *= ys
        if predictor.target == "increment":
            a[(w - 1) * (f + 1) + 3 * n:(w - 1) * (f + 1) + 4 * n] += np.eye(n)
        self._a = a
        self._tmp = np.zeros(n)

    def step(self, sample: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """See :meth:`StreamingPredictor.step`."""
        phi = self._push(sample)
        if phi is None:
            return self._nan(out)
        np.dot(self._ring.flat[phi], self._a, self._tmp)
        return np.add(self._tmp, self._y_mean, out=out)


class NumpyWindowAdapter(_RingStream):
    """Ring buffer + :meth:`learners.export.NumpyTCN.predict_one` on the window (a TCN that neither
    :class:`ExactStreamTCN` nor :class:`WindowTCN` covers)."""

    kind = "numpy-window"

    def __init__(self, predictor: Any) -> None:
        from learners.export import NumpyTCN

        self._net = NumpyTCN(predictor)
        self._setup_ring(self._net.window, self._net.n_features, self._net.n_joints, predictor.task_)

    def step(self, sample: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """See :meth:`StreamingPredictor.step`."""
        phi = self._push(sample)
        if phi is None:
            return self._nan(out)
        y = self._net.predict_one(self._ring.windows[phi])
        if out is None:
            return np.asarray(y, dtype=np.float64)
        out[...] = y
        return out


class WindowAdapter(_RingStream):
    """Any fitted predictor: ring buffer + the predictor's own ``predict`` on a one-window
    :class:`~learners.windows.WindowSet` (precomputed views per ring phase; ``tau_last`` from the window's last
    row in the forecast tasks). ``window``: the window length, default the predictor's ``window_`` (predictors
    without one, the classical ones, read the last rows only: default 16)."""

    kind = "adapter"

    def __init__(self, predictor: Any, window: int | None = None) -> None:
        predictor._check_fitted()
        w = int(window or getattr(predictor, "window_", None) or 16)
        n = int(predictor.n_joints_)
        task = predictor.task_
        f = 4 * n if is_forecast(task) else 3 * n
        self._setup_ring(w, f, n, task)
        self._predictor = predictor
        y = np.zeros((1, n))
        k_next = np.zeros((1, 3 * n))
        self._sets = []
        for phi in range(w):
            x = self._ring.windows[phi][None]
            tau_last = x[:, -1, 3 * n:4 * n] if is_forecast(task) else None
            self._sets.append(WindowSet(x=x, y=y, k_next=k_next, task=task, tau_last=tau_last))

    def step(self, sample: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """See :meth:`StreamingPredictor.step`."""
        phi = self._push(sample)
        if phi is None:
            return self._nan(out)
        y = self._predictor.predict(self._sets[phi])[0]
        if out is None:
            return np.asarray(y, dtype=np.float64)
        out[...] = y
        return out


MODES = ("auto", "exact", "window", "numpy", "adapter")


def streaming(predictor: Any, mode: str = "auto", window: int | None = None) -> StreamingPredictor:
    """The streaming runtime of a fitted predictor.

    ``mode="auto"``: :class:`ExactStreamTCN` for a TCN network whose receptive field fits its window,
    :class:`WindowTCN` for the other TCNs (a jointwise one: :class:`NumpyWindowAdapter`), :class:`LinearStream` for
    ARX, :class:`WindowAdapter` for everything else. ``"exact"``, ``"window"``, ``"numpy"`` force one runtime
    (``ValueError`` / ``NotImplementedError`` where it does not apply); ``"adapter"`` the generic adapter.
    ``window``: only for the adapter of a predictor without a fitted window (default 16)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode == "adapter":
        return WindowAdapter(predictor, window)
    from learners.arx import ARXPredictor

    if isinstance(predictor, ARXPredictor) and mode == "auto":
        return LinearStream(predictor)
    try:
        spec = _Spec(predictor)
    except ValueError:
        if mode != "auto":
            raise
        return WindowAdapter(predictor, window)
    if mode == "exact":
        return ExactStreamTCN(spec)
    if mode == "window":
        return WindowTCN(spec)
    if mode == "numpy":
        return NumpyWindowAdapter(predictor)
    if spec.receptive_field <= spec.window:
        try:
            return ExactStreamTCN(spec)
        except NotImplementedError:
            pass
    try:
        return WindowTCN(spec)
    except NotImplementedError:
        return NumpyWindowAdapter(predictor)
