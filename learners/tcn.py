"""TCN, CNN-TCN (the paper's Fig. 4) and CNN-TCN with the optimised input (Section V.B, Table II).

Networks take standardised windows channels-first, ``x`` of shape ``(B, F, W)`` (features x time, oldest first),
and return ``(B, n_out)``: the prediction from the last time step. All convolutions are *causal* (left zero
padding), so the output at step ``s`` depends on inputs ``<= s`` only (:meth:`TCNNet.forward_sequence`).

Architecture (Bai, Kolter, Koltun 2018 residual block, as the paper):
``[Conv1d(F -> C0, k0) + ReLU]`` (CNN-TCN only) -> blocks ``(causal conv k, dilation d -> ReLU -> dropout) x 2``
with a residual connection (1x1 conv when the channel count changes) and ReLU after the sum -> ``Linear(C, n)`` on
the last step. Weight normalisation of the original TCN is not used (the paper does not mention it).

Receptive field: ``1 + (k0 - 1) + sum_blocks 2 (k - 1) d`` (``k0`` term only with the front conv); for the paper's
CNN-TCN ``1 + 2 + 2*2*15 = 63`` steps, more than a 16-step window, so the window start is zero padding.

Fast path (:meth:`TCNNet.forward_last`): only the last output is needed, and when each dilation divides the next
the samples it depends on form arithmetic progressions ending at the last step: the block with dilation ``d`` needs
its input every ``d`` steps only and its output every ``d_next`` steps only. Evaluating exactly those positions (a
dilation-``d`` conv on a ``d``-subsampled sequence is an undilated conv; the second conv of a block is strided)
does 61 instead of 144 position-convolutions for the paper's CNN-TCN at W=16, with the same weights and the same
result up to float rounding (tested to 1e-5). It is used in training and prediction; ``forward_plain`` is the
straightforward full-sequence evaluation it replaces.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from learners.trainer import DEFAULT_TRAINING, NetworkPredictor
from learners.training import Training


class CausalConv1d(nn.Conv1d):
    """1-D convolution with ``(k - 1) d`` zeros on the left: output length = input length, causal."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, dilation: int = 1) -> None:
        super().__init__(c_in, c_out, kernel_size, dilation=dilation)
        self.left = (kernel_size - 1) * dilation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(F.pad(x, (self.left, 0)))

    def forward_sub(self, x: torch.Tensor, stride: int) -> torch.Tensor:
        """The conv on a sequence already subsampled by its dilation (so undilated), outputs every ``stride``
        steps counted back from the last one. ``x``: (B, C, L) -> (B, C_out, ceil(L / stride))."""
        k = self.kernel_size[0]
        off = (x.shape[-1] - 1) % stride
        return F.conv1d(F.pad(x, (k - 1, 0))[..., off:], self.weight, self.bias, stride=stride)


class TemporalBlock(nn.Module):
    """Residual block: two causal dilated convs with ReLU and dropout, residual (1x1 conv if needed), ReLU."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, dilation: int, dropout: float) -> None:
        super().__init__()
        self.dilation = dilation
        self.conv1 = CausalConv1d(c_in, c_out, kernel_size, dilation)
        self.conv2 = CausalConv1d(c_out, c_out, kernel_size, dilation)
        self.drop = nn.Dropout(dropout)
        self.downsample = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.drop(torch.relu(self.conv1(x)))
        h = self.drop(torch.relu(self.conv2(h)))
        res = x if self.downsample is None else self.downsample(x)
        return torch.relu(h + res)

    def forward_sub(self, x: torch.Tensor, stride: int) -> torch.Tensor:
        """``x`` subsampled every ``dilation`` steps; returns the block output every ``stride`` such steps."""
        h = self.drop(torch.relu(self.conv1.forward_sub(x, 1)))
        h = self.drop(torch.relu(self.conv2.forward_sub(h, stride)))
        res = x if self.downsample is None else self.downsample(x)
        off = (x.shape[-1] - 1) % stride
        return torch.relu(h + res[..., off::stride])


def tcn_receptive_field(kernel_size: int, dilations: Sequence[int], front_kernel: int | None = None) -> int:
    """Steps of input that influence one output: ``1 + (k0 - 1) + sum 2 (k - 1) d``."""
    rf = 1 + 2 * (kernel_size - 1) * sum(dilations)
    return rf + (front_kernel - 1 if front_kernel else 0)


class TCNNet(nn.Module):
    """(Optional front Conv1d + ReLU) -> TCN blocks -> Linear on the last step. ``x``: (B, F, W) -> (B, n_out)."""

    def __init__(self, in_features: int, n_out: int, channels: int = 64, kernel_size: int = 3,
                 dilations: Sequence[int] = (1, 2, 4, 8), dropout: float = 0.2,
                 front_channels: int | None = None, front_kernel: int = 3, fast: bool = True) -> None:
        super().__init__()
        self.dilations = tuple(int(d) for d in dilations)
        self.kernel_size = kernel_size
        self.front_kernel = front_kernel if front_channels else None
        self.front = CausalConv1d(in_features, front_channels, front_kernel) if front_channels else None
        c = front_channels or in_features
        blocks = []
        for d in self.dilations:
            blocks.append(TemporalBlock(c, channels, kernel_size, d, dropout))
            c = channels
        self.blocks = nn.ModuleList(blocks)
        self.head = nn.Linear(channels, n_out)
        self.fast = fast
        self.can_prune = all(b % a == 0 for a, b in zip(self.dilations, self.dilations[1:]))

    @property
    def receptive_field(self) -> int:
        return tcn_receptive_field(self.kernel_size, self.dilations, self.front_kernel)

    def features_sequence(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.front(x)) if self.front is not None else x
        for b in self.blocks:
            h = b(h)
        return h

    def forward_sequence(self, x: torch.Tensor) -> torch.Tensor:
        """Output at every step (causal): (B, F, W) -> (B, n_out, W)."""
        return self.head(self.features_sequence(x).transpose(1, 2)).transpose(1, 2)

    def forward_plain(self, x: torch.Tensor) -> torch.Tensor:
        """Reference evaluation: the whole sequence, then the last step."""
        return self.head(self.features_sequence(x)[..., -1])

    def forward_last(self, x: torch.Tensor) -> torch.Tensor:
        """Last-step output computing only the positions it depends on (see module docstring)."""
        if not self.can_prune:
            return self.forward_plain(x)
        ds = self.dilations
        if self.front is not None:
            h = torch.relu(self.front.forward_sub(x, ds[0]))
        else:
            h = x[..., (x.shape[-1] - 1) % ds[0]::ds[0]]
        for i, b in enumerate(self.blocks):
            stride = ds[i + 1] // ds[i] if i + 1 < len(ds) else h.shape[-1]
            h = b.forward_sub(h, stride)
        return self.head(h[..., -1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_last(x) if self.fast else self.forward_plain(x)


def joint_input_index(n_joints: int, signals: int, joint: int) -> list[int]:
    """Feature columns of joints ``joint..n-1`` of every signal (signal-major layout): the optimised input."""
    return [s * n_joints + j for s in range(signals) for j in range(joint, n_joints)]


class JointwiseTCNNet(nn.Module):
    """One CNN-TCN per joint ``i``, fed joints ``i..n`` of every signal, one output each (Section V.B)."""

    def __init__(self, n_joints: int, signals: int, channels: int = 32, kernel_size: int = 2,
                 dilations: Sequence[int] = (1, 2, 4), dropout: float = 0.2, front_channels: int | None = 32,
                 front_kernel: int = 2, fast: bool = True) -> None:
        super().__init__()
        self.n_joints = n_joints
        self.index = [joint_input_index(n_joints, signals, i) for i in range(n_joints)]
        for i, idx in enumerate(self.index):
            self.register_buffer(f"idx{i}", torch.tensor(idx, dtype=torch.long), persistent=False)
        self.nets = nn.ModuleList(
            TCNNet(len(idx), 1, channels, kernel_size, dilations, dropout, front_channels, front_kernel, fast)
            for idx in self.index)

    @property
    def receptive_field(self) -> int:
        return self.nets[0].receptive_field

    def _inputs(self, x: torch.Tensor) -> list[torch.Tensor]:
        return [x.index_select(1, getattr(self, f"idx{i}")) for i in range(self.n_joints)]

    def forward_sequence(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([net.forward_sequence(xi) for net, xi in zip(self.nets, self._inputs(x))], dim=1)

    def forward_plain(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([net.forward_plain(xi) for net, xi in zip(self.nets, self._inputs(x))], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([net(xi) for net, xi in zip(self.nets, self._inputs(x))], dim=1)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


# --- predictors --------------------------------------------------------------------------------------------------
class CNNTCNPredictor(NetworkPredictor):
    """CNN-TCN as the paper's Fig. 4: causal Conv1d(F -> ``conv_channels``, ``conv_kernel``) + ReLU, the TCN (causal
    dilated residual blocks of ``channels``, ``kernel_size``, ``dilations``, ``dropout``, ReLU), Linear to n
    torques. ``conv_channels=None``: no front convolution, the plain TCN (registry ``tcn``). ``target``,
    ``inputs``, ``linear_skip``, ``seed``, ``training``: see :class:`learners.trainer.NetworkPredictor`.

    The one constructor of the TCN family: ``tcn``, ``cnn_tcn``, ``cnn_tcn_rf`` and the optimised-input
    :class:`JointwiseCNNTCNPredictor` (``cnn_tcn_opt``) differ in the registry's options only."""

    def __init__(self, *, conv_channels: int | None = 64, conv_kernel: int = 3, channels: int = 64,
                 kernel_size: int = 3, dilations: Sequence[int] = (1, 2, 4, 8), dropout: float = 0.2,
                 target: str = "absolute", inputs: str = "raw", linear_skip: bool | str = True, fast: bool = True,
                 seed: int = 0, training: Training = DEFAULT_TRAINING) -> None:
        self.conv_channels = conv_channels
        self.conv_kernel = conv_kernel
        self.channels = channels
        self.kernel_size = kernel_size
        self.dilations = dilations
        self.dropout = dropout
        self.target = target
        self.inputs = inputs
        self.linear_skip = linear_skip
        self.fast = fast
        self.seed = seed
        self.training = training

    def _build_module(self, n_features: int, n_joints: int) -> nn.Module:
        return TCNNet(n_features, n_joints, self.channels, self.kernel_size, self.dilations, self.dropout,
                      front_channels=self.conv_channels, front_kernel=self.conv_kernel, fast=self.fast)


#: the optimised-input CNN-TCN's options (paper Sec. V.B, Table II): half the channels, kernel 2, dilations 1,2,4
JOINTWISE_OPTIONS = {"conv_channels": 32, "conv_kernel": 2, "channels": 32, "kernel_size": 2, "dilations": (1, 2, 4)}


class JointwiseCNNTCNPredictor(CNNTCNPredictor):
    """CNN-TCN with the optimised input (Section V.B, Table II): one CNN-TCN per joint ``i`` fed joints ``i..n``
    of every signal, one output each; the registry's ``cnn_tcn_opt`` gives it the paper's sizes
    (:data:`JOINTWISE_OPTIONS`: half the channels (32), kernel 2 (front conv and TCN), dilations 1, 2, 4).

    The ``n`` models share nothing; they are trained together on the summed MSE, which for disjoint parameters and
    Adam equals training each on its own with the same batches (early stopping is common to all).
    """

    def _skip_mask(self, n_features: int, n_joints: int, window: int) -> torch.Tensor:
        """Output ``i``'s skip path sees joints ``i..n`` only, as its network (the optimised input)."""
        mask = torch.zeros(n_joints, n_features, window)
        for i in range(n_joints):
            mask[i, joint_input_index(n_joints, n_features // n_joints, i)] = 1.0
        return mask

    def _build_module(self, n_features: int, n_joints: int) -> nn.Module:
        return JointwiseTCNNet(n_joints, n_features // n_joints, self.channels, self.kernel_size, self.dilations,
                               self.dropout, self.conv_channels, self.conv_kernel, fast=self.fast)


def parameter_report(n_joints: int = 6, task: str = "forecast") -> str:
    """Parameter counts of the paper's CNN-TCN and of the optimised-input models (the paper: about 14%)."""
    s = 4 if task.startswith("forecast") else 3
    f = s * n_joints
    normal = count_parameters(CNNTCNPredictor()._build_module(f, n_joints))
    joint = JointwiseCNNTCNPredictor(**JOINTWISE_OPTIONS)._build_module(f, n_joints)
    per = [count_parameters(net) for net in joint.nets]
    lines = [f"CNN-TCN parameters ({task}, {f} input features): normal input {normal:,}",
             "optimised input, per joint model: " + ", ".join(f"J{i + 1} {p:,} ({p / normal:.1%})"
                                                            for i, p in enumerate(per)),
             f"optimised input, all {n_joints} models: {sum(per):,} ({sum(per) / normal:.1%} of normal); "
             f"the paper: about 14% (matches one joint-1 model: {per[0] / normal:.1%})"]
    return "\n".join(lines)
