"""Collision detection as the downstream test (benchmark.detection, benchmark.stages.detection): small synthetic data
and a small twin (SIMULATED), plus the UR10e push labelling on the shared data (skipped when absent)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from benchmark.data import twin
from benchmark.data.splits import Split
from benchmark.detection.contacts import ContactSpec, contact_torque, inject
from benchmark.detection.detector import Rows, count_events, free_mask, set_thresholds, smooth
from benchmark.detection.observer import dynamics_from_robot, momentum_observer
from benchmark.stages import detection as det
from benchmark.stages.windows import trimmed_windows

RATE = 24.0
W_MAX = 16


@pytest.fixture(scope="module")
def small_clips():
    """6 train + 3 test clips of a small twin (SIMULATED)."""
    clips = twin.make_twin(twin.small_config(n_train=6, n_test=3, train_samples=700, test_samples=(600, 650)))
    return [c for c in clips if c.meta.role == "train"], [c for c in clips if c.meta.role == "test"]


def run_context(cfg: dict, split: Split, out: Path):
    """The :class:`~benchmark.stages.context.RunContext` of a twin run holding one split."""
    from benchmark.datasets.twin import TwinDataset
    from benchmark.stages.context import RunContext
    from identification.cura6 import cura6

    return RunContext(cfg=cfg, dataset=TwinDataset(), splits={float(cfg["twin"]["noise_scale"]): {split.name: split}},
                      data_ids={float(cfg["twin"]["noise_scale"]): "tiny"}, out=out, _robot=cura6())


def _cfg(**detection) -> dict:
    from benchmark import config as config_mod

    cfg = config_mod.load("quick", None, [])
    cfg["splits"] = ["tiny"]
    cfg["tasks"] = ["forecast", "inverse_dynamics"]
    cfg["detection"] = det._merge(cfg["detection"], det._merge(
        {"ur10e_pushes": {"enabled": False}, "contacts": {"levels": [0.1, 0.3], "ramp_s": 0.0, "gap_s": [1.0, 2.0]}},
        detection))
    return cfg


@pytest.fixture(scope="module")
def runner(small_clips, tmp_path_factory):
    train, test = small_clips
    split = Split(name="tiny", train=train[:5], val=train[5:], test=test, val_mode="clip", rule="test split")
    return run_context(_cfg(), split, tmp_path_factory.mktemp("det"))


# --- injection -------------------------------------------------------------------------------------------------
def test_injection_truth_is_exact(small_clips):
    _, test = small_clips
    spec = ContactSpec(seed=3, levels=(0.1, 0.3))
    inj = inject(test, spec, RATE, first=W_MAX + 24, guard=24)
    combos = {(c.joint, c.kind, c.level) for c in inj.contacts}
    assert inj.n_dropped == 0 and len(combos) == 6 * 2 * 2 and len(inj.contacts) >= len(combos)
    one = inject(test, ContactSpec(seed=3, levels=(0.1, 0.3), fill=False), RATE, first=W_MAX + 24, guard=24)
    assert len(one.contacts) == 24 and len({(c.joint, c.kind, c.level) for c in one.contacts}) == 24
    assert {c.kind for c in inj.contacts} == {"impulse", "sustained"}
    assert {c.phase for c in inj.contacts} == {"moving", "resting"}
    for k, clip in enumerate(inj.clips):
        src = test[inj.source[k]]
        ext = clip.extra["tau_ext"]
        assert np.array_equal(clip.tau, src.tau + ext)  # tau_measured = tau + tau_ext, bit for bit
        assert np.array_equal(ext, contact_torque(inj.contacts, k, len(clip), clip.n_joints))
        assert np.array_equal(clip.q, src.q) and np.array_equal(clip.qd, src.qd)  # kinematics untouched
    for c in inj.contacts:
        ext = inj.clips[c.clip].extra["tau_ext"]
        seg = ext[c.start:c.end]
        assert np.count_nonzero(ext[:, [j for j in range(6) if j != c.joint]][c.start:c.end]) == 0
        assert np.all(seg[:, c.joint] != 0) and ext[c.start - 1, c.joint] == 0 and ext[c.end, c.joint] == 0
        assert np.max(np.abs(seg[:, c.joint])) == pytest.approx(abs(c.torque_nm))
        assert c.start >= W_MAX + 24
    again = inject(test, spec, RATE, first=W_MAX + 24, guard=24)
    assert [c.to_dict() for c in again.contacts] == [c.to_dict() for c in inj.contacts]  # deterministic by seed
    # the forecast input sees the injected torque: the trap is modelled, not assumed
    clean = trimmed_windows([test[s] for s in inj.source], 16, "forecast", "causal", W_MAX, 2.0)
    dirty = trimmed_windows(inj.clips, 16, "forecast", "causal", W_MAX, 2.0)
    ext_t = np.concatenate([c.extra["tau_ext"][W_MAX:] for c in inj.clips])
    assert np.allclose(dirty.y - clean.y, ext_t, atol=1e-12)
    ext_prev = np.concatenate([c.extra["tau_ext"][W_MAX - 1:-1] for c in inj.clips])
    assert np.allclose(dirty.x[:, -1, 18:] - clean.x[:, -1, 18:], ext_prev, atol=1e-12)


# --- thresholds --------------------------------------------------------------------------------------------------
def _ar_noise(hours: float, n: int, seed: int, n_clips: int = 3) -> tuple[np.ndarray, Rows]:
    rng = np.random.default_rng(seed)
    T = int(hours * 3600 * RATE / n_clips)
    parts, clip = [], []
    for k in range(n_clips):
        e = rng.standard_normal((T, n))
        x = np.empty_like(e)
        x[0] = e[0]
        for t in range(1, T):
            x[t] = 0.6 * x[t - 1] + e[t]
        parts.append(x * np.arange(1, n + 1))  # joints of different scales
        clip.append(np.full(T, k))
    clip = np.concatenate(clip)
    sample = np.concatenate([np.arange(T)] * n_clips)
    return np.concatenate(parts), Rows(clip=clip, sample=sample, rate_hz=RATE)


def test_thresholds_give_the_configured_rate_on_their_data():
    r, rows = _ar_noise(hours=3.0, n=3, seed=0)
    merge = 24
    for rate in (20.0, 60.0):
        th = set_thresholds(r, rows, rate, merge=merge, min_events=5)
        target = math.floor(rate * rows.hours)
        events = count_events(np.any(np.abs(r - th.m) > th.c, axis=1), rows, merge)
        assert th.method == "empirical" and events == th.events_on_set
        assert target - 2 <= events <= target, (rate, events, target)
    # smoothing: the same on the moving average
    th = set_thresholds(r, rows, 20.0, merge=merge, smoothing=3)
    x = smooth(r, rows, 3)
    events = count_events(np.any(np.abs(x - th.m) > th.c, axis=1), rows, merge)
    assert math.floor(20 * rows.hours) - 2 <= events <= math.floor(20 * rows.hours)


def test_extrapolated_thresholds_are_not_optimistic():
    """Minutes of data cannot show a 2/h rate: the tail fit extrapolates, conservatively for Gaussian noise."""
    short, rows = _ar_noise(hours=0.25, n=2, seed=1, n_clips=1)
    th = set_thresholds(short, rows, 2.0, merge=24)
    assert th.method == "extrapolated" and np.all(th.c > np.max(np.abs(short - th.m), axis=0))
    long, rows_l = _ar_noise(hours=8.0, n=2, seed=2, n_clips=4)
    measured = count_events(np.any(np.abs(long - th.m) > th.c, axis=1), rows_l, 24) / rows_l.hours
    assert measured <= 2.0 * 2.0


# --- detection on the small twin ----------------------------------------------------------------------------------
def test_oracle_detects_every_contact_above_the_noise_within_one_sample(runner):
    res = det.oracle_detection(runner, "tiny")
    data = det.split_data(runner, "tiny")
    th = np.asarray(res["thresholds"]["c_nm"]) + np.abs(res["thresholds"]["center_nm"])
    noise = np.std(data.test.y - data.test.true, axis=0)
    above = [i for i, c in enumerate(data.injection.contacts) if c.magnitude_nm > th[c.joint] + 4 * noise[c.joint]]
    assert len(above) >= len(data.injection.contacts) // 3
    pc = res["per_contact"]
    for i in above:
        assert pc["detected"][i], data.injection.contacts[i]
        assert pc["delay_ms"][i] <= 1000.0 / RATE + 1e-9
    assert res["false_alarms"] == 0  # noise alone, thresholds for 1/h


def _fit(name: str, runner, task: str):
    from benchmark.experiment import Unit
    from learners.registry import make

    sp = runner.splits[1.0]["tiny"]
    filt = runner.cfg["accel_filter"][task]
    train = trimmed_windows(sp.train, 16, task, filt, W_MAX, 2.0)
    kw = {"robot": runner.robot, "max_samples": 3000} if name != "persistence" else {}
    obj = make(name, **kw).fit(train)
    unit = Unit("main", "tiny", task, name, 0, 16, 1.0, filt)
    return det.evaluate_unit(runner, unit, obj)


def test_persistence_hides_sustained_pushes(runner):
    """The trap in numbers: persistence follows a push within a sample or two, the oracle sees all of it."""
    pers = _fit("persistence", runner, "forecast")
    orc = det.oracle_detection(runner, "tiny")
    assert pers["status"] == "ok"
    data = det.split_data(runner, "tiny")
    pushes = [i for i, c in enumerate(data.injection.contacts) if c.kind == "sustained"]
    cov_p = [pers["per_contact"]["coverage"][i] for i in pushes]
    cov_o = [orc["per_contact"]["coverage"][i] for i in pushes]
    assert np.mean(cov_p) < 0.1 < 0.6 < np.mean(cov_o)
    # every push persistence detects, it detects at the onset (the step) or the release, never in the hold
    for i in pushes:
        if pers["per_contact"]["detected"][i]:
            c = data.injection.contacts[i]
            d = pers["per_contact"]["delay_ms"][i] * RATE / 1000.0
            assert d <= 1 or d >= (c.end - c.start) - 1
    assert pers["sustained"]["missed_pct"] >= orc["sustained"]["missed_pct"]


def test_evaluate_unit_runs_on_the_executors_unit_context(runner):
    """Workers get a :class:`benchmark.executors.UnitContext`, not the runner: same numbers, and it pickles."""
    import pickle

    from benchmark.executors import UnitContext
    from benchmark.experiment import Unit
    from learners.registry import make

    ctx = UnitContext(cfg=runner.cfg, dataset=runner.dataset, splits=runner.splits, data_ids={1.0: "tiny"})
    sp = runner.splits[1.0]["tiny"]
    obj = make("persistence").fit(trimmed_windows(sp.train, 16, "forecast", "causal", W_MAX, 2.0))
    unit = Unit("main", "tiny", "forecast", "persistence", 0, 16, 1.0, "causal")
    a, b = det.evaluate_unit(ctx, unit, obj), det.evaluate_unit(runner, unit, obj)
    assert a["status"] == "ok" and a["all"] == b["all"] and a["false_alarms"] == b["false_alarms"]
    pickle.loads(pickle.dumps(ctx))


def test_momentum_observer_on_exact_dynamics_detects_a_step():
    from identification.cura6 import cura6

    robot = cura6()
    dyn = dynamics_from_robot(robot, rotor_inertia=robot.rotor_inertia)
    t = np.arange(240) / RATE
    w = 2 * math.pi * 0.3
    amp = np.array([0.8, 0.4, 0.5, 0.8, 0.8, 0.8])
    q, qd, qdd = amp * np.sin(w * t)[:, None], amp * w * np.cos(w * t)[:, None], -amp * w * w * np.sin(w * t)[:, None]
    tau = robot.rnea(q, qd, qdd) + robot.rotor_inertia * qdd
    k0 = 120
    for j, step in ((1, 5.0), (4, -1.0)):
        ext = np.zeros_like(tau)
        ext[k0:, j] = step
        r = momentum_observer(dyn, t, q, qd, tau + ext, gain_hz=5.0)
        assert np.max(np.abs(r[:k0])) < 0.05 * abs(step) + 0.05  # no contact: the residual stays near zero
        hit = np.flatnonzero(np.abs(r[k0:, j]) > 0.5 * abs(step))
        assert hit.size and hit[0] <= 1  # half the step within one sample
        assert abs(r[k0 + 3, j] - step) < 0.05 * abs(step)  # and all of it within a few


def test_stage_writes_tables_and_figures(runner, tmp_path):
    import json

    from matplotlib.backends.backend_pdf import PdfPages

    from reports import detection_figures
    from reports.build import text_overflow

    recs = []
    for name, task in (("persistence", "forecast"), ("rigid_body_lmi", "inverse_dynamics")):
        d = _fit(name, runner, task)
        assert d["status"] == "ok", d.get("failure")
        recs.append({"group": "main", "split": "tiny", "task": task, "predictor": name, "seed": 0, "window": 16,
                     "noise_scale": 1.0, "status": "ok", "metrics": {"all": {"sum_mae": 1.0}}, "detection": d})
    out = det.detection_stage(runner, recs)
    json.dumps(out, allow_nan=False)
    assert out["label"].startswith("SIMULATED")
    assert {(t["split"], t["task"]) for t in out["tables"]} == {("tiny", "forecast"), ("tiny", "inverse_dynamics")}
    for t in out["tables"]:
        text = (runner.out / t["csv"]).read_text()
        assert "momentum observer" in text and "oracle" in text
        assert "SIMULATED" in (runner.out / t["csv"]).with_suffix(".md").read_text()
    obs = out["splits"]["tiny"]["observer"]
    assert obs["status"] == "ok" and obs["observer"]["gain_hz"] == 5.0
    assert out["detector"]["max_alarm_time_pct"] > 0 and "ur10e" not in out and "contact_recordings" not in out
    figs = list(detection_figures.iter_figures({"detection": out}))
    assert len(figs) == 4  # ROC x 2 tasks, traces x 2 tasks
    for f in figs:
        assert text_overflow(f) == []
    with PdfPages(tmp_path / "d.pdf") as pdf:
        assert detection_figures.pages(pdf, {"detection": out}) == 4


def test_free_mask_excludes_contacts_and_guard():
    from benchmark.detection.contacts import Contact

    rows = Rows(clip=np.repeat([0, 1], 100), sample=np.concatenate([np.arange(16, 116)] * 2), rate_hz=RATE)
    c = Contact(clip=1, start=50, end=60, joint=0, torque_nm=1.0, kind="impulse", phase="resting", level=0.1)
    free = free_mask(rows, [c], guard=5)
    assert free[:100].all() and not free[100 + 34:100 + 49].any() and free[100 + 49] and free[100 + 33]


# --- real contacts: through the dataset protocol, named by the configuration -----------------------------------------
def test_reference_row_source_is_the_configured_dataset(runner, monkeypatch):
    """On a run whose dataset has no recordings, the observer-only row comes from ``detection.reference_dataset``
    (through :meth:`Dataset.contact_recordings` only); an empty name turns it off; the run's own recordings win."""
    from benchmark.datasets.base import ContactRecordings
    from benchmark.stages import detection_data

    calls = []

    class Named:
        name, label = "toy", "MEASURED data (toy)"

        def rate_hz(self, cfg):
            return RATE

        def contact_recordings(self, cfg, rate_hz):
            calls.append(rate_hz)
            return None

    monkeypatch.setattr("benchmark.datasets.get", lambda name: Named() if name == "toy" else pytest.fail(name))
    dc = det.detection_config(runner.cfg)
    on = det._merge(dc, {"ur10e_pushes": {"enabled": True}})
    assert detection_data.reference_contacts(runner.cfg, {**on, "reference_dataset": ""}) is None and not calls
    assert detection_data.reference_contacts(runner.cfg, {**on, "reference_dataset": "toy"}) is None and calls == [RATE]
    assert detection_data.reference_contacts(runner.cfg, {**dc, "reference_dataset": "toy"}) is None  # disabled
    assert len(calls) == 1
    rec = ContactRecordings(clips=[], files=[], labels=None, label="x")
    assert rec.table == "contact_recordings" and rec.reference_row.startswith("momentum observer")


def test_detection_code_names_no_dataset_and_identifies_nothing():
    """The stage and the detector library hold no dataset name nor dataset loading; the library never identifies a
    model; the report reads the detector's settings from the results, never from ``benchmark.detection``."""
    import ast

    import benchmark.config_schema as schema

    root = Path(det.__file__).resolve().parents[2]
    files = [*sorted((root / "benchmark" / "detection").glob("*.py")),
             *sorted((root / "benchmark" / "stages").glob("detection*.py"))]
    for f in files:
        tree = ast.parse(f.read_text())
        strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
        assert not strings & {"ur10e", "twin"}, f.name
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not {m for m in mods if m and ("ur10e" in m or m.startswith("benchmark.datasets.twin"))}, f.name
        if f.parent.name == "detection":
            assert "identification.identify" not in mods, f.name
    rep = (root / "reports" / "detection_figures.py").read_text()
    assert "benchmark.detection" not in {n.module for n in ast.walk(ast.parse(rep)) if isinstance(n, ast.ImportFrom)}
    assert schema.defaults()["detection"]["reference_dataset"] == "ur10e"


def test_report_reads_the_alarm_time_limit_from_the_results(runner):
    """The ROC figure leaves out the points the run's own ``detector.max_alarm_time_pct`` excludes."""
    from reports import detection_figures as F

    roc_ = {"false_alarms_per_h": [0.5, 1.0], "detection_pct": [10.0, 90.0], "delay_median_ms": [1.0, 1.0],
            "alarm_time_pct": [1.0, 50.0]}
    td = {"roc": {"p": roc_}, "rows": [{"detector": "p"}]}

    def plotted(det):
        fig = F.roc_figure("s", "forecast", td, {"matched_rate_per_h": 1.0}, det)
        ys = [max(line.get_ydata()) for line in fig.axes[0].get_lines() if line.get_label() == "p"]
        F.plt.close(fig)
        return ys[0]

    assert plotted({"detector": {"max_alarm_time_pct": 5.0}}) == 10.0
    assert plotted({"detector": {"max_alarm_time_pct": 60.0}}) == 90.0
    out = det.detector_settings()
    from benchmark.detection.detector import MAX_ALARM_TIME_PCT

    assert out == {"max_alarm_time_pct": MAX_ALARM_TIME_PCT}


# --- UR10e push labels (MEASURED) ------------------------------------------------------------------------------------
def test_ur10e_push_episodes_are_found(ur10e_dir):
    from benchmark.datasets.ur10e_contacts import label_ur10e_pushes

    eps = label_ur10e_pushes(ur10e_dir)
    files = {e.file for e in eps}
    assert len(files) == 2
    for f in files:
        mine = [e for e in eps if e.file == f]
        assert 3 <= len(mine) <= 10
        assert all(b.onset_s > a.end_s for a, b in zip(mine, mine[1:]))
    assert all(0.25 <= e.end_s - e.onset_s <= 5.0 and e.peak_nm > 10.0 for e in eps)
    assert np.median([e.onset_jitter_s for e in eps]) < 0.3 and np.median([e.support for e in eps]) > 0.8


def test_ur10e_recordings_come_through_the_protocol(ur10e_dir):
    """The UR10e hands its push recordings over with their labels and how the tables name them."""
    from benchmark import config as config_mod
    from benchmark.datasets.ur10e import UR10eDataset

    cfg = config_mod.load("quick", None, [])
    cfg["ur10e"]["root"] = str(ur10e_dir)
    rec = UR10eDataset().contact_recordings(cfg, 25.0)
    assert rec is not None and rec.table == "ur10e_pushes" and len(rec.clips) == len(rec.files) == 2
    assert rec.labels.episodes and {e.file for e in rec.labels.episodes} <= set(rec.files)
    assert rec.title.startswith("the labelled UR10e push episodes") and rec.label.startswith("MEASURED")
