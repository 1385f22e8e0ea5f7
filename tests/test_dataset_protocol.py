"""Datasets provide data, stages do the work: a plugin that only hands over clips gets the whole identification
stage (every variant, the prior row, the reference rows, the payload), and no plugin method receives the run."""

from __future__ import annotations

import ast
import inspect
import json
from pathlib import Path

import numpy as np
import pytest

from benchmark.clip_identification import VARIANTS
from benchmark.data.schema import Clip, ClipMeta
from benchmark.datasets import REGISTRY
from benchmark.datasets.base import Dataset, IdentificationRuns, PayloadPair
from benchmark.datasets.folder import FolderDataset
from benchmark.stages.context import RunContext
from benchmark.stages.identification import identification_stage
from identification.cura6 import cura6
from identification.excitation import random_feasible_trajectory
from identification.simulate import perturbed_robot, simulate_run

RATE_HZ = 50.0
PAYLOAD_KG = 3.0
REPO = Path(__file__).resolve().parents[1]


def _clip(name: str, truth, traj, seconds: float, seed: int, noise=(0.2, 0.2, 0.15, 0.05, 0.05, 0.05)) -> Clip:
    """A simulated recording of ``truth`` on ``traj``: measured torque with noise, the noise-free torque as a
    reference column group, the acceleration given (``qdd``), so nothing is differentiated."""
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    q, qd, qdd = traj.sample(t)
    tau_true = simulate_run(truth, q, qd, qdd, noise=(0.0,) * 6, seed=seed)
    tau = tau_true + np.asarray(noise) * np.random.default_rng(seed).standard_normal(tau_true.shape)
    return Clip(t=t, q=q, qd=qd, meta=ClipMeta(robot="toy", name=name, source=f"{name}.csv"), tau=tau,
                extra={"qdd": qdd, "tau_true": tau_true})


class ToyDataset(Dataset):
    """A dataset that knows its robot and its recordings, and nothing of what the stages do with them."""

    name = "toy"
    simulated = True

    def robot(self, cfg: dict):
        return cura6()

    def split_names(self, cfg: dict) -> list[str]:
        return []

    def rate_hz(self, cfg: dict) -> float:
        return RATE_HZ

    def identification_runs(self, cfg: dict, splits: dict, excitation=None) -> IdentificationRuns:
        truth = perturbed_robot(cura6(), seed=3)
        ident = random_feasible_trajectory(cura6(), harmonics=3, rng=1)
        check = random_feasible_trajectory(cura6(), harmonics=3, rng=2)
        loaded = truth.with_payload(PAYLOAD_KG)
        return IdentificationRuns(
            title="toy identification (SIMULATED)", train=[_clip("ident", truth, ident, 60.0, 0)],
            validation={"a": [_clip("val_a", truth, check, 20.0, 1)], "b": [_clip("val_b", truth, ident, 20.0, 2)]},
            header="toy dataset: a perturbed CURA6", cutoff_hz=2.0, reference_labels={"tau_true": "noise-free"},
            payload=(PayloadPair("toy pair", _clip("u", truth, ident, 60.0, 3), _clip("l", loaded, ident, 60.0, 4),
                                 PAYLOAD_KG, "true"),))


@pytest.fixture(scope="module")
def stage_result(tmp_path_factory) -> tuple[dict, Path]:
    from benchmark import config

    out = tmp_path_factory.mktemp("toy")
    cfg = config.load("quick")
    ctx = RunContext(cfg=cfg, dataset=ToyDataset(), splits={1.0: {}}, data_ids={1.0: "toy"}, out=out)
    return identification_stage(ctx), out


def test_a_plugin_that_only_provides_data_gets_every_identification_row(stage_result) -> None:
    res, out = stage_result
    rows = res["validation"]
    assert set(rows) == {"prior (URDF)", "noise-free", *(label for label, _, _ in VARIANTS)}
    lmi = res["models"]["LMI + viscous/Coulomb"]
    assert min(lmi["masses_kg"]) > 0 and min(lmi["min_pseudo_inertia_eig"]) >= -1e-9  # physically consistent
    # identified beats the nominal prior on held-out samples, and stays above the noise-free floor
    assert rows["LMI + viscous/Coulomb"]["rel_pct"] < 0.5 * rows["prior (URDF)"]["rel_pct"]
    assert rows["noise-free"]["rel_pct"] < rows["LMI + viscous/Coulomb"]["rel_pct"]
    assert set(lmi["parts"]) == {"a", "b"}  # both validation sets scored one by one as well as pooled
    assert "toy dataset: a perturbed CURA6" in res["text"] and "validation per set" in res["text"]
    saved = json.loads((out / "identification.json").read_text())
    assert saved["title"] == "toy identification (SIMULATED)" and saved["validation"] == res["validation"]


def test_the_payload_pair_is_estimated_near_the_truth(stage_result) -> None:
    est = stage_result[0]["payload"]["toy pair"]
    assert abs(est["mass_kg"] - PAYLOAD_KG) < 0.05 * PAYLOAD_KG, est
    assert abs(est["error_pct"]) == pytest.approx(100 * abs(est["mass_kg"] / PAYLOAD_KG - 1))


@pytest.mark.parametrize("cls", [*REGISTRY.values(), FolderDataset], ids=lambda c: c.__name__)
def test_no_plugin_method_receives_the_run(cls) -> None:
    for name, fn in inspect.getmembers(cls, inspect.isfunction):
        params = set(inspect.signature(fn).parameters)
        assert not params & {"runner", "ctx", "run", "log"}, f"{cls.__name__}.{name}{inspect.signature(fn)}"


def test_plugins_import_no_stage_the_run_or_the_report() -> None:
    """Statically (``ast``, function-level imports included): a plugin never reaches for stage code."""
    for path in sorted((REPO / "benchmark" / "datasets").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for mod in names:
                assert not mod.startswith(("benchmark.stages", "benchmark.experiment", "benchmark.executors",
                                           "reports")), f"{path.name}:{node.lineno} imports {mod}"


@pytest.mark.parametrize("cls", [*REGISTRY.values(), FolderDataset], ids=lambda c: c.__name__)
def test_a_dataset_settings_section_is_typed_with_defaults(cls) -> None:
    """A plugin's ``config_section`` names a typed section of the settings (its own pydantic model, with every key's
    default and description), never an untyped dict."""
    from benchmark import config_schema as settings

    if cls.config_section is None:
        return
    field = settings.Settings.model_fields[cls.config_section]
    assert isinstance(field.annotation, type) and issubclass(field.annotation, settings.Section), field
    section = field.annotation.model_fields
    assert section and all(f.description for f in section.values())
    assert set(settings.defaults()[cls.config_section]) == set(section)
