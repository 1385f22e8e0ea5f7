"""The dataset-folder manifest schema (benchmark.datasets.manifest): the pydantic models give the same checked
manifest and the same error message, word for word, as the hand-written parser they replaced, on 483 edits of the
example folder's manifest (tests/reference/manifest_outcomes.json, captured from that parser)."""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import pytest

from benchmark.datasets import folder, manifest

REFERENCE = json.loads((Path(__file__).parent / "reference" / "manifest_outcomes.json").read_text())


def _apply(m: dict, ops: list) -> None:
    for op, path, *value in ops:
        cur = m
        for k in path[:-1]:
            cur = cur[k]
        if op == "set":
            cur[path[-1]] = value[0]
        else:
            cur.pop(path[-1])


def _outcome(raw: dict, root: Path) -> str:
    try:
        m = manifest.parse_manifest(raw, root / "dataset.json", root)
    except manifest.ManifestError as exc:
        return f"ManifestError: {exc}".replace(str(root), "<root>")
    text = repr(m).replace(str(root), "<root>").replace(manifest.__name__ + ".", "")
    return "OK sha256:" + hashlib.sha256(text.encode()).hexdigest()[:16]


@pytest.fixture()
def folder_root(tmp_path) -> Path:
    """The example's manifest with empty files: parse_manifest checks that files exist, not what they hold."""
    root = tmp_path / "folder"
    root.mkdir()
    base = REFERENCE["base"]
    for f in [base["robot"]["urdf"]] + [c["file"] for c in base["clips"]]:
        (root / f).write_text("")
    return root


def test_outcomes_are_the_hand_written_parsers(folder_root) -> None:
    wrong = []
    for case in REFERENCE["cases"]:
        raw = copy.deepcopy(REFERENCE["base"])
        _apply(raw, case["edit"])
        got = _outcome(raw, folder_root)
        if got != case["outcome"]:
            wrong.append(f"{case['edit']}:\n  expected {case['outcome']}\n  got      {got}")
    assert len(REFERENCE["cases"]) > 400 and sum(c["outcome"].startswith("OK") for c in REFERENCE["cases"]) > 50
    assert not wrong, f"{len(wrong)} differ:\n" + "\n".join(wrong[:10])


def test_key_tuples_are_the_models_fields_and_folder_re_exports_them() -> None:
    assert manifest.TOP_KEYS == tuple(manifest.RawManifest.model_fields)
    assert manifest.CLIP_KEYS == ("file", "name", "role", "speed_pct", "load_kg")
    assert manifest.SPLIT_KEYS == ("title", "train", "test", "validation", "folds", "regime")
    for name in ("parse_manifest", "ManifestError", "ClipSpec", "SplitSpec", "Rule", "Manifest", "ROLES", "TOP_KEYS",
                 "ROBOT_KEYS", "CLIP_KEYS", "SPLIT_KEYS", "RULE_KEYS", "select", "describe_part", "find_manifest",
                 "read_manifest"):
        assert getattr(folder, name) is getattr(manifest, name), name


def test_every_manifest_key_has_a_description() -> None:
    for model in (manifest.RawManifest, manifest.RawRobot, manifest.RawAcceleration, manifest.RawValidation,
                  manifest.RawClip, manifest.RawRule, manifest.RawSplit):
        for key, info in model.model_fields.items():
            assert info.description, f"{model.__name__}.{key}"


def test_errors_name_the_file_and_the_dotted_key(folder_root) -> None:
    raw = copy.deepcopy(REFERENCE["base"])
    raw["splits"][next(iter(raw["splits"]))]["train"] = {"role": "train", "load_kg": "heavy"}
    with pytest.raises(manifest.ManifestError) as err:
        manifest.parse_manifest(raw, folder_root / "dataset.json", folder_root)
    sname = next(iter(raw["splits"]))
    assert str(err.value).startswith(f"{folder_root / 'dataset.json'}: key 'splits.{sname}.train.load_kg' = 'heavy': "
                                     "expected a number or an inclusive range")
