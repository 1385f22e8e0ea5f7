"""Caches that cannot lie: checked records, code versions derived from the source, one run per output folder.

* **Checked records** (:func:`save_checked` / :func:`load_checked`): a cached result is stored with the key that
  determined it and a SHA-256 checksum of its content. On reading, a file that is empty, truncated, not JSON, holds
  another key (a foreign record), or fails its checksum (an edited metric) is named in the log, deleted, and
  recomputed by the caller.
* **Code version** (:func:`code_version`): a hash of the source files of the packages/modules a piece of work runs,
  so that a code change never reuses a result computed by other code. No hand-bumped version number.
* **Run lock** (:class:`RunLock`): one run per output folder (an OS file lock); a second run into the same folder
  stops at once with a message naming the folder and the run that holds it. A run that died holds nothing.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import time
from functools import cache
from pathlib import Path

from benchmark.paths import REPO_ROOT
from identification.files import atomic_write_text

logger = logging.getLogger(__name__)

FORMAT = "torquebench-record-v1"


def _canonical(obj) -> str:
    from identification.files import json_default

    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default)


def checksum(obj) -> str:
    return hashlib.sha256(_canonical(obj).encode("utf-8")).hexdigest()


def save_checked(path: Path, key: dict, record: dict) -> None:
    """Write ``record`` with its ``key`` and checksum, atomically."""
    rec = json.loads(_canonical(record))  # the exact JSON that will be read back, so the checksum matches it
    blob = {"format": FORMAT, "key": json.loads(_canonical(key)), "checksum": checksum(rec), "record": rec}
    atomic_write_text(Path(path), json.dumps(blob, indent=1, sort_keys=True) + "\n")


def load_checked(path: Path, key: dict) -> dict | None:
    """The cached record at ``path`` if it is whole, belongs to ``key`` and passes its checksum; else None (the bad
    file is named in the log and removed)."""
    path = Path(path)
    if not path.exists():
        return None
    why = None
    try:
        blob = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        blob, why = None, f"unreadable ({exc.__class__.__name__}: {exc})"
    if why is None:
        if not isinstance(blob, dict) or blob.get("format") != FORMAT or "record" not in blob:
            why = "not a torquebench record (empty, truncated or of an old format)"
        elif blob.get("key") != json.loads(_canonical(key)):
            why = "belongs to another unit (its stored key differs)"
        elif blob.get("checksum") != checksum(blob["record"]):
            why = "fails its checksum (edited or corrupted)"
    if why is not None:
        logger.warning(f"cache: discarding {path} -- {why}; recomputing")
        try:
            path.unlink()
        except OSError:
            pass
        return None
    return blob["record"]


#: what a unit of the benchmark runs (fit and predict): its code version covers all of these. Not the metrics nor
#: the detector: they score the stored predictions (benchmark.stages.score), so changing them refits nothing
UNIT_SOURCES = ("learners", "identification", "benchmark/data", "benchmark/datasets", "benchmark/artifacts.py",
                "benchmark/stages/windows.py", "benchmark/stages/units.py")
#: what a unit's residuals on the detection windows depend on besides its fitted predictor (the injected clips)
DETECTION_SOURCES = ("benchmark/detection", "benchmark/stages/detection.py", "benchmark/stages/detection_data.py")


@cache
def code_version(sources: tuple[str, ...] = UNIT_SOURCES) -> str:
    """SHA-256 (16 hex) over the ``.py`` (and ``.c``) files under ``sources`` (paths relative to the repository)."""
    h = hashlib.sha256()
    for src in sources:
        p = REPO_ROOT / src
        files = sorted(p.rglob("*")) if p.is_dir() else [p]
        for f in files:
            if f.is_file() and f.suffix in (".py", ".c") and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(REPO_ROOT)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


class RunLocked(RuntimeError):
    """Another run holds the output folder."""


class RunLock:
    """``with RunLock(out):`` -- an exclusive OS lock (``filelock``: ``flock``) on ``out/.run.lock``, held while the
    run lasts; ``out/.run.owner`` names the holder (host, pid, start time) for the message a second run gets. The OS
    drops the lock when its process ends, however it ends, so a lock of a dead run is never in the way."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / ".run.lock"
        self.owner_path = Path(out) / ".run.owner"
        self._lock = None

    @property
    def held(self) -> bool:
        return self._lock is not None and self._lock.is_locked

    def _owner(self) -> str:
        try:
            info = json.loads(self.owner_path.read_text())
            return f"pid {info['pid']} on host {info['host']}, started {info['started']}"
        except (OSError, ValueError, KeyError, TypeError):
            return "owner unknown"

    def acquire(self) -> None:
        from filelock import FileLock, Timeout

        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = FileLock(self.path, timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise RunLocked(f"output folder {self.path.parent} is in use by another run ({self._owner()}); wait for "
                            "it, or choose another --out") from None
        self._lock = lock
        atomic_write_text(self.owner_path, json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                                       "started": time.strftime("%Y-%m-%d %H:%M:%S %Z")}))

    def release(self) -> None:
        if self._lock is not None:
            self.owner_path.unlink(missing_ok=True)
            self._lock.release()
            self._lock = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
