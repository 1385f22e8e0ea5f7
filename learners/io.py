"""The safe file format of fitted predictors: :func:`save` and :func:`load` (:meth:`learners.base.Predictor.save`).

File format (version 3; version 2 files, whose networks kept their training settings as flat parameters, load with
those folded into one ``Training``). One ``torch.save`` file holding exactly ``{"meta": str, "tensors": {str:
Tensor}}``: it loads with ``torch.load(weights_only=True)``, which rebuilds dicts, strings and tensors only and
refuses every other object. ``tensors`` holds every array (numpy arrays stored as tensors of their dtype, network
weights as they are). ``meta`` is strict JSON text: ``format``, ``version``, ``class`` (qualified class name),
``name`` (registry name or null), ``params`` (the hyperparameters) and ``state`` (what the predictor's
``_get_state`` returns). Inside ``params``/``state``, JSON values stand for themselves and tagged objects
``{"__tb__": tag, ...}`` for the rest: ``ndarray`` / ``tensor`` (``key`` into ``tensors``), ``tuple``, ``dict``
(non-string keys), ``float`` (``nan``/``inf``), ``dataclass`` (one of the project's dataclasses in the fixed list
``_DATACLASSES`` -- ``Training``, ``RobotModel``, ``Payload``, ``FrictionModel``, ``JointFriction``,
``IdentifiedModel``, ``Layout``, ``BaseParameters`` -- field by field, rebuilt by its own constructor; a robot
referenced twice, e.g. as the ``robot`` hyperparameter and inside the identified model, is stored once and then
referenced by ``ref``) and ``pinocchio.Model`` (joint types, axes, placements, body inertias, frames, gravity and
per-joint vectors; rebuilt bit for bit through Pinocchio's API, no deserialiser runs). Saving any other type raises
``ValueError``. :func:`load` instantiates only a class of the predictor registry
(:data:`learners.registry.REGISTRY`): by the registry ``name`` (the recorded class must match it) or, for a
predictor built without a name, by the qualified class name in the allow-list of registry classes; nothing is ever
imported from a string in the file. Anything else -- a pickle with other objects, a class, name or dataclass outside
these lists, unknown tags, fields or parameters -- is refused with a ``ValueError`` saying why.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import numpy as np

FORMAT = "torquebench-predictor"
FORMAT_VERSION = 3
#: older versions still read (see the module docstring)
READABLE_VERSIONS = (2, 3)


def save(pred: Any, path: str | os.PathLike) -> None:
    """Write a fitted predictor's hyperparameters + learned state to ``path`` (module docstring). ``ValueError`` if
    its class is not in the registry or its state holds a type the format does not store."""
    import torch

    cls_name = _qualified(type(pred))
    if cls_name not in _allowed_classes():
        raise ValueError(f"cannot save a {cls_name}: only classes of learners.registry can be loaded back")
    enc = _Encoder()
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "class": cls_name, "name": pred.name,
            "params": enc.encode(pred.get_params(), "params"), "state": enc.encode(pred._get_state(), "state")}
    torch.save({"meta": json.dumps(meta, allow_nan=False), "tensors": enc.tensors}, os.fspath(path))


def load(path: str | os.PathLike) -> Any:
    """Restore any predictor written by :func:`save`; runs no code from the file (module docstring).

    Raises ``ValueError`` saying why a file is refused (not loadable with ``weights_only=True``, not this format or
    version, a class outside the registry, malformed content); ``OSError`` when it cannot be read.
    """
    import torch

    where = os.fspath(path)
    try:
        blob = torch.load(where, map_location="cpu", weights_only=True)
    except OSError:
        raise
    except Exception as exc:  # UnpicklingError (a forbidden object), RuntimeError (not a torch file), ...
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        raise ValueError(f"{where}: refused: not a torquebench predictor file that loads without running code "
                         f"({type(exc).__name__}: {first})") from exc
    ok = (isinstance(blob, dict) and set(blob) == {"meta", "tensors"} and isinstance(blob["meta"], str)
          and isinstance(blob["tensors"], dict)
          and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in blob["tensors"].items()))
    if not ok:
        if isinstance(blob, dict) and blob.get("format") == FORMAT:
            raise ValueError(f"{where}: format version {blob.get('version')} (a pickle) is no longer read; "
                             f"expected version {FORMAT_VERSION}: fit and save the predictor again")
        raise ValueError(f"{where} is not a saved torquebench predictor (expected {{'meta': JSON text, "
                         "'tensors': {name: tensor}}})")
    try:
        meta = json.loads(blob["meta"])
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: metadata is not JSON ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{where} is not a saved torquebench predictor")
    if meta.get("version") not in READABLE_VERSIONS:
        raise ValueError(f"{where}: format version {meta.get('version')!r}, expected one of {READABLE_VERSIONS}")
    try:
        cls = _predictor_class(meta.get("class"), meta.get("name"))
        dec = _Decoder(blob["tensors"])
        params = dec.decode(meta.get("params"))
        state = dec.decode(meta.get("state"))
        if not isinstance(params, dict) or not isinstance(state, dict):
            raise ValueError("params and state must be objects")
        if meta["version"] == 2 and cls.is_network:  # flat training settings -> one Training
            from learners.training import split_options

            params, training = split_options(params)
            params["training"] = training
        bad = sorted(set(params) - set(cls._param_names()))
        if bad:
            raise ValueError(f"{cls.__name__} has no parameter(s) {bad}")
        obj = cls(**params)
        obj.name = meta.get("name")
        obj._set_state(state)
    except ValueError as exc:
        raise ValueError(f"{where}: refused: {exc}") from exc
    except Exception as exc:  # a malformed state: missing keys, wrong types or shapes
        raise ValueError(f"{where}: malformed predictor file ({type(exc).__name__}: {exc})") from exc
    return obj


# --- safe file format -----------------------------------------------------------------------------------------------
_TAG = "__tb__"
_NUMPY_KINDS = "biufc"  # bool, int, uint, float, complex: the dtypes a tensor holds
#: the project's dataclasses a file may hold, stored field by field and rebuilt by their constructors
_DATACLASSES = ("learners.training.Training", "identification.robot.RobotModel", "identification.robot.Payload",
                "identification.friction.FrictionModel", "identification.friction.JointFriction",
                "identification.identify.IdentifiedModel", "identification.identify.Layout",
                "identification.base.BaseParameters")
#: Pinocchio model vectors (per joint) stored with a model, restored in this order (aliases before their parts)
_MODEL_VECTORS = ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit", "armature", "damping",
                  "friction", "rotorInertia", "rotorGearRatio", "lowerEffortLimit", "upperEffortLimit",
                  "lowerVelocityLimit", "upperVelocityLimit", "lowerDryFrictionLimit", "upperDryFrictionLimit",
                  "positionLimitMargin")
_JOINT_TYPES = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def _qualified(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


#: the predictor registry (:data:`learners.registry.REGISTRY`), handed over by that module when it is imported
#: (:func:`use_registry`): this lower module never imports it (data flows one way; tests/test_imports.py)
_REGISTRY: list[dict[str, Any]] = []


def use_registry(registry: dict[str, Any]) -> None:
    """Make ``registry`` (name -> entry whose first item is the class; the dict itself, so that later entries
    count) the allow-list of the file format."""
    _REGISTRY[:] = [registry]


def _registry() -> dict[str, Any]:
    if not _REGISTRY:
        raise ValueError("the predictor registry is not loaded: import learners.registry before saving or loading")
    return _REGISTRY[0]


def _allowed_classes() -> dict[str, type]:
    """Qualified name -> class of every class in :data:`learners.registry.REGISTRY` (the allow-list)."""
    return {_qualified(entry[0]): entry[0] for entry in _registry().values()}


def _predictor_class(class_name: Any, name: Any) -> type:
    """The class a file names, looked up in the registry (by registry name, else in the allow-list); never imported."""
    REGISTRY = _registry()  # noqa: N806 (the registry's own name)
    allowed = _allowed_classes()
    if name is not None:
        if not isinstance(name, str) or name not in REGISTRY:
            raise ValueError(f"predictor name {name!r} is not in the registry; valid names: {', '.join(REGISTRY)}")
        cls = REGISTRY[name][0]
        if class_name != _qualified(cls):
            raise ValueError(f"class {class_name!r} does not match registry name {name!r} ({_qualified(cls)})")
        return cls
    if not isinstance(class_name, str) or class_name not in allowed:
        raise ValueError(f"class {class_name!r} is not a registered predictor class; allowed: "
                         f"{', '.join(sorted(allowed))}")
    return allowed[class_name]


def _dataclass(qualified: str) -> type:
    """The project dataclass of an allow-listed qualified name (imported from the fixed list, never from a file)."""
    import importlib

    if qualified not in _DATACLASSES:
        raise ValueError(f"type {qualified!r} is not one a predictor file may hold; allowed: {', '.join(_DATACLASSES)}")
    mod, _, name = qualified.rpartition(".")
    return getattr(importlib.import_module(mod), name)


def _pin_model_state(m: Any) -> dict[str, Any]:
    """A Pinocchio model (serial, revolute joints) as plain values: joints (type, axis, placement [m], body inertia
    [kg, m, kg m^2]), frames (name, parents, placement, type, inertia), gravity [m/s^2, rad/s^2] and per-joint
    vectors (limits, armature, ...). Rebuilt bit for bit by :func:`_pin_model_from_state`."""
    from identification.kinematics import joint_axis

    joints = []
    for j in range(1, m.njoints):
        short = m.joints[j].shortname()
        if short not in _JOINT_TYPES:
            raise ValueError(f"cannot save model {m.name!r}: joint {m.names[j]!r} is {short}, not revolute")
        pl, ine = m.jointPlacements[j], m.inertias[j]
        joints.append({"name": m.names[j], "parent": int(m.parents[j]), "type": short, "axis": joint_axis(m, j),
                       "rotation": np.array(pl.rotation), "translation": np.array(pl.translation),
                       "mass": float(ine.mass), "lever": np.array(ine.lever), "inertia": np.array(ine.inertia)})
    frames = [{"name": f.name, "parent_joint": int(f.parentJoint), "parent_frame": int(f.parentFrame),
               "rotation": np.array(f.placement.rotation), "translation": np.array(f.placement.translation),
               "type": f.type.name, "mass": float(f.inertia.mass), "lever": np.array(f.inertia.lever),
               "inertia": np.array(f.inertia.inertia)} for f in list(m.frames)[1:]]
    return {"name": m.name, "gravity": np.array(m.gravity.vector), "joints": joints, "frames": frames,
            "vectors": {k: np.array(getattr(m, k), dtype=np.float64) for k in _MODEL_VECTORS if hasattr(m, k)}}


def _pin_model_from_state(s: dict[str, Any]) -> Any:
    """Rebuild a Pinocchio model from :func:`_pin_model_state` through Pinocchio's API (no deserialiser runs)."""
    import pinocchio as pin

    def se3(d: dict[str, Any]) -> Any:
        return pin.SE3(np.asarray(d["rotation"], dtype=np.float64), np.asarray(d["translation"], dtype=np.float64))

    def inertia(d: dict[str, Any]) -> Any:
        return pin.Inertia(float(d["mass"]), np.asarray(d["lever"], dtype=np.float64),
                           np.asarray(d["inertia"], dtype=np.float64))

    model = pin.Model()
    model.name = str(s["name"])
    for k, js in enumerate(s["joints"]):
        kind = js["type"]
        if kind not in _JOINT_TYPES:
            raise ValueError(f"joint type {kind!r} is not one of {_JOINT_TYPES}")
        if kind == "JointModelRevoluteUnaligned":
            joint = pin.JointModelRevoluteUnaligned(np.asarray(js["axis"], dtype=np.float64))
        else:
            joint = getattr(pin, kind)()
        if int(js["parent"]) != k:
            raise ValueError(f"joint {k + 1}: parent {js['parent']}, expected a serial chain")
        jid = model.addJoint(k, joint, se3(js), str(js["name"]))
        model.inertias[jid] = inertia(js)  # set, not appended: bit-for-bit the saved inertia
    for fs in s["frames"]:
        if fs["type"] not in pin.FrameType.names:
            raise ValueError(f"frame type {fs['type']!r} is not one of {sorted(pin.FrameType.names)}")
        frame = pin.Frame(str(fs["name"]), int(fs["parent_joint"]), int(fs["parent_frame"]), se3(fs),
                          pin.FrameType.names[fs["type"]], inertia(fs))
        model.addFrame(frame, False)  # False: the frame's inertia is not added to its joint's (it is in there)
    model.gravity = pin.Motion(np.asarray(s["gravity"], dtype=np.float64))
    for k in _MODEL_VECTORS:
        if k in s["vectors"] and hasattr(model, k):
            setattr(model, k, np.asarray(s["vectors"][k], dtype=np.float64))
    return model


class _Encoder:
    """Split a value into JSON-compatible metadata + a flat dict of tensors (the only binary payload)."""

    def __init__(self) -> None:
        self.tensors: dict[str, Any] = {}
        self._robots: dict[int, int] = {}  # id(RobotModel) -> reference number (a robot shared is stored once)

    def _tensor(self, t: Any) -> str:
        key = f"t{len(self.tensors)}"
        self.tensors[key] = t
        return key

    def encode(self, value: Any, where: str) -> Any:
        import torch

        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, np.generic) and value.dtype.kind in "biuf":
            value = value.item()
        if isinstance(value, int):
            return int(value)
        if isinstance(value, float):
            value = float(value)
            return value if np.isfinite(value) else {_TAG: "float", "value": repr(value)}
        if isinstance(value, torch.Tensor):
            return {_TAG: "tensor", "key": self._tensor(value.detach().cpu().clone())}
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in _NUMPY_KINDS:
                raise ValueError(f"cannot save {where}: numpy dtype {value.dtype} (only bool/int/float/complex)")
            arr = np.array(value, dtype=value.dtype.newbyteorder("="), order="C", copy=True)
            return {_TAG: "ndarray", "key": self._tensor(torch.from_numpy(arr))}
        if isinstance(value, tuple):
            return {_TAG: "tuple", "items": [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, list):
            return [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, dict):
            if all(isinstance(k, str) for k in value) and _TAG not in value:
                return {k: self.encode(v, f"{where}.{k}") for k, v in value.items()}
            return {_TAG: "dict", "items": [[self.encode(k, f"{where} key"), self.encode(v, f"{where}[{k!r}]")]
                                            for k, v in value.items()]}
        qualified = _qualified(type(value))
        if qualified in _DATACLASSES and type(value) is _dataclass(qualified):
            import dataclasses

            if qualified.endswith(".RobotModel") and id(value) in self._robots:
                return {_TAG: "ref", "ref": self._robots[id(value)]}
            out: dict[str, Any] = {_TAG: "dataclass", "type": qualified}
            if qualified.endswith(".RobotModel"):
                out["ref"] = self._robots[id(value)] = len(self._robots)
            out["fields"] = {f.name: self.encode(getattr(value, f.name), f"{where}.{f.name}")
                             for f in dataclasses.fields(value)}
            return out
        pin = sys.modules.get("pinocchio")
        if pin is not None and isinstance(value, pin.Model):
            return {_TAG: "pinocchio.Model", "value": self.encode(_pin_model_state(value), where)}
        raise ValueError(f"cannot save {where}: a {qualified} is not one of the types a predictor file holds (None, "
                         "bool, int, float, str, list, tuple, dict, numpy array, tensor, pinocchio.Model, "
                         f"{', '.join(_DATACLASSES)})")


class _Decoder:
    """Inverse of :class:`_Encoder`: only the tags below are understood; anything else raises ``ValueError``."""

    def __init__(self, tensors: dict[str, Any]) -> None:
        self.tensors = tensors
        self._robots: dict[int, Any] = {}

    def _tensor(self, key: Any) -> Any:
        if not isinstance(key, str) or key not in self.tensors:
            raise ValueError(f"reference to a missing tensor {key!r}")
        return self.tensors[key]

    def decode(self, value: Any) -> Any:
        if value is None or isinstance(value, (bool, int, float, str)):
            return value
        if isinstance(value, list):
            return [self.decode(v) for v in value]
        if not isinstance(value, dict):
            raise ValueError(f"unexpected JSON value of type {type(value).__name__}")
        if _TAG not in value:
            return {k: self.decode(v) for k, v in value.items()}
        tag = value[_TAG]
        if tag == "float" and value.get("value") in ("nan", "inf", "-inf"):
            return float(value["value"])
        if tag == "tensor":
            return self._tensor(value.get("key"))
        if tag == "ndarray":
            return self._tensor(value.get("key")).numpy()
        if tag == "tuple":
            return tuple(self.decode(v) for v in _list(value.get("items")))
        if tag == "dict":
            return {self.decode(k): self.decode(v) for k, v in (_pair(p) for p in _list(value.get("items")))}
        if tag == "dataclass":
            import dataclasses

            cls = _dataclass(value.get("type"))
            fields = value.get("fields")
            if not isinstance(fields, dict):
                raise ValueError(f"{cls.__name__}: fields must be an object")
            known = {f.name for f in dataclasses.fields(cls) if f.init}
            if set(fields) - known:
                raise ValueError(f"{cls.__name__} has no field(s) {sorted(set(fields) - known)}")
            ref = value.get("ref")
            if ref is not None and (not isinstance(ref, int) or ref in self._robots):
                raise ValueError(f"bad object reference {ref!r}")
            obj = cls(**{k: self.decode(v) for k, v in fields.items()})
            if ref is not None:
                self._robots[ref] = obj
            return obj
        if tag == "ref":
            if value.get("ref") not in self._robots:
                raise ValueError(f"reference to an unknown object {value.get('ref')!r}")
            return self._robots[value["ref"]]
        if tag == "pinocchio.Model":
            state = self.decode(value.get("value"))
            if not isinstance(state, dict):
                raise ValueError("pinocchio.Model: expected an object")
            return _pin_model_from_state(state)
        raise ValueError(f"unknown tag {tag!r}")


def _list(x: Any) -> list:
    if not isinstance(x, list):
        raise ValueError(f"expected a list, got {type(x).__name__}")
    return x


def _pair(x: Any) -> tuple[Any, Any]:
    if not isinstance(x, list) or len(x) != 2:
        raise ValueError("expected a [key, value] pair")
    return x[0], x[1]
