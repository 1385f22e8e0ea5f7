"""Exported runtimes for low-latency single-window inference of the (CNN-)TCN predictors.

* :class:`NumpyTCN` (:func:`export_numpy`): the fitted predictor as plain NumPy float32 arrays, evaluating only the
  positions the last output depends on (the pruning of :meth:`learners.tcn.TCNNet.forward_last`), every causal
  convolution as one gather + one matrix product with the gather indices precomputed for the fitted window length.
  Standardisation, target scaling and the increment offset are folded in, so ``predict_one(x_window, tau_last)``
  returns joint torques [Nm] directly. No torch dispatch per layer: ~10x below the eager torch call.
* :func:`export_torchscript`: the network (standardised inputs and outputs) traced with TorchScript, for a
  C++/libtorch runtime.

Both give the predictions of the plain torch model to within float32 rounding (tested to 1e-5 in standardised
units). The hybrid predictor is not exported (its physics offset needs the identified model).

For controller-rate inference (one new sample per call, a ring buffer holding the window, per-layer caches where
the receptive field fits the window) see :mod:`learners.streaming` (``streaming(predictor)``); :class:`NumpyTCN`
stays the reference single-window runtime the latency benchmark (:mod:`benchmark.tools.latency`) compares against.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import torch

from learners.tcn import JointwiseTCNNet, TCNNet
from learners.trainer import NetworkPredictor, SkipNet, TrigInput


class _NumpyConv:
    """Causal conv (undilated in subsampled coordinates) evaluated at positions every ``stride`` from the last.

    The input is copied into a persistent zero-padded buffer ``(k - 1 + L, C_in)``; the rows ``p .. p + k - 1`` of
    that buffer are the ``k`` taps of output position ``p``, so the im2col matrix is a strided *view* of the
    buffer built once, and each call is one copy, one matrix product and an in-place bias add.
    """

    def __init__(self, conv: torch.nn.Conv1d, length: int, stride: int) -> None:
        w = conv.weight.detach().cpu().numpy().astype(np.float32)  # (C_out, C_in, k)
        c_out, c_in, k = w.shape
        self.w = np.ascontiguousarray(w.transpose(2, 1, 0).reshape(k * c_in, c_out))  # tap-major rows
        self.b = conv.bias.detach().cpu().numpy().astype(np.float32)
        off = (length - 1) % stride
        self.n_out_pos = len(range(off, length, stride))
        self.k = k
        self.buf = np.zeros((k - 1 + length, c_in), dtype=np.float32)
        self.body = self.buf[k - 1:]
        item = self.buf.itemsize
        self.cols = np.lib.stride_tricks.as_strided(self.buf[off:], shape=(self.n_out_pos, k * c_in),
                                                    strides=(stride * c_in * item, item), writeable=False)
        self.out = np.empty((self.n_out_pos, c_out), dtype=np.float32)

    def __call__(self, h: np.ndarray, relu: bool = False) -> np.ndarray:
        """Conv of ``h`` (L, C_in); the result is a buffer reused by the next call (copy to keep it)."""
        self.body[...] = h
        out = np.matmul(self.cols, self.w, out=self.out)
        out += self.b
        if relu:
            np.maximum(out, 0.0, out=out)
        return out


class _NumpyTCNNet:
    """NumPy twin of :meth:`TCNNet.forward_last` for one window of fixed length, time-major ``(W, F)``."""

    def __init__(self, net: TCNNet, window: int) -> None:
        if not net.can_prune:
            raise ValueError("NumPy export needs dilations that each divide the next")
        ds = net.dilations
        self.first_sub: tuple[int, int] | None = None
        length = window
        if net.front is not None:
            self.front = _NumpyConv(net.front, length, ds[0])
            length = self.front.n_out_pos
        else:
            self.front = None
            self.first_sub = ((window - 1) % ds[0], ds[0])
            length = len(range((window - 1) % ds[0], window, ds[0]))
        self.blocks = []
        for i, blk in enumerate(net.blocks):
            stride = ds[i + 1] // ds[i] if i + 1 < len(ds) else length
            c1 = _NumpyConv(blk.conv1, length, 1)
            c2 = _NumpyConv(blk.conv2, length, stride)
            down = None
            if blk.downsample is not None:
                down = (blk.downsample.weight.detach().numpy()[:, :, 0].T.astype(np.float32).copy(),
                        blk.downsample.bias.detach().numpy().astype(np.float32))
            self.blocks.append((c1, c2, down, (length - 1) % stride, stride))
            length = c2.n_out_pos
        self.head_w = net.head.weight.detach().numpy().T.astype(np.float32).copy()
        self.head_b = net.head.bias.detach().numpy().astype(np.float32)

    def __call__(self, z: np.ndarray) -> np.ndarray:
        if self.front is not None:
            h = self.front(z, relu=True)
        else:
            off, s = self.first_sub
            h = z[off::s]
        for c1, c2, down, off, stride in self.blocks:
            a = c2(c1(h, relu=True), relu=True)
            res = h[off::stride]
            if down is not None:
                res = res @ down[0] + down[1]
            a += res
            h = np.maximum(a, 0.0, out=a)
        return h[-1] @ self.head_w + self.head_b


class NumpyTCN:
    """A fitted TCN / CNN-TCN / optimised-input CNN-TCN predictor as NumPy float32, one window at a time."""

    def __init__(self, predictor: NetworkPredictor) -> None:
        if not isinstance(predictor, NetworkPredictor):
            raise ValueError(f"{type(predictor).__name__} is not one network (the hybrid adds its identified "
                             f"model's torque); NumPy export not supported")
        predictor._check_fitted()
        module = predictor.module_
        self.window = predictor.window_
        self.n_features = predictor.n_features_
        self.n_joints = predictor.n_joints_
        self.increment = predictor.target == "increment"
        if type(predictor)._offset is not NetworkPredictor._offset:
            raise ValueError(f"{type(predictor).__name__} adds a model-based offset; NumPy export not supported")
        self.trig = None
        if isinstance(module, TrigInput):  # sin q, cos q appended to the standardised window
            self.trig = (module.n, module.q_mean.numpy().ravel(), module.q_std.numpy().ravel())
            module = module.inner
        self.skip = None
        if isinstance(module, SkipNet):  # the linear skip path: (F W, n) weights on the channels-first window
            w = module.skip.weight.detach() * (1.0 if module.mask is None else module.mask)
            self.skip = (w.numpy().T.astype(np.float32), module.skip.bias.detach().numpy().astype(np.float32),
                         module.gate.detach().numpy().astype(np.float32))
            module = module.net
        if isinstance(module, TCNNet):
            self.nets = [(_NumpyTCNNet(module, self.window), None)]
        elif isinstance(module, JointwiseTCNNet):
            self.nets = [(_NumpyTCNNet(net, self.window), np.asarray(idx)) for net, idx in
                         zip(module.nets, module.index)]
        else:
            raise ValueError(f"NumPy export supports TCN networks, not {type(module).__name__}")
        self.x_mean = predictor.x_scaler_.mean.astype(np.float32)
        self.x_inv_std = (1.0 / predictor.x_scaler_.std).astype(np.float32)
        self.y_mean = predictor.y_scaler_.mean.astype(np.float32)
        self.y_std = predictor.y_scaler_.std.astype(np.float32)

    def standardised_one(self, x: np.ndarray) -> np.ndarray:
        """Network output (standardised units) ``(n,)`` for one raw window ``(W, F)``."""
        z = (np.asarray(x, dtype=np.float32) - self.x_mean) * self.x_inv_std
        if self.trig is not None:
            n, q_mean, q_std = self.trig
            q = z[:, :n] * q_std + q_mean
            z = np.concatenate([z, np.sin(q), np.cos(q)], axis=1)
        if len(self.nets) == 1:
            out = self.nets[0][0](z)
        else:
            out = np.concatenate([net(z[:, idx]) for net, idx in self.nets])
        if self.skip is not None:
            out = self.skip[2] * out + z.T.reshape(-1) @ self.skip[0] + self.skip[1]
        return out

    def predict_one(self, x: np.ndarray, tau_last: np.ndarray | None = None) -> np.ndarray:
        """Joint torques at t+1 [Nm] ``(n,)`` for one raw window ``x`` ``(W, F)``; ``tau_last`` (n,) [Nm] is
        needed by the increment variants (if omitted, taken from the last row's torque columns)."""
        if x.shape != (self.window, self.n_features):
            raise ValueError(f"expected one window of shape ({self.window}, {self.n_features}), got {x.shape}")
        out = self.standardised_one(x) * self.y_std + self.y_mean
        if self.increment:
            out = out + (x[-1, 3 * self.n_joints:] if tau_last is None else tau_last)
        return out

    def predict(self, x: np.ndarray, tau_last: np.ndarray | None = None) -> np.ndarray:
        """Loop of :meth:`predict_one` over windows ``(B, W, F)`` -> ``(B, n)`` [Nm]."""
        return np.stack([self.predict_one(x[b], None if tau_last is None else tau_last[b])
                         for b in range(x.shape[0])])


def export_numpy(predictor: NetworkPredictor) -> NumpyTCN:
    """The fitted (CNN-)TCN predictor as a :class:`NumpyTCN`."""
    return NumpyTCN(predictor)


def export_torchscript(predictor: NetworkPredictor, path: str | os.PathLike | None = None
                       ) -> torch.jit.ScriptModule:
    """Trace the fitted network (standardised ``(1, F, W)`` in, standardised ``(1, n)`` out); save if ``path``."""
    predictor._check_fitted()
    module = predictor.module_.eval()
    example = torch.zeros(1, predictor.n_features_, predictor.window_)
    with warnings.catch_warnings():  # torch 2.x marks TorchScript deprecated; it still works and is fast here
        warnings.simplefilter("ignore", DeprecationWarning)
        with torch.no_grad():
            traced = torch.jit.trace(module, example, check_trace=False)
        traced = torch.jit.optimize_for_inference(torch.jit.freeze(traced.eval()))
    if path is not None:
        traced.save(os.fspath(path))
    return traced
