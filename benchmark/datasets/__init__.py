"""Dataset plugins and their registry: ``get(cfg["dataset"])``.

Adding a dataset is one module here implementing :class:`benchmark.datasets.base.Dataset` plus one line in
``REGISTRY``. A ``dataset`` value that is a directory path is read as a folder dataset (:mod:`.folder`) when that
plugin is present.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.datasets.base import Dataset
from benchmark.datasets.twin import TwinDataset
from benchmark.datasets.ur10e import UR10eDataset

#: name -> plugin class
REGISTRY: dict[str, type[Dataset]] = {
    "twin": TwinDataset,
    "ur10e": UR10eDataset,
}


def names() -> list[str]:
    return list(REGISTRY)


def get(name: str) -> Dataset:
    """The plugin for ``name`` (a registry name, or a folder dataset's directory)."""
    if name in REGISTRY:
        return REGISTRY[name]()
    if Path(name).is_dir():
        try:
            from benchmark.datasets.folder import FolderDataset
        except ImportError as exc:  # pragma: no cover - while the folder plugin is absent
            raise ValueError(f"dataset {name!r} is a directory, but the folder dataset plugin is missing") from exc
        return FolderDataset(Path(name))
    raise ValueError(f"unknown dataset {name!r}; expected one of {', '.join(REGISTRY)} or a dataset folder")
