"""Network predictors: causality, receptive field, parameter counts, fast paths, training, save/load, validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmark.data.windows import WindowSet
from learners.base import load
from learners.export import export_numpy, export_torchscript
from learners.lstm import LSTMNet, McLSTMNet
from learners.registry import make
from learners.tcn import CNNTCNPredictor, JointwiseTCNNet, TCNNet, count_parameters, tcn_receptive_field

torch.set_num_threads(1)
N_J = 6
TINY = {"max_epochs": 3, "lr": 1e-2, "progress": False, "n_threads": 1}  # enough to learn something
BARE = {**TINY, "linear_skip": False}  # the bare architectures (the skip path has its own test)


def windows(b: int = 96, w: int = 8, task: str = "forecast", seed: int = 0) -> WindowSet:
    """Synthetic windows built here from arrays (the layout of benchmark.data.windows)."""
    rng = np.random.default_rng(seed)
    f = 4 * N_J if task == "forecast" else 3 * N_J
    x = rng.normal(size=(b, w, f)) * np.linspace(0.5, 3.0, f) + np.linspace(-1.0, 1.0, f)
    k_next = rng.normal(size=(b, 3 * N_J))
    if task == "forecast":
        tau_last = x[:, -1, 3 * N_J:].copy()
        y = 0.8 * tau_last + 0.3 * x[:, -1, :N_J] + 0.1 * rng.normal(size=(b, N_J))
    else:
        tau_last = None
        y = x[:, -1, :N_J] - 0.5 * x[:, -2, N_J:2 * N_J] + 0.1 * rng.normal(size=(b, N_J))
    return WindowSet(x=x, y=y, k_next=k_next, task=task, tau_last=tau_last)


def small_modules(f: int = 4 * N_J) -> dict[str, torch.nn.Module]:
    torch.manual_seed(0)
    return {
        "tcn": TCNNet(f, N_J, channels=8, kernel_size=3, dilations=(1, 2, 4, 8)),
        "cnn_tcn": TCNNet(f, N_J, channels=8, front_channels=8, front_kernel=3),
        "cnn_tcn_opt": JointwiseTCNNet(N_J, f // N_J, channels=4, kernel_size=2, dilations=(1, 2, 4),
                                       front_channels=4, front_kernel=2),
        "lstm": LSTMNet(f, N_J, hidden=8, layers=2),
        "cnn_lstm": LSTMNet(f, N_J, hidden=8, layers=1, conv_channels=8),
        "mc_lstm": McLSTMNet(N_J, f // N_J, hidden=4, dense=8),
    }


@pytest.mark.parametrize("name", ["tcn", "cnn_tcn", "cnn_tcn_opt", "lstm", "cnn_lstm", "mc_lstm"])
def test_causal(name: str) -> None:
    m = small_modules()[name].eval()
    x = torch.randn(3, 4 * N_J, 20)
    s = 11
    x2 = x.clone()
    x2[..., s + 1:] += torch.randn(3, 4 * N_J, 20 - s - 1)
    with torch.no_grad():
        a, b = m.forward_sequence(x), m.forward_sequence(x2)
        assert torch.allclose(a[..., -1], m(x), atol=1e-6)  # forward = last step of the sequence
    assert torch.equal(a[..., :s + 1], b[..., :s + 1])  # nothing after s reaches the output at s
    assert not torch.allclose(a[..., s + 1:], b[..., s + 1:])  # ...but the change is seen afterwards


@pytest.mark.parametrize("kernel,dilations,front", [(3, (1, 2, 4, 8), None), (3, (1, 2, 4, 8), 3),
                                                    (2, (1, 2, 4), 2), (4, (1, 3), None), (2, (2, 4), None)])
def test_receptive_field_equals_formula(kernel: int, dilations: tuple[int, ...], front: int | None) -> None:
    expected = 1 + (front - 1 if front else 0) + sum(2 * (kernel - 1) * d for d in dilations)
    assert tcn_receptive_field(kernel, dilations, front) == expected
    torch.manual_seed(1)
    m = TCNNet(3, 2, channels=4, kernel_size=kernel, dilations=dilations, dropout=0.0,
               front_channels=4 if front else None, front_kernel=front or 3).eval()
    assert m.receptive_field == expected
    length = expected + 6
    t = length - 1
    x = torch.randn(1, 3, length, dtype=torch.float64)
    m = m.double()
    with torch.no_grad():
        base = m.forward_sequence(x)[..., t]
        for pos, seen in ((t - expected + 1, True), (t - expected, False), (0, False)):
            x2 = x.clone()
            x2[..., pos] += 5.0
            changed = not torch.equal(m.forward_sequence(x2)[..., t], base)
            assert changed == seen, f"input at t-{t - pos} {'should' if seen else 'should not'} reach t"


def _conv(c_in: int, c_out: int, k: int) -> int:
    return c_in * c_out * k + c_out


def test_parameter_counts() -> None:
    f, n = 24, 6
    cnn_tcn = CNNTCNPredictor()._build_module(f, n)
    expected = _conv(f, 64, 3) + 4 * 2 * _conv(64, 64, 3) + 64 * n + n
    assert count_parameters(cnn_tcn) == expected == 103_878  # the ~104k of SPEC's measured facts
    tcn = make("tcn")._build_module(f, n)
    expected_tcn = (_conv(f, 64, 3) + _conv(64, 64, 3) + _conv(f, 64, 1)) + 3 * 2 * _conv(64, 64, 3) + 64 * n + n
    assert count_parameters(tcn) == expected_tcn
    opt = make("cnn_tcn_opt")._build_module(f, n)
    per = [count_parameters(net) for net in opt.nets]
    assert per == [_conv(4 * (n - i), 32, 2) + 3 * 2 * _conv(32, 32, 2) + 32 + 1 for i in range(n)]
    assert 0.12 < per[0] / expected < 0.15  # the paper: "about 14%" of the parameters
    assert count_parameters(opt) == sum(per)


@pytest.mark.parametrize("w", [5, 8, 16, 17])
@pytest.mark.parametrize("cfg", [dict(kernel_size=3, dilations=(1, 2, 4, 8), front_channels=8),
                                 dict(kernel_size=2, dilations=(1, 2, 4), front_channels=None),
                                 dict(kernel_size=3, dilations=(2, 4), front_channels=None),
                                 dict(kernel_size=2, dilations=(1, 3, 6), front_channels=6, front_kernel=2)])
def test_pruned_forward_matches_plain(w: int, cfg: dict) -> None:
    torch.manual_seed(2)
    m = TCNNet(10, 3, channels=8, dropout=0.0, **cfg)
    x = torch.randn(4, 10, w)
    # values and gradients: training through the pruned path is training the same function
    a = m.forward_plain(x)
    ga = torch.autograd.grad(a.square().sum(), list(m.parameters()))
    b = m.forward_last(x)
    gb = torch.autograd.grad(b.square().sum(), list(m.parameters()))
    assert torch.allclose(a, b, atol=1e-5, rtol=1e-5)
    for u, v in zip(ga, gb):
        assert torch.allclose(u, v, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("name", ["cnn_tcn", "tcn_inc", "cnn_tcn_opt"])
def test_exported_runtimes_match_plain(name: str) -> None:
    ws = windows(64, 16)
    p = make(name, channels=16, **BARE).fit(ws)
    plain = p.module_.forward_plain if hasattr(p.module_, "forward_plain") else None
    xt = torch.from_numpy(((ws.x - p.x_scaler_.mean) / p.x_scaler_.std).astype(np.float32)
                          .transpose(0, 2, 1).copy())
    with torch.no_grad():
        ref = plain(xt).numpy()
    fast = export_numpy(p)
    z = np.stack([fast.standardised_one(ws.x[b]) for b in range(len(ws))])
    assert np.abs(z - ref).max() < 1e-5
    assert np.allclose(fast.predict(ws.x, ws.tau_last), p.predict(ws), rtol=1e-5, atol=1e-5)
    traced = export_torchscript(p)
    with torch.no_grad():
        assert np.abs(traced(xt[:1]).numpy() - ref[:1]).max() < 1e-5
    with pytest.raises(ValueError, match=r"expected one window of shape \(16, 24\)"):
        fast.predict_one(ws.x[0, :8])


def test_overfits_a_tiny_batch() -> None:
    rng = np.random.default_rng(3)
    ws = windows(48, 8)
    ws.y = rng.normal(size=ws.y.shape) * 5.0  # random targets: only memorising fits them
    p = make("cnn_tcn", conv_channels=32, channels=32, dropout=0.0, lr=3e-3, max_epochs=400, patience=400,
             lr_schedule="none", progress=False, n_threads=1, linear_skip=False).fit(ws, val=ws)
    first, last = p.history_[0]["train_loss"], p.history_[-1]["train_loss"]
    assert first > 0.5
    assert last < 0.02 * first
    assert np.abs(p.predict(ws) - ws.y).mean() < 0.5  # Nm, targets of std 5


def _weights(p) -> list[torch.Tensor]:
    return [v.clone() for v in p.module_.state_dict().values()]


def test_same_seed_same_weights() -> None:
    ws = windows(128, 8)
    kw = {"channels": 8, "max_epochs": 2, "progress": False, "n_threads": 1, "linear_skip": False}
    a = _weights(make("tcn", seed=7, **kw).fit(ws))
    b = _weights(make("tcn", seed=7, **kw).fit(ws))
    c = _weights(make("tcn", seed=8, **kw).fit(ws))
    assert all(torch.equal(u, v) for u, v in zip(a, b))
    assert not all(torch.equal(u, v) for u, v in zip(a, c))


@pytest.mark.parametrize("name,task", [("tcn", "forecast"), ("cnn_tcn_inc", "forecast"),
                                       ("cnn_tcn_opt", "inverse_dynamics"), ("lstm", "inverse_dynamics"),
                                       ("mc_lstm_inc", "forecast"), ("cnn_lstm", "forecast")])
def test_save_load_round_trip(tmp_path, name: str, task: str) -> None:
    ws = windows(64, 6, task=task)
    p = make(name, **BARE).fit(ws)
    p.save(tmp_path / "m.pt")
    q = load(tmp_path / "m.pt")
    assert type(q) is type(p) and q.name == name
    assert q.get_params() == p.get_params()
    assert np.array_equal(q.predict(ws), p.predict(ws))
    assert q.history_ == p.history_
    assert np.array_equal(q.x_scaler_.std, p.x_scaler_.std)


def test_increment_target_adds_tau_last_back() -> None:
    ws = windows(64, 6)
    p = make("tcn_inc", **BARE).fit(ws)
    z = p.predict_standardised(ws)
    assert np.allclose(p.predict(ws), p.y_scaler_.inverse(z) + ws.tau_last)
    assert np.allclose(p.y_scaler_.mean, (ws.y - ws.tau_last)[: int(0.8 * len(ws))].mean(0), atol=1e-9)
    with pytest.raises(ValueError, match="increment"):
        make("tcn_inc", **BARE).fit(windows(64, 6, task="inverse_dynamics"))


def test_predict_rejects_wrong_input() -> None:
    ws = windows(64, 8)
    p = make("cnn_tcn", channels=8, conv_channels=8, **BARE).fit(ws)
    with pytest.raises(ValueError, match="not fitted"):
        make("cnn_tcn").predict(ws)
    bad_f = WindowSet(x=ws.x[:, :, :18], y=ws.y, k_next=ws.k_next, task="forecast", tau_last=ws.tau_last)
    with pytest.raises(ValueError, match=r"expects x of shape \(B, W, 24\), got \(64, 8, 18\)"):
        p.predict(bad_f)
    bad_w = WindowSet(x=ws.x[:, 2:], y=ws.y, k_next=ws.k_next, task="forecast", tau_last=ws.tau_last)
    with pytest.raises(ValueError, match="W=8"):
        p.predict(bad_w)
    with pytest.raises(ValueError, match="fitted on task 'forecast'"):
        p.predict(windows(64, 8, task="inverse_dynamics"))
    flat = WindowSet(x=ws.x[:, 0], y=ws.y, k_next=ws.k_next, task="forecast", tau_last=ws.tau_last)
    with pytest.raises(ValueError, match=r"\(B, W, F\)"):
        p.predict(flat)
    with pytest.raises(ValueError, match="WindowSet"):
        p.predict(ws.x)
    inc = make("tcn_inc", channels=8, **BARE).fit(ws)
    no_tau = WindowSet(x=ws.x, y=ws.y, k_next=ws.k_next, task="forecast")
    with pytest.raises(ValueError, match="tau_last"):
        inc.predict(no_tau)


def test_early_stopping_and_budget() -> None:
    from learners.convergence import TrainingFailed

    ws = windows(200, 6)
    with pytest.raises(TrainingFailed) as err:  # lr 0: nothing learnt, which is a failure, never a result
        make("tcn", channels=8, lr=0.0, max_epochs=50, patience=3, progress=False, n_threads=1,
             linear_skip=False).fit(ws)
    rep = err.value.report
    assert err.value.reason == "no_improvement" and len(rep.history) == 3  # epoch 0 best, 3 epochs without gain
    with pytest.raises(TrainingFailed, match="diverged|non_finite"):  # far too large: never a result
        make("tcn", channels=8, lr=1e3, max_epochs=20, patience=20, progress=False, n_threads=1).fit(ws)
    p = make("tcn", channels=8, lr=3e-2, max_epochs=400, patience=3, min_rel_improvement=0.05, linear_skip=False,
             progress=False,
             n_threads=1).fit(ws)
    assert p.training_["stop_reason"] == "early_stop" and p.training_["converged"]
    assert len(p.history_) - 3 <= p.training_["best_epoch"] <= len(p.history_)  # best kept, margin decides the stop
    assert p.history_[-1]["samples_seen"] == len(p.history_) * 160
    b = make("tcn", channels=8, lr=3e-3, max_epochs=2, patience=3, progress=False, n_threads=1).fit(ws)
    assert b.training_["stop_reason"] == "budget" and not b.training_["converged"]
    with pytest.raises(TrainingFailed, match="zero_epochs"):
        make("tcn", channels=8, max_epochs=0, progress=False, n_threads=1).fit(ws)
    with pytest.raises(TrainingFailed, match="non_finite"):
        make("tcn", channels=8, lr=1e6, max_epochs=50, patience=50, progress=False, n_threads=1).fit(
            WindowSet(x=ws.x * 1e3, y=ws.y, k_next=ws.k_next, task="forecast", tau_last=ws.tau_last))
    q = make("tcn", channels=8, max_train_windows=50, **BARE).fit(ws)
    assert q.history_[0]["epoch"] == 1
    assert np.all(np.isfinite(q.predict(ws)))


@pytest.mark.parametrize("schedule", ["plateau", "none"])
def test_a_larger_budget_changes_nothing_before_the_smaller_one_ends(schedule: str) -> None:
    """Raising max_epochs only lets a unit go on: the first epochs are the same (what lets a profile's budget be
    raised without rerunning the units that stopped before it)."""
    ws = windows(200, 6)
    kw = dict(channels=8, lr=3e-3, patience=50, lr_schedule=schedule, progress=False, n_threads=1)
    short = make("tcn", max_epochs=3, **kw).fit(ws)
    long = make("tcn", max_epochs=6, **kw).fit(ws)
    strip = [{k: v for k, v in h.items() if k != "time_s"} for h in long.history_[:3]]
    assert strip == [{k: v for k, v in h.items() if k != "time_s"} for h in short.history_]
    assert short.training_["stop_reason"] == "budget" and len(long.history_) == 6


def test_bench_quick_runs_and_fast_paths_agree(capsys) -> None:
    from benchmark.tools.learners_bench import main

    res = main(quick=True, threads=1)
    torch.set_num_threads(1)
    out = capsys.readouterr().out
    assert "training throughput" in out and "latency" in out and "about 14%" in out
    for k in ("train_cnn_tcn", "train_cnn_tcn_plain", "train_tcn", "train_lstm", "latency_us_numpy",
              "latency_us_eager_plain"):
        assert res[k] > 0
    assert max(res["max_dev_numpy"], res["max_dev_torchscript"], res["max_dev_eager_pruned"]) < 1e-5


def _nonlinear(b: int, w: int, seed: int = 0) -> WindowSet:
    """Forecast windows whose target has a linear part and a nonlinear one (the squared velocity)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(b, w, 4 * N_J))
    tau_last = x[:, -1, 3 * N_J:].copy()
    y = 0.8 * tau_last + 0.3 * x[:, -1, :N_J] + 0.5 * x[:, -1, N_J:2 * N_J] ** 2 \
        + 0.05 * rng.normal(size=(b, N_J))
    return WindowSet(x=x, y=y, k_next=np.zeros((b, 3 * N_J)), task="forecast", tau_last=tau_last)


@pytest.mark.parametrize("name", ["cnn_tcn", "cnn_tcn_opt"])
def test_linear_skip_starts_at_arx_and_learns_the_rest(name: str) -> None:
    """The skip path is initialised at the ridge solution: epoch 0 is ARX-like; training then beats ARX on a
    target with a nonlinear part, and the NumPy export reproduces the skip network."""
    train, val, test = _nonlinear(3000, 8, 0), _nonlinear(600, 8, 1), _nonlinear(600, 8, 2)
    arx = make("arx").fit(train, val)
    arx_mse = float(np.mean((arx.predict(test) - test.y) ** 2))
    kw = {"channels": 16, "conv_channels": 16, "lr": 1e-2, "max_epochs": 25, "patience": 5, "dropout": 0.0,
          "progress": False, "n_threads": 1}
    p = make(name, **kw).fit(train, val)
    assert p.training_["best_epoch"] > 0
    if name == "cnn_tcn":  # epoch 0 = ridge on standardised targets + an untrained net (small): near ARX
        assert p.training_["initial_val_loss"] < 1.2 * min(arx.val_scores_)
    net_mse = float(np.mean((p.predict(test) - test.y) ** 2))
    assert net_mse < 0.5 * arx_mse, (net_mse, arx_mse)
    fast = export_numpy(p)
    assert np.allclose(fast.predict(test.x[:20]), p.predict(WindowSet(
        x=test.x[:20], y=test.y[:20], k_next=test.k_next[:20], task="forecast", tau_last=test.tau_last[:20])),
        rtol=1e-4, atol=1e-4)


def test_arx_recovers_a_linear_system_and_picks_alpha_on_validation() -> None:
    """On data that is exactly linear in the window (plus small noise), ARX is the oracle."""
    rng = np.random.default_rng(4)
    b, w, f = 4000, 6, 4 * N_J
    x = rng.normal(size=(b, w, f))
    coef = rng.normal(size=(w * f, N_J)) * 0.2
    y = x.reshape(b, -1) @ coef + 0.01 * rng.normal(size=(b, N_J))
    ws = WindowSet(x=x, y=y, k_next=np.zeros((b, 3 * N_J)), task="forecast", tau_last=x[:, -1, 3 * N_J:].copy())
    p = make("arx").fit(ws)
    assert np.abs(p.predict(ws) - y).mean() < 0.02
    assert p.alpha_ <= 1e-3 and len(p.val_scores_) == len(p.alphas)  # little noise: little regularisation
    assert p.val_scores_[p.alphas.index(p.alpha_)] == min(p.val_scores_)
    inc = make("arx_inc").fit(ws)
    assert np.abs(inc.predict(ws) - y).mean() < 0.02
    with pytest.raises(ValueError, match="increment"):
        make("arx_inc").fit(windows(64, 6, task="inverse_dynamics"))


# --- inverse dynamics: sin q, cos q inputs, no ARX skip path (learners.trainer.TrigInput) -----------------------------
def gravity_windows(b: int = 400, w: int = 6, seed: int = 0) -> WindowSet:
    """Inverse-dynamics windows whose target is gravity-like, ``3 sin q + 2 cos q`` per joint at the last row [Nm]
    (q uniform over a full turn: far from linear)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(b, w, 3 * N_J))
    x[..., :N_J] = rng.uniform(-np.pi, np.pi, size=(b, w, N_J))
    q = x[:, -1, :N_J]
    y = 3.0 * np.sin(q) + 2.0 * np.cos(q) + 0.01 * rng.normal(size=(b, N_J))
    return WindowSet(x=x, y=y, k_next=rng.normal(size=(b, 3 * N_J)), task="inverse_dynamics")


def test_trig_input_appends_sin_and_cos_of_the_raw_angles() -> None:
    from learners.scaling import Standardizer
    from learners.trainer import TrigInput, to_channels_first

    ws = gravity_windows(8)
    sc = Standardizer.fit_windows(ws.x)
    m = TrigInput(torch.nn.Identity(), N_J, sc.mean[:N_J], sc.std[:N_J])
    x = to_channels_first(ws.x, sc)  # (B, F, W)
    out = m.features(x).numpy()
    q = ws.x.transpose(0, 2, 1)[:, :N_J]
    assert out.shape == (8, 5 * N_J, 6)
    np.testing.assert_allclose(out[:, :3 * N_J], x.numpy())
    np.testing.assert_allclose(out[:, 3 * N_J:4 * N_J], np.sin(q), atol=1e-5)
    np.testing.assert_allclose(out[:, 4 * N_J:], np.cos(q), atol=1e-5)


def test_inputs_and_skip_auto_give_inverse_dynamics_trig_inputs_and_no_arx_skip() -> None:
    from learners.trainer import SkipNet, TrigInput

    idw = gravity_windows(64)
    auto = {"inputs": "auto", "linear_skip": "auto"}
    for name in ("cnn_tcn", "cnn_tcn_opt", "mc_lstm"):
        p = make(name, **auto, **TINY).fit(idw)
        assert isinstance(p.module_, TrigInput) and not isinstance(p.module_.inner, SkipNet), name
    assert isinstance(make("cnn_tcn_trig", **TINY).fit(idw).module_, TrigInput)
    fc = make("cnn_tcn_trig", **TINY).fit(windows(64))  # the forecast keeps the raw window and the ARX start
    assert isinstance(fc.module_, SkipNet)
    assert isinstance(make("cnn_tcn", **TINY).fit(idw).module_, SkipNet)  # the default: raw window, ARX start
    bare = make("cnn_tcn_paper", **TINY).fit(idw)  # the paper's architecture as it is
    assert isinstance(bare.module_, TCNNet)
    assert bare.get_params()["inputs"] == "raw" and bare.get_params()["linear_skip"] is False


def test_trig_skip_path_fits_a_gravity_like_target_where_arx_cannot() -> None:
    """Known answer: with sin q, cos q among its inputs the ridge start of the skip path represents
    ``3 sin q + 2 cos q`` (error near the 0.01 Nm noise); on the raw window it is ARX, a linear fit of a sinusoid."""
    train, test = gravity_windows(400), gravity_windows(200, seed=1)
    start = {**TINY, "max_epochs": 1, "lr": 1e-7, "channels": 8, "conv_channels": 8, "linear_skip": True}
    trig = make("cnn_tcn", inputs="trig", **start).fit(train)
    raw = make("cnn_tcn", inputs="raw", **start).fit(train)
    e_trig = np.abs(trig.predict(test) - test.y).mean()
    e_raw = np.abs(raw.predict(test) - test.y).mean()
    assert e_trig < 0.15 and e_raw > 1.0, (e_trig, e_raw)


def test_trig_network_exports_to_the_same_predictions() -> None:
    ws = gravity_windows(32, w=8)
    p = make("cnn_tcn_trig", channels=8, conv_channels=8, **TINY).fit(ws)
    fast = export_numpy(p)
    np.testing.assert_allclose(fast.predict(ws.x), p.predict(ws), atol=1e-4)
