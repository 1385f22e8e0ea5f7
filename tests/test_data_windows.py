"""Preprocessing (2 Hz filter, causality), splits (membership, no leakage) and windows (views, content)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.data import twin
from benchmark.data.preprocess import Prepared, acceleration, lowpass, prepare
from benchmark.data.splits import SETS, in_set, paper_split, select
from benchmark.data.windows import feature_index, make_windows, optimised_input


def _gain(kind: str, f: float, fs: float = 24.0) -> float:
    t = np.arange(0, 200, 1 / fs)
    y = lowpass(np.sin(2 * np.pi * f * t)[:, None], fs, 2.0, kind)[:, 0]
    core = slice(len(t) // 4, 3 * len(t) // 4)
    return float(np.sqrt(2) * np.std(y[core]))


def test_filter_cutoff_measured():
    # causal Butterworth: -3 dB at the cut-off; zero-phase (filtfilt): squared, -6 dB; measured on sines
    assert abs(_gain("causal", 2.0) - 1 / np.sqrt(2)) < 0.02
    assert abs(_gain("zero_phase", 2.0) - 0.5) < 0.02
    freqs = np.linspace(1.0, 3.0, 81)
    g = np.array([_gain("causal", f) for f in freqs])
    f3 = freqs[np.argmin(np.abs(g - 1 / np.sqrt(2)))]
    assert abs(f3 - 2.0) < 0.05
    assert _gain("causal", 0.2) > 0.99 and _gain("causal", 8.0) < 0.1


def test_acceleration_accuracy_and_causality():
    fs = 24.0
    t = np.arange(0, 30, 1 / fs)
    w = 2 * np.pi * 0.25
    qd = np.column_stack([np.sin(w * t), np.cos(w * t)])
    true = np.column_stack([w * np.cos(w * t), -w * np.sin(w * t)])
    core = slice(100, -100)
    a0 = acceleration(t, qd, kind="zero_phase")
    assert np.abs(a0 - true)[core].max() < 0.02 * w
    a1 = acceleration(t, qd, kind="causal")
    assert np.abs(a1 - true)[core].max() < 0.3 * w  # causal filter lags, but tracks
    k = 300
    changed = qd.copy()
    changed[k + 1 :] += 5.0
    np.testing.assert_array_equal(acceleration(t, changed, kind="causal")[: k + 1], a1[: k + 1])
    assert not np.allclose(acceleration(t, changed, kind="zero_phase")[: k + 1], a0[: k + 1])
    # irregular stamps (UR10e-like 8/10/12 ms) go through a uniform grid and stay accurate
    rng = np.random.default_rng(0)
    ti = np.cumsum(rng.choice([0.008, 0.010, 0.012], size=3000))
    qi = np.column_stack([np.sin(w * ti)])
    ai = acceleration(ti, qi, kind="zero_phase")
    assert np.abs(ai[200:-200, 0] - w * np.cos(w * ti[200:-200])).max() < 0.03 * w


@pytest.fixture(scope="module")
def clips():
    return twin.make_twin(twin.small_config(n_train=48, n_test=48, train_samples=120, test_samples=(60, 80)))


def test_split_membership_rules(clips):
    for name in SETS:
        sp = paper_split(clips, name)
        assert len(sp.picked_train) == 15 and len(sp.test) == 15
        for c in sp.train + sp.val + sp.test:
            assert in_set(c, name)
        assert all(c.meta.role == "train" for c in sp.train + sp.val)
        assert all(c.meta.role == "test" for c in sp.test)
        assert len(sp.val) == 3 and len(sp.train) == 12
        assert not {c.meta.name for c in sp.train} & {c.meta.name for c in sp.val}
        again = paper_split(clips, name)
        assert [c.meta.name for c in again.val] == [c.meta.name for c in sp.val]
    sp = paper_split(clips, "low_speed_multi_load")
    assert all(c.meta.speed_pct <= 20 and 0 <= c.meta.payload_kg <= 4 for c in sp.train + sp.test)
    sp = paper_split(clips, "multi_speed_high_load")
    assert all(3.6 <= c.meta.payload_kg <= 4.1 for c in sp.train + sp.test)
    sp = paper_split(clips, "multi_speed_low_load")
    assert all(c.meta.payload_kg <= 0.8 for c in sp.train + sp.test)
    with pytest.raises(ValueError):
        select(clips[:3], "multi_speed_high_load", "train", 15)


def test_block_split_has_no_leakage(clips):
    sp = paper_split(clips, "multi_speed_low_load", by="block")
    assert len(sp.train) == len(sp.val) == 15
    W = 8
    for tr, va in zip(sp.train, sp.val):
        assert tr.meta.extra["parent"] == va.meta.extra["parent"]
        a, b = tr.meta.extra["rows"], va.meta.extra["rows"]
        assert a[1] == b[0] and b[0] - a[0] == round(0.8 * (b[1] - a[0]))
        wt = make_windows(tr, W, "forecast")
        wv = make_windows(va, W, "forecast")
        # no sample time used by a training window (inputs or target) appears in a validation window
        assert tr.t[-1] < va.t[0]
        assert len(wt) == len(tr) - W and len(wv) == len(va) - W


def _prep(T: int, n: int = 6, seed: int = 0) -> Prepared:
    r = np.random.default_rng(seed)
    arr = [r.standard_normal((T, n)) for _ in range(4)]
    return Prepared(t=np.arange(T) / 24.0, q=arr[0], qd=arr[1], qdd=arr[2], tau=arr[3], filter="causal",
                    cutoff_hz=2.0)


@pytest.mark.parametrize("task", ["forecast", "inverse_dynamics"])
def test_windows_are_views_and_match_indexing(task):
    p = _prep(50)
    W = 7
    ws = make_windows(p, W, task)
    F = 24 if task == "forecast" else 18
    nb = 50 - W if task == "forecast" else 50 - W + 1
    assert ws.x.shape == (nb, W, F) and ws.y.shape == (nb, 6) and ws.k_next.shape == (nb, 18)
    assert not ws.x.flags.writeable and not ws.x.flags.owndata
    assert np.shares_memory(ws.x[0], ws.x[1])  # overlapping windows share storage: no per-window copy
    sig = {"q": p.q, "qd": p.qd, "qdd": p.qdd, "tau": p.tau}
    for b in (0, 5, nb - 1):
        for w in range(W):  # window b covers rows b .. b+W-1 in both tasks
            for s in ("q", "qd", "qdd") + (("tau",) if task == "forecast" else ()):
                for j in (0, 5):
                    assert ws.x[b, w, feature_index(s, j)] == sig[s][b + w, j]
        target = b + W if task == "forecast" else b + W - 1
        np.testing.assert_array_equal(ws.y[b], p.tau[target])
        np.testing.assert_array_equal(ws.k_next[b], np.concatenate([p.q[target], p.qd[target], p.qdd[target]]))
        if task == "forecast":
            np.testing.assert_array_equal(ws.tau_last[b], p.tau[target - 1])
        else:
            np.testing.assert_array_equal(ws.k_next[b], ws.x[b, -1])
    with pytest.raises(ValueError):
        make_windows(p, 3, task)
    with pytest.raises(ValueError):
        make_windows(p, 25, task)


def test_multi_clip_windows_never_cross_boundaries():
    ps = [_prep(30, seed=1), _prep(45, seed=2), _prep(10, seed=3)]
    W = 12
    ws = make_windows(ps, W, "forecast")
    assert len(ws) == (30 - W) + (45 - W)  # the 10-sample clip has no window
    assert set(np.unique(ws.clip_id)) == {0, 1}
    for k, p in enumerate(ps[:2]):
        sub = ws.x[ws.clip_id == k]
        ref = make_windows(p, W, "forecast")
        np.testing.assert_array_equal(sub, ref.x)
        np.testing.assert_array_equal(ws.y[ws.clip_id == k], ref.y)
    per_clip = make_windows(ps, W, "forecast", concat=False)
    assert len(per_clip) == 2 and all(not w.x.flags.owndata for w in per_clip)


def test_optimised_input_view():
    p = _prep(40)
    ws = make_windows(p, 6, "forecast")
    for i in (0, 2, 5):
        v = optimised_input(ws, i, flat=False)
        assert v.shape == (len(ws), 6, 4, 6 - i) and np.shares_memory(v, ws.x)
        flat = optimised_input(ws, i)
        cols = [feature_index(s, j) for s in ("q", "qd", "qdd", "tau") for j in range(i, 6)]
        np.testing.assert_array_equal(flat, ws.x[:, :, cols])


def test_prepare_records_filter_and_default_per_task(clips):
    c = clips[0]
    assert prepare(c).filter == "causal"
    assert prepare(c, filter="zero_phase").filter == "zero_phase"
    np.testing.assert_array_equal(prepare(c).tau, c.tau)  # torque unfiltered
    np.testing.assert_array_equal(prepare(c).qd, c.qd)  # velocity unfiltered
    ws_f = make_windows(c, 4, "forecast")
    ws_i = make_windows(c, 4, "inverse_dynamics")
    pc, pz = prepare(c, "causal"), prepare(c, "zero_phase")
    np.testing.assert_array_equal(ws_f.x[:, -1, feature_index("qdd", 0)], pc.qdd[3:-1, 0])
    np.testing.assert_array_equal(ws_i.x[:, -1, feature_index("qdd", 0)], pz.qdd[3:, 0])
