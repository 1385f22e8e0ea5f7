"""Sequence-mode training (learners.sequence): the same model as windowed training, only cheaper.

Oracle: the windowed evaluation of the same weights. Predictions, loss and gradient over the same targets must
agree to float rounding wherever sequence mode is taken (receptive field <= window); where it would see beyond
the window it is refused.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.lib.stride_tricks import sliding_window_view

from learners.lstm import LSTMPredictor
from learners.scaling import Standardizer
from learners.sequence import contiguous_runs, make_slices, receptive_field, sequence_output
from learners.tcn import JOINTWISE_OPTIONS, CNNTCNPredictor, JointwiseCNNTCNPredictor
from learners.trainer import to_channels_first
from learners.training import Training
from learners.windows import WindowSet


def _opt(**kw) -> JointwiseCNNTCNPredictor:
    """The optimised-input CNN-TCN with the paper's sizes (registry ``cnn_tcn_opt``), ``kw`` over them."""
    return JointwiseCNNTCNPredictor(**{**JOINTWISE_OPTIONS, **kw})


def _tcn(**kw) -> CNNTCNPredictor:
    """The plain TCN (registry ``tcn``: no front convolution)."""
    return CNNTCNPredictor(conv_channels=None, **kw)


N = 3  # joints
W = 16


def clip_windows(lengths=(400, 300), seed=0) -> WindowSet:
    """Forecast windows of smooth random clips (4n features), target a nonlinear function of the last rows."""
    rng = np.random.default_rng(seed)
    parts = []
    for k, t in enumerate(lengths):
        e = rng.normal(size=(t, 4 * N))
        feat = np.empty_like(e)
        feat[0] = e[0]
        for i in range(1, t):  # stationary AR(1) signals
            feat[i] = 0.9 * feat[i - 1] + 0.45 * e[i]
        tau = feat[:, 3 * N:]
        b = t - W
        x = sliding_window_view(feat, W, axis=0)[:b].transpose(0, 2, 1)
        y = tau[W:] + 0.3 * np.tanh(feat[W - 1:t - 1, :N]) * feat[W - 2:t - 2, N:2 * N]
        parts.append(WindowSet(x=x, y=y, k_next=np.zeros((b, 3 * N)), task="forecast",
                               tau_last=tau[W - 1:t - 1], clip_id=np.full(b, k, dtype=np.int32)))
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return WindowSet(x=cat("x"), y=cat("y"), k_next=cat("k_next"), task="forecast", tau_last=cat("tau_last"),
                     clip_id=cat("clip_id"))


def test_runs_are_the_clips():
    ws = clip_windows()
    assert contiguous_runs(ws) == [(0, 400 - W), (400 - W, 400 - W + 300 - W)]
    every_other = WindowSet(x=ws.x[::2], y=ws.y[::2], k_next=ws.k_next[::2], task="forecast",
                            clip_id=ws.clip_id[::2])
    assert all(b - a == 1 for a, b in contiguous_runs(every_other))  # no window continues the one before


def _fitted_module(pred, ws):
    """A predictor's module with random (trained for one short epoch) weights, dropout off."""
    pred.set_params(training=Training(max_epochs=1, progress=False, n_threads=1, epoch_windows=512,
                                      train_mode="window")).fit(ws)
    return pred


@pytest.mark.parametrize("make", [lambda: _opt(),
                                  lambda: _tcn(kernel_size=3, dilations=(1, 2), channels=16),
                                  # sin q, cos q inputs (per step: causal), without and with the skip path
                                  lambda: _opt(inputs="trig", linear_skip=False),
                                  lambda: _tcn(kernel_size=2, dilations=(1, 2), channels=8, inputs="trig",
                                       linear_skip=True)])
def test_sequence_predictions_equal_windowed(make):
    ws = clip_windows()
    pred = _fitted_module(make(), ws)
    module = pred.module_.eval()
    assert receptive_field(module) <= W
    z = pred.y_scaler_.transform(ws.y - pred._offset(ws)).astype(np.float32)
    sl = make_slices(ws, pred.x_scaler_, z, targets=64)
    with torch.no_grad():
        seq = sequence_output(module, sl.x, sl.context)  # (S, n, L)
        win = module(to_channels_first(ws.x, pred.x_scaler_))  # (B, n)
    got = seq.transpose(1, 2)[sl.mask].numpy()
    assert got.shape == win.shape == (len(ws), N)
    np.testing.assert_allclose(got, win.numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(sl.y.transpose(1, 2)[sl.mask].numpy(), z, atol=0)


def test_sequence_loss_and_gradient_equal_windowed():
    ws = clip_windows()
    pred = _fitted_module(_opt(dropout=0.0), ws)
    module = pred.module_.train()
    z = pred.y_scaler_.transform(ws.y - pred._offset(ws)).astype(np.float32)
    sl = make_slices(ws, pred.x_scaler_, z, targets=64)
    params = [p for p in module.parameters() if p.requires_grad]

    def grads(loss):
        return [g.clone() for g in torch.autograd.grad(loss, params)]

    err = (sequence_output(module, sl.x, sl.context) - sl.y) ** 2
    loss_seq = (err * sl.mask[:, None, :]).sum() / (sl.n_targets * N)
    loss_win = torch.mean((module(to_channels_first(ws.x, pred.x_scaler_)) - torch.from_numpy(z)) ** 2)
    assert float(loss_seq.detach()) == pytest.approx(float(loss_win.detach()), rel=1e-5)
    for gs, gw in zip(grads(loss_seq), grads(loss_win)):
        np.testing.assert_allclose(gs.numpy(), gw.numpy(), atol=1e-6, rtol=1e-4)


def test_sequence_mode_refused_beyond_the_window():
    ws = clip_windows()
    with pytest.raises(ValueError, match=r"receptive field of 63 steps exceeds the window of 16"):
        CNNTCNPredictor(training=Training(train_mode="sequence", max_epochs=1, progress=False)).fit(ws)
    with pytest.raises(ValueError, match="recurrent"):
        LSTMPredictor(training=Training(train_mode="sequence", max_epochs=1, progress=False)).fit(ws)
    with pytest.raises(ValueError, match=r"Training.train_mode = 'slices': expected one of"):
        Training(train_mode="slices")


def test_auto_mode_takes_sequence_only_where_it_is_the_same_model():
    ws = clip_windows()
    opt = _opt(seed=0, training=Training(max_epochs=8, progress=False, n_threads=1, lr=3e-3))
    opt.fit(ws, clip_windows(seed=1))
    assert opt.training_["train_mode"] == "sequence"
    assert opt.training_["best_val_loss"] < opt.training_["initial_val_loss"]  # it learns
    assert opt.training_["history"][-1]["samples_seen"] == len(opt.training_["history"]) * len(ws)
    one = Training(max_epochs=1, progress=False)
    assert CNNTCNPredictor(training=one).fit(ws).training_["train_mode"] == "window"
    sub = _opt(training=one.replace(max_train_windows=100)).fit(ws)
    assert sub.training_["train_mode"] == "window"  # a random subset: slices would compute unused steps
    # the fitted sequence-mode model predicts through the ordinary windowed path
    assert np.all(np.isfinite(opt.predict(ws)))


def test_standardizer_is_what_slices_use():
    ws = clip_windows()
    sc = Standardizer.fit_windows(ws.x)
    sl = make_slices(ws, sc, np.zeros((len(ws), N), np.float32), targets=50)
    first = to_channels_first(ws.x[:1], sc)[0]  # (F, W)
    np.testing.assert_allclose(sl.x[0, :, :W].numpy(), first.numpy(), atol=1e-6)
