"""LSTM baselines after the paper's ref. [14] (Czubenko & Kowalczuk, Sensors 21(12) 4235, 2021).

The reference's exact layer sizes are not restated in the CNN-TCN paper; the choices below are ours and documented:

* :class:`LSTMPredictor` (``"lstm"``): a plain 2-layer LSTM, 64 hidden units, Linear on the last step; with a
  front convolution (``"cnn_lstm"``): causal Conv1d(F -> 64, kernel 3) + ReLU, then a 1-layer LSTM with 64 hidden
  units, Linear on the last step.
* :class:`McLSTMPredictor` (``"mc_lstm"``, multi-channel LSTM): one LSTM channel per joint fed that joint's own
  signals (q, qd, qdd and, in the forecast task, tau; 32 hidden units each), the last hidden states of all channels
  concatenated -> Linear(n*32, 64) -> ReLU -> Linear(64, n).

All are causal (unidirectional). Networks take ``(B, F, W)`` standardised windows like the TCNs.
"""

from __future__ import annotations

import torch
from torch import nn

from learners.tcn import CausalConv1d
from learners.trainer import DEFAULT_TRAINING, NetworkPredictor
from learners.training import Training


class LSTMNet(nn.Module):
    """(Optional causal Conv1d + ReLU) -> LSTM -> Linear. ``x``: (B, F, W) -> (B, n_out)."""

    def __init__(self, in_features: int, n_out: int, hidden: int = 64, layers: int = 2,
                 conv_channels: int | None = None, conv_kernel: int = 3) -> None:
        super().__init__()
        self.conv = CausalConv1d(in_features, conv_channels, conv_kernel) if conv_channels else None
        self.lstm = nn.LSTM(conv_channels or in_features, hidden, num_layers=layers, batch_first=True)
        self.head = nn.Linear(hidden, n_out)

    def _seq(self, x: torch.Tensor) -> torch.Tensor:
        if self.conv is not None:
            x = torch.relu(self.conv(x))
        return self.lstm(x.transpose(1, 2))[0]  # (B, W, H)

    def forward_sequence(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self._seq(x)).transpose(1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self._seq(x)[:, -1])


class McLSTMNet(nn.Module):
    """One LSTM per joint on that joint's signals, last states concatenated, two Linear layers."""

    def __init__(self, n_joints: int, signals: int, hidden: int = 32, dense: int = 64) -> None:
        super().__init__()
        self.n_joints = n_joints
        for j in range(n_joints):
            idx = [s * n_joints + j for s in range(signals)]
            self.register_buffer(f"idx{j}", torch.tensor(idx, dtype=torch.long), persistent=False)
        self.lstms = nn.ModuleList(nn.LSTM(signals, hidden, batch_first=True) for _ in range(n_joints))
        self.head = nn.Sequential(nn.Linear(n_joints * hidden, dense), nn.ReLU(), nn.Linear(dense, n_joints))

    def _seq(self, x: torch.Tensor) -> torch.Tensor:
        hs = [lstm(x.index_select(1, getattr(self, f"idx{j}")).transpose(1, 2))[0]
              for j, lstm in enumerate(self.lstms)]
        return torch.cat(hs, dim=2)  # (B, W, n*H)

    def forward_sequence(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self._seq(x)).transpose(1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self._seq(x)[:, -1])


class LSTMPredictor(NetworkPredictor):
    """(Optional causal Conv1d(F -> ``conv_channels``, ``conv_kernel``) + ReLU), an LSTM (``layers`` x ``hidden``),
    Linear to n torques: the plain LSTM with ``conv_channels=None`` (registry ``lstm``), the CNN-LSTM with a
    front convolution (registry ``cnn_lstm``: 64 channels, 1 layer)."""

    def __init__(self, *, conv_channels: int | None = None, conv_kernel: int = 3, hidden: int = 64, layers: int = 2,
                 target: str = "absolute", inputs: str = "raw", linear_skip: bool | str = True, seed: int = 0,
                 training: Training = DEFAULT_TRAINING) -> None:
        self.conv_channels = conv_channels
        self.conv_kernel = conv_kernel
        self.hidden = hidden
        self.layers = layers
        self.target = target
        self.inputs = inputs
        self.linear_skip = linear_skip
        self.seed = seed
        self.training = training

    def _build_module(self, n_features: int, n_joints: int) -> nn.Module:
        return LSTMNet(n_features, n_joints, self.hidden, self.layers, self.conv_channels, self.conv_kernel)


class McLSTMPredictor(NetworkPredictor):
    """Multi-channel LSTM after ref. [14]: one LSTM (``hidden`` units) per joint, dense head (``dense`` units)."""

    def __init__(self, *, hidden: int = 32, dense: int = 64, target: str = "absolute", inputs: str = "raw",
                 linear_skip: bool | str = True, seed: int = 0, training: Training = DEFAULT_TRAINING) -> None:
        self.hidden = hidden
        self.dense = dense
        self.target = target
        self.inputs = inputs
        self.linear_skip = linear_skip
        self.seed = seed
        self.training = training

    def _build_module(self, n_features: int, n_joints: int) -> nn.Module:
        return McLSTMNet(n_joints, n_features // n_joints, self.hidden, self.dense)
