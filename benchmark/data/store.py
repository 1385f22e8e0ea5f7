"""Clip store: a dataset (list of :class:`~benchmark.data.schema.Clip`) as one Parquet file + a manifest JSON.

Layout of a dataset folder::

    clips.parquet   one row per sample; columns ``clip`` (int32 index into the manifest), ``t`` [s],
                    ``q1..qn`` [rad], ``qd1..qdn`` [rad/s], ``i1..in`` [A] and/or ``tau1..taun`` [Nm], and every
                    ``clip.extra`` signal as ``<name>1..<name>n`` (float64)
    manifest.json   ``{"generator", "version", "seed", "config", "config_hash", "n_joints", "clips": [meta...]}``

Writes are atomic: each file goes to a temporary name in the same folder and is renamed into place, the manifest
last, so a folder with a manifest is always complete.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from benchmark.data.schema import BadInputError, Clip, ClipMeta
from identification.files import atomic_write_bytes

DATA_FILE = "clips.parquet"
MANIFEST = "manifest.json"


def default_cache_dir() -> Path:
    """``$TORQUEBENCH_CACHE`` or ``<repo>/.cache`` (the one definition: :func:`identification._fast.cache_dir`)."""
    from identification._fast import cache_dir

    return cache_dir()


def config_hash(config: dict) -> str:
    """Stable short hash (sha256, 16 hex) of a JSON-serialisable config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _table(clips: Sequence[Clip]) -> pa.Table:
    n = clips[0].n_joints
    cols: dict[str, list[np.ndarray]] = {"clip": [], "t": []}
    sigs = ["q", "qd"] + (["i"] if clips[0].current is not None else []) + (["tau"] if clips[0].tau is not None
                                                                         else [])
    keys = sorted(clips[0].extra)
    for k, c in enumerate(clips):
        if c.n_joints != n or sorted(c.extra) != keys:
            raise ValueError(f"clip {c.meta.name}: joints/extra signals differ from the first clip")
        cols["clip"].append(np.full(len(c), k, dtype=np.int32))
        cols["t"].append(np.asarray(c.t, float))
        arrays = {"q": c.q, "qd": c.qd, "i": c.current, "tau": c.tau, **c.extra}
        for s in sigs + keys:
            a = np.asarray(arrays[s], float)
            a = a[:, None] if a.ndim == 1 else a
            for j in range(a.shape[1]):
                cols.setdefault(f"{s}{j + 1}", []).append(a[:, j])
    return pa.table({name: np.concatenate(v) for name, v in cols.items()})


def save_clips(clips: Sequence[Clip], folder: str | os.PathLike, manifest: dict) -> Path:
    """Write ``clips`` and ``manifest`` (plus the clips' metadata) atomically into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sink = pa.BufferOutputStream()
    pq.write_table(_table(clips), sink, compression="zstd")
    atomic_write_bytes(folder / DATA_FILE, sink.getvalue().to_pybytes())
    man = dict(manifest)
    man["n_joints"] = clips[0].n_joints
    man["extra_signals"] = {k: (1 if np.asarray(v).ndim == 1 else int(np.asarray(v).shape[1]))
                            for k, v in clips[0].extra.items()}
    man["clips"] = [asdict(c.meta) for c in clips]
    atomic_write_bytes(folder / MANIFEST, json.dumps(man, indent=1, sort_keys=True).encode())
    return folder


def read_manifest(folder: str | os.PathLike) -> dict | None:
    """The manifest of ``folder``, or None when there is none (or it is unreadable)."""
    p = Path(folder) / MANIFEST
    if not p.is_file() or not (Path(folder) / DATA_FILE).is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def load_clips(folder: str | os.PathLike) -> tuple[list[Clip], dict]:
    """Read a dataset folder written by :func:`save_clips`: ``(clips, manifest)``."""
    folder = Path(folder)
    man = read_manifest(folder)
    if man is None:
        raise BadInputError(f"{folder}: no complete dataset (missing {MANIFEST} or {DATA_FILE})")
    table = pq.read_table(folder / DATA_FILE)
    n = int(man["n_joints"])
    names = set(table.column_names)
    cid = table.column("clip").to_numpy()
    bounds = np.flatnonzero(np.diff(cid)) + 1
    starts = np.concatenate([[0], bounds])
    stops = np.concatenate([bounds, [cid.size]])

    def block(prefix: str, width: int) -> np.ndarray | None:
        if f"{prefix}1" not in names:
            return None
        return np.column_stack([table.column(f"{prefix}{j + 1}").to_numpy() for j in range(width)])

    t_all = table.column("t").to_numpy()
    q, qd, cur, tau = block("q", n), block("qd", n), block("i", n), block("tau", n)
    extras = {k: block(k, w) for k, w in man.get("extra_signals", {}).items()}
    clips = []
    for a, b in zip(starts, stops):
        meta = ClipMeta(**man["clips"][int(cid[a])])
        ex = {key: (v[a:b, 0].copy() if man["extra_signals"][key] == 1 else v[a:b].copy()) for key, v in
              extras.items()}
        clips.append(Clip(t=t_all[a:b].copy(), q=q[a:b].copy(), qd=qd[a:b].copy(), meta=meta,
                          current=None if cur is None else cur[a:b].copy(),
                          tau=None if tau is None else tau[a:b].copy(), extra=ex))
    if len(clips) != len(man["clips"]):
        raise BadInputError(f"{folder}: {len(clips)} clips in {DATA_FILE} but {len(man['clips'])} in {MANIFEST}")
    return clips, man
