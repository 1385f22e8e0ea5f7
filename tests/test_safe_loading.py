"""Nothing loaded runs code: predictor files (learners.io save/load) and the cached C kernel (identification._fast).

* Every registry predictor, fitted on tiny windows, round-trips through a file that ``torch.load(weights_only=True)``
  reads (metadata JSON + tensors only): predictions are bit-for-bit equal after loading.
* Crafted files are refused with a ``ValueError``: a pickle whose object would run code on loading, a file naming a
  class outside the registry, unknown tags or parameters, the old pickle format.
* The compiled kernel is loaded from the cache only when the hashes recorded in its name (build inputs, file bytes)
  match; a tampered cache file is rebuilt.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import torch

from benchmark.data.preprocess import Prepared
from benchmark.data.windows import make_windows
from identification import _fast
from identification.cura6 import cura6
from identification.regressor import chain_of
from identification.robot import Payload, RobotModel
from identification.urdf import from_urdf
from learners import io as predictor_io
from learners.base import load
from learners.registry import REGISTRY, TASKS_OF, make, option_names
from tests.conftest import require

torch.set_num_threads(1)
W = 6
#: small, quick networks that still learn something in a few epochs (a failed training is no result to save)
TINY = {"max_epochs": 5, "batch_size": 32, "lr": 3e-3, "progress": False, "n_threads": 1, "channels": 8,
        "conv_channels": 8, "hidden": 8, "dense": 8}


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return cura6(payload=Payload(1.2, com=(0.01, -0.02, 0.06)))


def prepared(robot: RobotModel, n_samples: int = 160, seed: int = 0) -> Prepared:
    """A multi-sine clip of ``robot`` with its RNEA torque plus noise [Nm], ready for windows."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) / 24.0
    n = robot.n
    amp, w, ph = rng.uniform(0.3, 1.0, (3, n)), rng.uniform(0.5, 2.0, (3, n)), rng.uniform(0, 6, (3, n))
    arg = w[:, None] * t[None, :, None] + ph[:, None]
    q = (amp[:, None] * np.sin(arg)).sum(0)
    qd = (amp[:, None] * w[:, None] * np.cos(arg)).sum(0)
    qdd = -(amp[:, None] * w[:, None] ** 2 * np.sin(arg)).sum(0)
    tau = robot.rnea(q, qd, qdd) + 0.05 * rng.normal(size=q.shape)
    return Prepared(t=t, q=q, qd=qd, qdd=qdd, tau=tau, filter="causal", cutoff_hz=2.0, name="sines")


def tiny(name: str, robot: RobotModel):
    """Registry predictor ``name`` with the small/fast overrides its class accepts (and ``robot`` if it has one)."""
    valid = set(option_names(name))
    kw = {k: v for k, v in TINY.items() if k in valid}
    if REGISTRY[name][0].needs_robot:
        kw["robot"] = robot
    return make(name, **kw)


def cases() -> list[tuple[str, str]]:
    """Every registry name with its first task, plus inverse dynamics for a few that have it."""
    out = [(name, TASKS_OF[name][0]) for name in REGISTRY]
    out += [(name, "inverse_dynamics") for name in ("rigid_body_ols", "arx", "lstm", "hybrid")
            if name in REGISTRY and "inverse_dynamics" in TASKS_OF[name]]
    return out


def rewrite(src: Path, dst: Path, edit) -> Path:
    """Copy a saved predictor file with its metadata changed by ``edit(meta)``."""
    blob = torch.load(src, weights_only=True)
    meta = json.loads(blob["meta"])
    edit(meta)
    torch.save({"meta": json.dumps(meta), "tensors": blob["tensors"]}, dst)
    return dst


@pytest.fixture(scope="module")
def saved(robot, tmp_path_factory) -> Path:
    """A fitted, saved classical predictor (its file holds a robot and an identified model)."""
    path = tmp_path_factory.mktemp("saved") / "ols.pt"
    make("rigid_body_ols", robot=robot).fit(make_windows(prepared(robot), W)).save(path)
    return path


# --- round trips -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,task", cases())
def test_every_registry_predictor_round_trips(robot, tmp_path, name: str, task: str) -> None:
    ws = make_windows(prepared(robot), W, task=task)
    p = tiny(name, robot).fit(ws, ws)  # validated on its training windows: a few epochs always improve on them
    path = tmp_path / f"{name}.pt"
    p.save(path)
    blob = torch.load(path, weights_only=True)  # the file holds only JSON text and tensors
    assert set(blob) == {"meta", "tensors"} and isinstance(blob["meta"], str)
    assert all(isinstance(t, torch.Tensor) for t in blob["tensors"].values())
    assert json.loads(blob["meta"])["name"] == name
    q = load(path)
    assert type(q) is type(p) and q.name == name
    assert np.array_equal(q.predict(ws), p.predict(ws))
    pp, qp = p.get_params(), q.get_params()
    assert pp.keys() == qp.keys()
    for k in pp:
        if isinstance(pp[k], RobotModel):
            assert qp[k].to_urdf() == pp[k].to_urdf()
        else:
            assert qp[k] == pp[k], k
    if hasattr(p, "history_"):
        assert q.history_ == p.history_
    if hasattr(p, "model_"):  # the identified model: robot, arrays, and the robot shared with robot_
        assert q.model_.robot is q.robot_
        assert np.array_equal(q.model_.theta_base, p.model_.theta_base)
        assert q.model_.base.names == p.model_.base.names


def unaligned_robot(rng: np.random.Generator) -> RobotModel:
    """A 3-joint arm with an unaligned, an RX and an RY joint and random placements and inertias."""
    model = pin.Model()
    model.name = "odd_arm"
    joints = [pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8])), pin.JointModelRX(), pin.JointModelRY()]
    parent = 0
    for i, jm in enumerate(joints):
        placement = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3))
        parent = model.addJoint(parent, jm, placement, f"j{i}")
        a = rng.normal(size=(3, 3))
        model.inertias[parent] = pin.Inertia(rng.uniform(0.5, 3), rng.uniform(-0.1, 0.1, 3), a @ a.T + np.eye(3))
    n = model.nv
    return RobotModel(name="odd", model=model, q_min=-np.ones(n), q_max=np.ones(n), qd_max=np.full(n, 2.0),
                      qdd_max=np.full(n, 5.0), tau_max=np.full(n, 50.0), drive_gain=np.full(n, 3.0),
                      rotor_inertia=np.full(n, 0.1))


def test_robot_rebuilt_exactly(robot, tmp_path) -> None:
    rng = np.random.default_rng(0)
    (tmp_path / "arm.urdf").write_text(cura6().to_urdf())
    for r in (robot, from_urdf(tmp_path / "arm.urdf", name="from_urdf"), unaligned_robot(rng)):
        enc = predictor_io._Encoder()
        text = json.dumps(enc.encode(r, "robot"), allow_nan=False)
        back = predictor_io._Decoder(enc.tensors).decode(json.loads(text))
        assert back.to_urdf() == r.to_urdf() and back.name == r.name and back.payload == r.payload
        assert np.array_equal(back.params(), r.params())
        for a, b in zip(vars(chain_of(back)).values(), vars(chain_of(r)).values()):
            assert np.array_equal(a, b)
        for f in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max", "drive_gain", "rotor_inertia"):
            assert np.array_equal(getattr(back, f), getattr(r, f))
        assert (back.mdh is None) == (r.mdh is None)
        q, qd, qdd = (rng.uniform(-1, 1, (5, r.n)) for _ in range(3))
        assert np.array_equal(back.rnea(q, qd, qdd), r.rnea(q, qd, qdd))


# --- crafted files -----------------------------------------------------------------------------------------------
class Exploit:
    """Unpickling this would create ``marker`` (stands for any code a crafted file could run)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (str(self.marker),))


def test_pickle_that_would_run_code_is_refused(tmp_path) -> None:
    marker = tmp_path / "code_ran"
    for i, obj in enumerate([Exploit(marker), {"meta": Exploit(marker), "tensors": {}},
                             {"format": predictor_io.FORMAT, "version": 1, "class": "learners.tcn.CNNTCNPredictor",
                              "params": {}, "name": None, "state": {"module_": Exploit(marker)}}]):
        path = tmp_path / f"evil{i}.pt"
        torch.save(obj, path)
        with pytest.raises(ValueError, match="refused: not a torquebench predictor file that loads without running"):
            load(path)
        assert not marker.exists()


def test_class_outside_the_registry_is_refused(saved, tmp_path) -> None:
    def elsewhere(meta):
        meta.update({"class": "os.system", "name": None})

    with pytest.raises(ValueError, match="class 'os.system' is not a registered predictor class"):
        load(rewrite(saved, tmp_path / "a.pt", elsewhere))
    with pytest.raises(ValueError, match="does not match registry name 'rigid_body_ols'"):
        load(rewrite(saved, tmp_path / "b.pt", lambda m: m.update({"class": "subprocess.Popen"})))
    with pytest.raises(ValueError, match="predictor name 'os' is not in the registry"):
        load(rewrite(saved, tmp_path / "c.pt", lambda m: m.update({"name": "os"})))
    # without a registry name, a registry class is found in the allow-list
    q = load(rewrite(saved, tmp_path / "d.pt", lambda m: m.update({"name": None})))
    assert type(q).__name__ == "ClassicalPredictor" and q.name is None


def test_malformed_content_is_refused(saved, tmp_path) -> None:
    def bad_tag(meta):
        meta["state"]["model_"] = {"__tb__": "pickle", "value": "..."}

    with pytest.raises(ValueError, match="unknown tag 'pickle'"):
        load(rewrite(saved, tmp_path / "tag.pt", bad_tag))
    with pytest.raises(ValueError, match="has no parameter"):
        load(rewrite(saved, tmp_path / "param.pt", lambda m: m["params"].update({"command": "rm -rf /"})))
    with pytest.raises(ValueError, match="missing tensor"):
        load(rewrite(saved, tmp_path / "tensor.pt", lambda m: m["state"]["model_"]["fields"].update(
            {"theta_base": {"__tb__": "ndarray", "key": "nope"}})))
    with pytest.raises(ValueError, match="type 'subprocess.Popen' is not one a predictor file may hold"):
        load(rewrite(saved, tmp_path / "type.pt", lambda m: m["state"]["model_"].update({"type": "subprocess.Popen"})))
    with pytest.raises(ValueError, match=r"IdentifiedModel has no field\(s\) \['hook'\]"):
        load(rewrite(saved, tmp_path / "field.pt", lambda m: m["state"]["model_"]["fields"].update({"hook": 1})))
    with pytest.raises(ValueError, match="format version 1"):
        torch.save({"format": predictor_io.FORMAT, "version": 1, "state": {}}, tmp_path / "v1.pt")
        load(tmp_path / "v1.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match="refused"):
        load(tmp_path / "junk.pt")


def test_saving_an_unsupported_object_is_refused(robot, tmp_path) -> None:
    p = make("rigid_body_ols", robot=robot).fit(make_windows(prepared(robot), W))
    p.identify_kwargs = {"prior": object()}
    with pytest.raises(ValueError, match=r"cannot save params.identify_kwargs.prior: a builtins.object"):
        p.save(tmp_path / "x.pt")


# --- the cached C kernel -----------------------------------------------------------------------------------------
@pytest.fixture
def kernel_cache(monkeypatch, tmp_path):
    """The kernel cache in ``tmp_path`` and a counter of compilations."""
    require(_fast._compiler() is not None, "no C compiler (cc, gcc or $CC): the compiled kernel is not built here")
    monkeypatch.setenv("TORQUEBENCH_CACHE", str(tmp_path))
    monkeypatch.delenv("TORQUEBENCH_NO_C", raising=False)
    compiled: list[Path] = []
    real = _fast._compile

    def counting(*args, **kwargs):
        compiled.append(real(*args, **kwargs))
        return compiled[-1]

    monkeypatch.setattr(_fast, "_compile", counting)
    return tmp_path, compiled


def build_quietly():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return _fast._build()


def only_library(folder: Path) -> Path:
    files = [p for p in folder.iterdir() if p.name.startswith("tb_regressor_")]
    assert len(files) == 1, files
    return files[0]


def test_cached_kernel_used_only_when_its_hashes_match(kernel_cache) -> None:
    folder, compiled = kernel_cache
    assert build_quietly().tb_torque_regressor is not None
    assert len(compiled) == 1
    lib = only_library(folder)
    prefix, build, content = lib.stem.split("_")[0:2], lib.stem.split("_")[2], lib.stem.split("_")[3]
    assert prefix == ["tb", "regressor"] and len(build) == 32 and content == _fast._file_sha256(lib)
    build_quietly()  # untouched: loaded from the cache
    assert len(compiled) == 1

    with open(lib, "ab") as f:  # tamper with the cached file: its bytes no longer match the recorded hash
        f.write(b"\0tampered")
    build_quietly()
    assert len(compiled) == 2
    lib2 = only_library(folder)
    assert _fast._file_sha256(lib2) == lib2.stem.split("_")[3]

    forged = lib2.with_name(f"tb_regressor_{build}_{'0' * 64}{lib2.suffix}")  # tamper with the recorded hash
    lib2.rename(forged)
    build_quietly()
    assert len(compiled) == 3 and not forged.exists()
    lib3 = only_library(folder)

    other = lib3.with_name(f"tb_regressor_{'f' * 32}_{lib3.stem.split('_')[3]}{lib3.suffix}")  # another build
    lib3.rename(other)
    build_quietly()
    assert len(compiled) == 4  # a library recorded for other build inputs is never used for these
    assert sorted(p.name for p in folder.iterdir()) == sorted([other.name, lib3.name])


def test_build_hash_covers_source_compiler_and_flags(monkeypatch) -> None:
    ident = ["source", "/usr/bin/cc\ncc 1.0", "x86_64", "linux", "cpu"]
    h = _fast._build_hash(ident, ("-O3",))
    assert len(h) == 32
    assert _fast._build_hash(["source2", *ident[1:]], ("-O3",)) != h
    assert _fast._build_hash([ident[0], "/opt/cc\ncc 1.0", *ident[2:]], ("-O3",)) != h
    assert _fast._build_hash([ident[0], "/usr/bin/cc\ncc 1.1", *ident[2:]], ("-O3",)) != h
    assert _fast._build_hash(ident, ("-O2",)) != h
    if _fast._compiler() is not None:
        cid = _fast._compiler_id(_fast._compiler())
        assert cid.startswith(os.path.realpath(_fast._compiler()))
