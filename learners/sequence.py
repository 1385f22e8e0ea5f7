"""Sequence-mode training for causal convolutional networks: one pass over a slice, a target at every step.

Windowed training evaluates the network once per target on its own ``W``-step window; consecutive windows of a
clip overlap in ``W - 1`` steps, so the work of a causal convolution is repeated up to ``W`` times. A causal
network with receptive field ``R <= W`` gives the *same* output at step ``t`` of a long sequence as on the window
ending at ``t``: every input it depends on lies inside that window, none in its zero padding. Sequence mode
exploits this: the training windows are reassembled into the clip runs they were cut from
(:func:`contiguous_runs`), the runs are cut into slices of ``W - 1`` context steps plus ``targets`` target steps
(:func:`make_slices`), and one ``forward_sequence`` call over a slice gives every target's prediction.

What stays the same, what differs (why the model is the same model):

* The function a network computes and what it sees: identical (tested: predictions equal the windowed evaluation
  to 1e-5, and so do the loss and its gradient on the same targets with dropout off). Sequence mode is only taken
  when ``R <= W`` (:func:`receptive_field`); with ``R > W`` a pass over a long slice would see beyond the window,
  a different, longer-context model, so it is refused.
* Validation, early stopping, the learning curve and prediction use the windowed evaluation, as in window mode.
* Batches: ``batch_size`` targets per Adam step, as in window mode, but as ``batch_size // targets`` slices of
  consecutive targets (slices drawn afresh each epoch) rather than independent random windows.
* Dropout: one mask per position of a slice, shared by every target that sees that position, where window mode
  draws one per window and position. The expected regularisation is the same; the draws differ.

The LSTMs have no such mode: a recurrence's receptive field is unbounded, so a pass over a slice carries state
from before the window into every later step -- a longer-context model, not the windowed one. The windowed LSTM
must restart from a zero state at each window, which is exactly the per-window work sequence mode removes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from learners.training import TRAIN_MODES  # noqa: F401 (re-exported)
from learners.windows import WindowSet

#: targets per slice in sequence mode (a batch of 512 targets is 4 slices)
SLICE_TARGETS = 128


def receptive_field(module: nn.Module) -> int | None:
    """Input steps one output depends on, for a causal convolutional network (through a skip wrapper); None
    for networks without a finite one (recurrent) or without a sequence evaluation."""
    module = getattr(module, "inner", module)  # through an input feature map (learners.trainer.TrigInput)
    net = getattr(module, "net", module)
    rf = getattr(net, "receptive_field", None)
    if rf is None or not hasattr(net, "forward_sequence"):
        return None
    return int(rf)


def contiguous_runs(ws: WindowSet) -> list[tuple[int, int]]:
    """Half-open index ranges ``[a, b)`` of windows that follow each other by one step in the same clip.

    Window ``i + 1`` continues window ``i`` when they share the clip (``clip_id`` where given) and
    ``x[i + 1, :-1] == x[i, 1:]`` exactly; a run of ``m`` windows is one sequence of ``W - 1 + m`` steps."""
    b = len(ws)
    if b == 0:
        return []
    x = ws.x
    same = np.ones(b - 1, dtype=bool)
    if ws.clip_id is not None:
        same &= ws.clip_id[1:] == ws.clip_id[:-1]
    chunk = 8192
    for s in range(0, b - 1, chunk):
        e = min(b - 1, s + chunk)
        idx = np.flatnonzero(same[s:e]) + s
        if idx.size:
            same[idx] = np.all(x[idx + 1, :-1] == x[idx, 1:], axis=(1, 2))
    cuts = np.flatnonzero(~same) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [b]])
    return [(int(a), int(e)) for a, e in zip(starts, ends)]


@dataclass
class Slices:
    """Slices of clip runs: inputs ``x`` (S, F, W - 1 + L) standardised, channels first; targets ``y`` (S, n, L)
    standardised; ``mask`` (S, L) which target steps count (the last slice of a run is shorter, and
    ``max_train_windows`` may leave some windows out); ``context`` = W - 1 leading steps without a target."""

    x: torch.Tensor
    y: torch.Tensor
    mask: torch.Tensor
    context: int

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_targets(self) -> int:
        return int(self.mask.sum())


def make_slices(ws: WindowSet, x_scaler, target_std: np.ndarray, keep: np.ndarray | None = None,
                targets: int = SLICE_TARGETS) -> Slices:
    """Cut the runs of ``ws`` into slices of ``targets`` targets each (plus ``W - 1`` context steps).

    ``x_scaler``: the input :class:`~learners.trainer.Standardizer`; ``target_std``: (B, n) standardised targets of
    every window of ``ws``; ``keep``: indices of the windows whose targets count (None: all)."""
    w = int(ws.x.shape[1])
    f = int(ws.x.shape[2])
    n = int(target_std.shape[1])
    counts = np.zeros(len(ws), dtype=bool)
    counts[np.arange(len(ws)) if keep is None else keep] = True
    mean, std = x_scaler.mean.astype(np.float32), x_scaler.std.astype(np.float32)
    xs, ys, ms = [], [], []
    for a, b in contiguous_runs(ws):
        seq = np.concatenate([ws.x[a], ws.x[a + 1:b, -1]], axis=0)  # (W - 1 + m, F): the run's steps
        seq = (np.asarray(seq, dtype=np.float32) - mean) / std
        for s in range(a, b, targets):
            e = min(b, s + targets)
            if not counts[s:e].any():
                continue
            xi = np.zeros((w - 1 + targets, f), dtype=np.float32)
            xi[:w - 1 + e - s] = seq[s - a:s - a + w - 1 + e - s]
            yi = np.zeros((targets, n), dtype=np.float32)
            yi[:e - s] = target_std[s:e]
            mi = np.zeros(targets, dtype=bool)
            mi[:e - s] = counts[s:e]
            xs.append(xi.T)
            ys.append(yi.T)
            ms.append(mi)
    if not xs:
        raise ValueError("sequence mode: no training targets left")
    return Slices(x=torch.from_numpy(np.stack(xs)), y=torch.from_numpy(np.stack(ys)),
                  mask=torch.from_numpy(np.stack(ms)), context=w - 1)


def sequence_output(module: nn.Module, x: torch.Tensor, context: int) -> torch.Tensor:
    """Predictions at the target steps of slices ``x`` (S, F, context + L) -> (S, n, L): the network's
    sequence output (and the skip path as a ``W``-tap convolution) after the ``context`` leading steps."""
    if hasattr(module, "features") and hasattr(module, "inner"):  # an input feature map (per step: causal)
        return sequence_output(module.inner, module.features(x), context)
    net = getattr(module, "net", None)
    if net is None:
        return module.forward_sequence(x)[..., context:]
    return module.gate[:, None] * net.forward_sequence(x)[..., context:] + module.linear_sequence(x)
