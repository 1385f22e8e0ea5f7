"""The folder dataset plugin (benchmark.datasets.folder) on the generated 7-joint example (benchmark.example_folder):
the whole benchmark end to end, splits and settings from the manifest, qdd and tau_true columns, manifest errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark import config as config_mod
from benchmark import datasets
from benchmark.data.preprocess import Prepared
from benchmark.data.schema import BadInputError
from benchmark.datasets.folder import FolderDataset, ManifestError
from benchmark.example_folder import generate

#: a tiny run: two predictors per task, one seed, two epochs, no sweeps, no excitation design
TINY = ["seeds=[0]", 'tasks=["forecast","inverse_dynamics"]', 'predictors.forecast=["persistence","rigid_body_lmi"]',
        'predictors.inverse_dynamics=["rigid_body_ols","tcn"]', "training.max_epochs=2", "window_sweep.enabled=false",
        "size_sweep.enabled=false",
        "noise_sweep.enabled=false", "excitation.enabled=false", "paper_preprocessing.enabled=false",
        "executor=serial", 'traces.predictors=["persistence","tcn"]']


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    return generate(tmp_path_factory.mktemp("example") / "panda_example")


def copy_with(src: Path, dst: Path, edit=None) -> Path:
    """A copy of the folder ``src`` with its manifest edited by ``edit(manifest)`` (in place)."""
    shutil.copytree(src, dst)
    if edit is not None:
        m = json.loads((dst / "dataset.json").read_text())
        edit(m)
        (dst / "dataset.json").write_text(json.dumps(m))
    return dst


def cfg_for(folder: Path, *extra: str) -> dict:
    return config_mod.load("quick", None, [f"dataset={json.dumps(str(folder))}", *TINY, *extra])


def test_example_folder_runs_the_whole_benchmark(example, tmp_path, capsys):
    from benchmark.experiment import cli_main

    out = tmp_path / "out"
    argv = ["--profile", "quick", "--dataset", str(example), "--out", str(out)]
    for s in TINY:
        argv += ["--set", s]
    assert cli_main(argv) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["run"]["simulated"] is True and res["dataset"]["simulated"] is True
    assert res["run"]["label"].startswith("SIMULATED data") and "Panda" in res["run"]["label"]
    # every split x task has a table with the 7 joints of the Panda (fingers locked) and no 8th
    for split in ("all_loads", "slow_to_fast"):
        for task in ("forecast", "inverse_dynamics"):
            df = pd.read_csv(out / "tables" / f"table_{split}_{task}.csv")
            assert "MAE J7 [Nm]" in df.columns and "MAE J8 [Nm]" not in df.columns, df.columns
    fc = pd.read_csv(out / "tables" / "table_all_loads_forecast.csv")
    assert {"persistence", "rigid_body_lmi"} <= set(fc.predictor)
    assert any("noise floor" in p for p in fc.predictor)  # tau_true columns + simulated: a noise-floor row
    assert {r["status"] for r in res["records"]} <= {"ok", "not_converged"}
    assert len(res["records"]) == 2 * 2 * 2
    # identification stage: the prior row beside the variants, LMI well below the prior on the validation run
    val = res["identification"]["validation"]
    assert "prior (URDF)" in val and "tau_true (noise-free)" in val
    assert val["LMI + viscous/Coulomb"]["rel_pct"] < 0.5 * val["prior (URDF)"]["rel_pct"]
    assert len(val["LMI + viscous/Coulomb"]["rmse"]) == 7
    assert (out / "identification.json").is_file() and (out / "benchmark.pdf").stat().st_size > 0
    assert "5 Hz" in res["identification"]["text"]  # the manifest's cut-off, not the config's 2 Hz
    assert "twin_summary" in res or "dataset_summary" in res


def test_measured_manifest_says_measured_everywhere(example, tmp_path):
    from benchmark.experiment import Runner

    def edit(m):
        m["simulated"] = False
        m["label"] = "Panda lab recordings"

    folder = copy_with(example, tmp_path / "measured", edit)
    ds = FolderDataset(folder)
    assert ds.simulated is False and ds.label == "MEASURED data (Panda lab recordings)"
    cfg = cfg_for(folder, 'tasks=["forecast"]', 'predictors.forecast=["persistence"]', "identification.enabled=false",
                  "traces.predictors=[]")
    Runner(cfg, tmp_path / "out").run()
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["run"]["simulated"] is False and res["run"]["label"].startswith("MEASURED data")
    assert all(r["simulated"] is False for r in res["records"])
    assert res["noise_floor"] == {}  # tau_true columns are not a noise floor of measured data
    clip = ds.clips()["test_s20_l0p0"]
    assert "tau_true" in clip.extra and ds.noise_free_torque(clip) is None


def test_manifest_settings_splits_and_noise_free_torque(example, logs):
    ds = datasets.get(str(example))
    assert isinstance(ds, FolderDataset) and ds.simulated
    cfg = cfg_for(example)
    assert ds.robot(cfg).n == 7 and dict(ds.robot(cfg).locked_joints) == {"panda_finger_joint1": 0.0,
                                                                         "panda_finger_joint2": 0.0}
    assert ds.rate_hz(cfg) == 50.0 and ds.cutoff_hz(cfg) == 5.0
    assert ds.split_names(cfg) == ["all_loads", "slow_to_fast"] and ds.default_split(cfg) == "all_loads"
    assert ds.split_title("slow_to_fast")[1].startswith("Slow")
    splits, data_id = ds.load(cfg, 1.0)
    a, s = splits["all_loads"], splits["slow_to_fast"]
    assert len(a.train) == 5 and len(a.val) == 1 and len(a.test) == 4 and a.val_mode == "clip"
    assert s.val_mode == "block" and len(s.train) == len(s.val) == 4 and len(s.test) == 2
    assert all(c.meta.speed_pct <= 40 for c in s.train) and all(c.meta.speed_pct == 60 for c in s.test)
    assert not {c.meta.name for c in a.train + a.val} & {c.meta.name for c in a.test}
    for c in s.val:  # block validation: the last 20 % of each training clip
        assert c.meta.extra["parent"] + "#train" in {t.meta.name for t in s.train}
    true = ds.noise_free_torque(a.test[0])
    assert true is not None and true.shape == a.test[0].tau.shape
    assert np.std(a.test[0].tau - true) > 0  # measured = noise-free + noise
    # the data id moves with the files
    _, again = ds.load(cfg, 1.0)
    assert again == data_id


def test_builtin_arm_example_without_example_robot_data(tmp_path):
    folder = generate(tmp_path / "builtin", seed=1, robot_source="builtin")
    ds = FolderDataset(folder)
    assert (folder / "arm7.urdf").is_file() and ds.robot().n == 7 and ds.robot().locked_joints == ()
    splits, _ = ds.load(cfg_for(folder), 1.0)
    assert splits["all_loads"].test[0].tau.shape[1] == 7


def test_cutoff_defaults_to_the_config(example, tmp_path):
    folder = copy_with(example, tmp_path / "nocut", lambda m: m.pop("acceleration"))
    ds = FolderDataset(folder)
    assert ds.cutoff_hz(cfg_for(folder)) == 2.0
    assert ds.cutoff_hz(cfg_for(folder, "preprocess.cutoff_hz=3.5")) == 3.5
    with pytest.raises(config_mod.ConfigError, match="preprocess.cutoff_hz.*Nyquist"):
        cfg_for(folder, "preprocess.cutoff_hz=30")


def test_toml_manifest_reads_like_the_json_one(example, tmp_path):
    folder = copy_with(example, tmp_path / "toml")
    (folder / "dataset.json").unlink()
    (folder / "dataset.toml").write_text("""
format = 1
simulated = true
rate_hz = 50.0
label = "Panda from TOML"

[robot]
urdf = "panda.urdf"
lock_joints = ["panda_finger_joint1", "panda_finger_joint2"]

[acceleration]
cutoff_hz = 4.0

[[clips]]
file = "train_s20_l0p0.csv"
role = "train"
speed_pct = 20
load_kg = 0.0

[[clips]]
file = "train_s60_l0p0.csv"
role = "train"
speed_pct = 60
load_kg = 0.0

[[clips]]
file = "test_s60_l0p0.csv"
role = "test"
speed_pct = 60
load_kg = 0.0

[splits.unloaded]
train = { role = "train", load_kg = [0, 0] }
test = { role = "test", speed_pct = 60 }
validation = "block"
""")
    ds = FolderDataset(folder)
    assert ds.label == "SIMULATED data (Panda from TOML)" and ds.cutoff_hz(cfg_for(folder)) == 4.0
    splits, _ = ds.load(cfg_for(folder), 1.0)
    assert [c.meta.name for c in splits["unloaded"].test] == ["test_s60_l0p0"]
    assert len(splits["unloaded"].train) == 2


def test_qdd_columns_are_used_instead_of_differentiating(example, tmp_path, logs):
    from benchmark.clip_identification import samples_of

    folder = copy_with(example, tmp_path / "qdd")
    for name in ("train_s20_l0p0", "ident_a"):
        p = folder / f"{name}.csv"
        df = pd.read_csv(p)
        for j in range(1, 8):
            df[f"qdd{j}"] = 0.125 * j  # recognisable values, nothing a filter would give
        df.to_csv(p, index=False)
    ds = FolderDataset(folder)
    assert ds.describe()["qdd_given"] == ["train_s20_l0p0", "ident_a"]  # known before loading (results.json)
    splits, _ = ds.load(cfg_for(folder), 1.0)
    assert any("qdd columns given in 2 clip(s)" in s for s in logs)
    given = [c for c in splits["all_loads"].train + splits["all_loads"].val if isinstance(c, Prepared)]
    assert len(given) == 1 and np.allclose(given[0].qdd, 0.125 * np.arange(1, 8))
    assert given[0].tau_true is not None  # the noise floor still finds it
    clips = ds.clips()
    s = samples_of([clips["ident_a"], clips["ident_b"]], "zero_phase", 5.0)
    assert s.acceleration[0].startswith("qdd columns") and s.acceleration[1].startswith("zero_phase")
    assert np.allclose(s.qdd[: len(clips["ident_a"])], 0.125 * np.arange(1, 8))
    assert ds.describe()["qdd_given"] == ["train_s20_l0p0", "ident_a"]


def test_partial_qdd_group_is_refused(example, tmp_path):
    folder = copy_with(example, tmp_path / "qdd6")
    p = folder / "test_s20_l0p0.csv"
    df = pd.read_csv(p)
    for j in range(1, 7):
        df[f"qdd{j}"] = 0.0
    df.to_csv(p, index=False)
    with pytest.raises(BadInputError, match=r"test_s20_l0p0.csv.*qdd1..qdd7 incomplete.*qdd7"):
        FolderDataset(folder).clips()


def _set(path: list, value):
    def edit(m):
        obj = m
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return edit


def _drop(key: str):
    return lambda m: m.pop(key)


MANIFEST_ERRORS = [
    ("unknown key", _set(["splitz"], {}), r"key 'splitz' is unknown; valid keys: format, name"),
    ("simulated missing", _drop("simulated"), r"key 'simulated' is missing"),
    ("simulated not bool", _set(["simulated"], "yes"), r"key 'simulated' = 'yes': expected true or false"),
    ("rate", _set(["rate_hz"], -50), r"key 'rate_hz' = -50: expected a finite number > 0"),
    ("urdf missing", _set(["robot", "urdf"], "nope.urdf"), r"key 'robot.urdf' = 'nope.urdf': no such file"),
    ("robot key", _set(["robot", "gains"], 1.0), r"key 'robot.gains' is unknown; valid keys of robot"),
    ("role", _set(["clips", 0, "role"], "training"), r"key 'clips\[0\].role' = 'training': expected one of train"),
    ("clip file", _set(["clips", 1, "file"], "missing.csv"), r"key 'clips\[1\].file' = 'missing.csv': no such file"),
    ("duplicate", _set(["clips", 1, "name"], "train_s20_l0p0"), r"key 'clips\[1\].name' .* duplicated"),
    ("unknown clip", _set(["splits", "slow_to_fast", "test"], ["test_s99"]),
     r"key 'splits.slow_to_fast.test' names unknown clip\(s\) \['test_s99'\]"),
    ("selects none", _set(["splits", "all_loads", "test"], {"speed_pct": [90, 100]}),
     r"key 'splits.all_loads.test' selects no clip \(role test, speed 90-100 %\)"),
    ("leak", _set(["splits", "slow_to_fast", "test"], ["train_s20_l0p0"]),
     r"key 'splits.slow_to_fast' has clip\(s\) \['train_s20_l0p0'\] in both train and test"),
    ("range", _set(["splits", "all_loads", "train"], {"load_kg": [2, 1]}),
     r"key 'splits.all_loads.train.load_kg' = \[2, 1\]: expected a number or an inclusive range"),
    ("cutoff", _set(["acceleration", "cutoff_hz"], 25.0), r"key 'acceleration.cutoff_hz' = 25 Hz: must be below"),
    ("order", _set(["acceleration", "order"], 4), r"key 'acceleration.order' = 4: only 2 is supported"),
    ("val mode", _set(["validation", "by"], "random"), r"key 'validation.by' = 'random': expected one of clip"),
    ("label", _set(["label"], "MEASURED data (lab)"), r"key 'label' .* contradicts 'simulated' = true"),
    ("clips empty", _set(["clips"], []), r"key 'clips' is missing or empty"),
    ("format", _set(["format"], 2), r"key 'format' = 2: this version reads format 1"),
]


@pytest.mark.parametrize("edit,match", [pytest.param(e, m, id=i) for i, e, m in MANIFEST_ERRORS])
def test_manifest_errors_name_the_file_and_key(example, tmp_path, edit, match):
    folder = copy_with(example, tmp_path / "bad", edit)
    with pytest.raises(ManifestError, match=match) as info:
        FolderDataset(folder)
    assert str(folder / "dataset.json") in str(info.value)


def test_manifest_file_problems(example, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ManifestError, match="no manifest; expected dataset.json or dataset.toml"):
        FolderDataset(empty)
    folder = copy_with(example, tmp_path / "broken")
    (folder / "dataset.json").write_text('{"simulated": true,\n "rate_hz": }')
    with pytest.raises(ManifestError, match=r"dataset.json: not valid JSON \(line 2"):
        FolderDataset(folder)
    (folder / "dataset.toml").write_text("simulated = true\n")
    with pytest.raises(ManifestError, match="keep one manifest"):
        FolderDataset(folder)


def test_robot_errors_name_the_manifest_key(example, tmp_path):
    folder = copy_with(example, tmp_path / "gains", _set(["robot", "drive_gains"], [1.0, 2.0]))
    with pytest.raises(ManifestError, match=r"key 'robot.drive_gains' has 2 values.*7 joints"):
        FolderDataset(folder).robot()
    folder = copy_with(example, tmp_path / "lock", _set(["robot", "lock_joints"], ["panda_joint9"]))
    with pytest.raises(ManifestError, match=r"key 'robot'.*panda_joint9"):
        FolderDataset(folder).robot()


def test_data_errors_name_the_file(example, tmp_path):
    folder = copy_with(example, tmp_path / "rate", _set(["rate_hz"], 100.0))
    with pytest.raises(BadInputError, match=r"train_s20_l0p0.csv: median time step 0.02 s .*'rate_hz' = 100 Hz"):
        FolderDataset(folder).clips()
    folder = copy_with(example, tmp_path / "short")
    p = folder / "test_s20_l0p0.csv"
    p.write_text("\n".join(p.read_text().splitlines()[:11]) + "\n")
    with pytest.raises(BadInputError, match=r"test_s20_l0p0.csv: clip 'test_s20_l0p0' of split 'all_loads' has 10 "
                                            "samples"):
        FolderDataset(folder).load(cfg_for(folder), 1.0)


def test_bad_folder_through_the_run_command_is_a_config_error(example, tmp_path, capsys):
    from benchmark.experiment import cli_main

    folder = copy_with(example, tmp_path / "bad", _set(["clips", 0, "role"], "training"))
    assert cli_main(["--profile", "quick", "--dataset", str(folder), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "config error" in err and "clips[0].role" in err and "Traceback" not in err
