"""Resampling to a lower rate (benchmark.data.preprocess.resample): anti-alias filter, then the new grid. A sine in
the band keeps its amplitude, a tone above the new Nyquist frequency is not aliased into the band; the dataset
folder's ``resample_hz`` and ``identify --resample-hz`` use it and say so."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmark.data.preprocess import resample, resample_clip
from benchmark.data.schema import Clip, ClipMeta

FS, NEW = 200.0, 24.0  # Hz: a 200 Hz arm run at the paper's 24 Hz


def amplitude(t: np.ndarray, x: np.ndarray, f: float) -> float:
    """Least-squares amplitude of the f [Hz] component of x(t)."""
    a = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c = np.linalg.lstsq(a, x, rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


def settled(t: np.ndarray) -> np.ndarray:
    return t > t[0] + 2.0  # after the causal filter's start-up


@pytest.mark.parametrize("f", [0.5, 2.0, 4.0])
def test_a_sine_in_the_band_keeps_its_amplitude(f):
    t = np.arange(0, 20, 1 / FS)
    tn, y = resample(t, 1.5 * np.sin(2 * np.pi * f * t), NEW)
    assert np.allclose(np.diff(tn), 1 / NEW) and tn[0] == t[0]
    m = settled(tn)
    assert amplitude(tn[m], y[m], f) == pytest.approx(1.5, rel=2e-3)


@pytest.mark.parametrize("f", [14.5, 20.0, 30.0])
def test_a_tone_above_the_new_nyquist_is_not_aliased_into_the_band(f):
    """20 Hz sampled at 24 Hz would look like 4 Hz (14.5 Hz like 9.5 Hz); the filter removes it first."""
    t = np.arange(0, 20, 1 / FS)
    x = np.sin(2 * np.pi * f * t)
    alias = abs(f - NEW * round(f / NEW))
    tn, y = resample(t, x, NEW)
    m = settled(tn)
    naive = np.interp(tn, t, x)  # sampling without the filter: the alias at full strength (the test can fail)
    assert amplitude(tn[m], naive[m], alias) > 0.9
    assert amplitude(tn[m], y[m], alias) < 2e-3
    assert np.sqrt(np.mean(y[m] ** 2)) < 2e-3


def test_causal_and_irregular_time_stamps():
    """No output sample takes anything from later input (a step shows only after it happens); jittered stamps."""
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.8, 1.2, 4000)) / FS
    x = np.where(t > 10.0, 1.0, 0.0)
    tn, y = resample(t, x, NEW)
    assert np.all(y[tn < 10.0 - 2 / FS] == 0.0)  # up to one input step of interpolation onto the grid
    assert np.allclose(y[tn > 12.0], 1.0, atol=2e-3)


def test_every_signal_of_a_clip_is_resampled_alike():
    t = np.arange(0, 10, 1 / FS)
    q = np.column_stack([np.sin(t), np.cos(t)])
    clip = Clip(t=t, q=q, qd=np.gradient(q, t, axis=0), tau=3 * q, meta=ClipMeta(robot="r", name="c"),
                extra={"tau_true": 3 * q, "qdd": -q, "label": "kept"})
    out = resample_clip(clip, NEW)
    assert len(out) == int(10 * NEW) and out.q.shape == (len(out), 2)
    assert np.allclose(out.tau, 3 * out.q) and np.allclose(out.extra["tau_true"], out.tau)
    assert np.allclose(out.extra["qdd"], -out.q) and out.extra["label"] == "kept"
    assert out.meta.extra["resampled_from_hz"] == pytest.approx(FS)
    with pytest.raises(ValueError, match="must be > 0 and below the signal's rate 200 Hz"):
        resample_clip(clip, 250.0)


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    from benchmark.example_folder import generate

    return generate(tmp_path_factory.mktemp("resample") / "panda")


def test_folder_resample_hz_sets_the_run_rate_and_says_so(example, tmp_path, logs):
    from benchmark import config as config_mod
    from benchmark.datasets.folder import FolderDataset, ManifestError

    folder = tmp_path / "panda"
    shutil.copytree(example, folder)
    m = json.loads((folder / "dataset.json").read_text())
    m["resample_hz"] = 20.0
    (folder / "dataset.json").write_text(json.dumps(m))
    ds = FolderDataset(folder)
    cfg = config_mod.load("quick", None, [f"dataset={json.dumps(str(folder))}"])
    assert ds.rate_hz(cfg) == 20.0 and ds.describe()["recorded_rate_hz"] == 50.0
    splits, _ = ds.load(cfg, 1.0)
    clip = splits["all_loads"].test[0]
    assert np.median(np.diff(clip.t)) == pytest.approx(1 / 20.0)
    assert any("resampled from 50 Hz to 20 Hz" in s for s in logs)

    assert "recorded at 50 Hz, resampled to 20 Hz" in ds.summary(cfg)
    m["resample_hz"] = 50.0
    (folder / "dataset.json").write_text(json.dumps(m))
    with pytest.raises(ManifestError, match=r"key 'resample_hz' = 50 Hz: must be below 'rate_hz' = 50 Hz"):
        FolderDataset(folder)
    m["resample_hz"] = 8.0  # the manifest's 5 Hz acceleration cut-off is past the new Nyquist frequency
    (folder / "dataset.json").write_text(json.dumps(m))
    with pytest.raises(ManifestError, match=r"'acceleration.cutoff_hz' = 5 Hz: must be below .*resample_hz / 2 = 4"):
        FolderDataset(folder)


def test_identify_resample_hz(example, capsys):
    from benchmark.identify_cli import cli_main

    argv = ["--urdf", str(example / "panda.urdf"), "--lock", "panda_finger_joint1", "--lock", "panda_finger_joint2",
            "--train", str(example / "ident_a.csv"), "--validate", str(example / "validation.parquet"),
            "--method", "ols", "--cutoff-hz", "4"]
    assert cli_main(argv + ["--resample-hz", "25"]) == 0
    out = capsys.readouterr().out
    assert "ident_a.csv: resampled from 50 Hz to 25 Hz" in out and "validation.parquet: resampled" in out
    assert "identification: 500 samples" in out  # 20 s at 25 Hz
    assert cli_main(argv + ["--resample-hz", "60"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "ident_a.csv: --resample-hz" in err and "below the signal's rate 50 Hz" in err
