"""The figure cache of a report build: every page (or figure) is a :class:`Job` -- a drawing function and the data
it draws -- cached as its rendered output under the hash of that data and of the drawing code.

* A job's key (:attr:`Job.key`) is the SHA-256 of :func:`code_hash` (the source of the drawing modules,
  :data:`CODE_FILES`, matplotlib's version and rcParams), the output format, the function's qualified name and a
  canonical JSON form of its arguments (:func:`canonical`: dicts in insertion order, floats exactly, dataclasses by
  field) plus ``extra``, anything the function reads besides its arguments (the report's jobs pass all they draw
  as arguments: a headline figure is given each name's family).
* An entry is ``<cache>/<key>.<fmt>``: one JSON header line (key, format, pages, SHA-256 of the payload) and the
  payload -- the job's pages as one PDF (no creation date) or the figure as SVG (fixed ids, no date). Entries are
  written to a temporary name and renamed (atomic); an entry whose header does not match its key or payload is
  corrupt: :meth:`FigureCache.get` deletes it and the job is drawn again.
* :class:`Drawing` serves what the cache holds and draws the rest in a process pool (fork) of the available CPUs
  while the caller prepares the next document; the caller assembles the documents in its own order
  (:func:`merge_pdf`, pypdf), so the output never depends on which worker finished first.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from benchmark import tables as tables_mod  # noqa: E402

CACHE_DIR = ".figure_cache"
_HERE = Path(__file__).resolve().parent
#: The source files whose code decides what a cached page looks like (the drawing code). The builder's own code
#: (:mod:`reports.build`, :mod:`reports.html`) only prepares the data, which is hashed as such.
CODE_FILES = tuple(_HERE / f for f in ("figcache.py", "pages.py", "figures.py", "detection_figures.py", "typeset.py",
                                       "headline.py", "results.py")) + (Path(tables_mod.__file__).resolve(),)
FORMATS = ("pdf", "svg")

#: ``on_page(document, page number, figure)``: called for every page drawn in this process
OnPage = Callable[[str, int, plt.Figure], None]


@functools.cache
def code_hash() -> str:
    """SHA-256 of the drawing code: :data:`CODE_FILES`, matplotlib's version and its rcParams (the detector's
    settings a figure reads come with its data, from ``results.json``)."""
    h = hashlib.sha256()
    for path in CODE_FILES:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(f"matplotlib {matplotlib.__version__}\0".encode())
    h.update(repr(sorted((k, repr(v)) for k, v in matplotlib.rcParams.items() if k != "backend")).encode())
    return h.hexdigest()


def _keysafe(obj: Any) -> Any:
    """``obj`` with every dict that has a key JSON cannot take (a tuple) as a list of ``[key, value]`` pairs."""
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj):
            return {k: _keysafe(v) for k, v in obj.items()}
        return {"__items__": [[_keysafe(k), _keysafe(v)] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        return [_keysafe(v) for v in obj]
    return obj


def _encode(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__dataclass__": type(obj).__qualname__,
                "fields": [[f.name, _keysafe(getattr(obj, f.name))] for f in dataclasses.fields(obj)]}
    if isinstance(obj, np.ndarray):
        return {"__array__": str(obj.dtype), "shape": list(obj.shape), "data": obj.tolist()}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (set, frozenset)):
        return {"__set__": sorted(repr(v) for v in obj)}
    if isinstance(obj, Path):
        return {"__path__": str(obj)}
    raise TypeError(f"cannot hash a {type(obj).__name__} as figure data: pass plain data")


def canonical(obj: Any) -> bytes:
    """A canonical byte form of plain data: JSON, dicts in insertion order (the order a figure draws them in),
    floats as their shortest exact repr (NaN and infinities included), dataclasses and arrays spelled out."""
    try:
        text = json.dumps(obj, default=_encode, allow_nan=True, ensure_ascii=False, separators=(",", ":"))
    except TypeError:  # a dict with tuple keys
        text = json.dumps(_keysafe(obj), default=_encode, allow_nan=True, ensure_ascii=False, separators=(",", ":"))
    return text.encode()


def digest(*parts: str | bytes) -> str:
    """SHA-256 (hex) of ``parts``, each length-prefixed."""
    h = hashlib.sha256()
    for p in parts:
        b = p.encode() if isinstance(p, str) else p
        h.update(f"{len(b)}:".encode() + b)
    return h.hexdigest()


@dataclass
class Job:
    """One cached unit of a document: ``fn(*args, **kwargs)`` returns a figure, a list of figures (pages) or None.

    ``fn`` must be a module-level function of a module in :data:`CODE_FILES` that reads nothing but its arguments
    (and ``extra``, hashed with them); ``fmt``: ``pdf`` (the pages, for a PDF document) or ``svg`` (one figure, for
    the HTML page); ``doc`` and ``name`` say where it goes, for messages and statistics."""

    doc: str
    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    fmt: str = "pdf"
    extra: Any = None
    _key: str | None = field(default=None, repr=False, compare=False)

    @property
    def key(self) -> str:
        """The hash of the job's code and data (computed once)."""
        if self._key is None:
            if self.fmt not in FORMATS:
                raise ValueError(f"job {self.name!r}: unknown format {self.fmt!r}; valid: {', '.join(FORMATS)}")
            data = canonical([list(self.args), self.kwargs, self.extra])
            self._key = digest(code_hash(), self.fmt, f"{self.fn.__module__}.{self.fn.__qualname__}", data)
        return self._key

    def figures(self) -> list[plt.Figure]:
        """Draw the job: its figures, in page order (the caller closes them)."""
        out = self.fn(*self.args, **self.kwargs)
        if out is None:
            return []
        return [out] if isinstance(out, plt.Figure) else list(out)


@dataclass
class Rendered:
    """A job's rendered output: the payload (PDF or SVG bytes), its page count and (when checked) the layout
    problems found, as (page index in the job, text)."""

    payload: bytes
    pages: int
    problems: list[tuple[int, str]] = field(default_factory=list)


def pdf_bytes(figs: Sequence[plt.Figure]) -> bytes:
    """Figures as the pages of one PDF (no creation date: the same figures give the same bytes); b"" for none."""
    if not figs:
        return b""
    buf = io.BytesIO()
    with PdfPages(buf, metadata={"CreationDate": None}) as pdf:
        for fig in figs:
            pdf.savefig(fig)
    return buf.getvalue()


def svg_text(fig: plt.Figure, salt: str = "torquebench") -> str:
    """A figure as inline SVG markup: text as text, no XML prologue, no date, element ids salted with ``salt``
    (the same figure gives the same markup)."""
    buf = io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": salt}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    text = re.sub(r"^<\?xml[^>]*>\s*", "", text)
    return re.sub(r"<!DOCTYPE[^>]*>\s*", "", text)


def render(job: Job, check_layout: bool = False, on_page: OnPage | None = None, first_page: int = 1) -> Rendered:
    """Draw ``job`` and render it (its figures closed). ``check_layout``: collect the texts that run off a page
    (:func:`reports.pages.text_overflow`); ``on_page``: called for each figure first, numbered from
    ``first_page``."""
    figs = job.figures()
    problems: list[tuple[int, str]] = []
    try:
        for k, fig in enumerate(figs):
            if check_layout:
                from reports.pages import text_overflow

                problems += [(k, p) for p in text_overflow(fig)]
            if on_page is not None:
                on_page(job.doc, first_page + k, fig)
        if job.fmt == "svg":
            if len(figs) != 1:
                raise ValueError(f"job {job.name!r}: an SVG job draws one figure, not {len(figs)}")
            payload = svg_text(figs[0], job.key).encode()
        else:
            payload = pdf_bytes(figs)
    finally:
        for fig in figs:
            plt.close(fig)
    return Rendered(payload, len(figs), problems)


def _render_in_worker(job: Job, check_layout: bool) -> Rendered:
    return render(job, check_layout and job.fmt == "pdf")


# --- the store --------------------------------------------------------------------------------------------------
class FigureCache:
    """Rendered jobs under ``root`` (``<run>/.figure_cache``), checked on every read.

    Counters of the last :func:`draw`: ``hits`` (served), ``drawn`` (names of the jobs drawn), ``corrupt``
    (entries found damaged and deleted)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.hits = 0
        self.drawn: list[str] = []
        self.corrupt: list[str] = []

    def path(self, job: Job) -> Path:
        """Where ``job``'s entry lives."""
        return self.root / f"{job.key}.{job.fmt}"

    def get(self, job: Job) -> Rendered | None:
        """The entry of ``job``, or None when there is none or it is corrupt (then it is deleted)."""
        path = self.path(job)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None
        head, sep, payload = data.partition(b"\n")
        try:
            meta = json.loads(head)
            ok = (sep == b"\n" and meta.get("key") == job.key and meta.get("fmt") == job.fmt
                  and meta.get("sha256") == hashlib.sha256(payload).hexdigest() and isinstance(meta.get("pages"), int))
        except (ValueError, AttributeError):
            ok = False
        if not ok:
            self.corrupt.append(job.name)
            path.unlink(missing_ok=True)
            return None
        return Rendered(payload, meta["pages"])

    def put(self, job: Job, rendered: Rendered) -> None:
        """Store ``job``'s output atomically (a temporary file renamed over the entry)."""
        self.root.mkdir(parents=True, exist_ok=True)
        meta = {"key": job.key, "fmt": job.fmt, "pages": rendered.pages,
                "sha256": hashlib.sha256(rendered.payload).hexdigest(), "name": job.name}
        fd, tmp = tempfile.mkstemp(dir=self.root, prefix=f".{job.key[:16]}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(json.dumps(meta).encode() + b"\n" + rendered.payload)
            os.replace(tmp, self.path(job))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def prune(self, keep: Iterable[str], stale_s: float = 3600.0) -> int:
        """Delete the entries whose key is not in ``keep`` (and temporary files older than ``stale_s``: a writer
        that died); how many were deleted."""
        keep = set(keep)
        n = 0
        if not self.root.is_dir():
            return 0
        now = time.time()
        for p in self.root.iterdir():
            try:
                if p.suffix == ".tmp":
                    if now - p.stat().st_mtime > stale_s:
                        p.unlink(missing_ok=True)
                        n += 1
                elif p.suffix.lstrip(".") in FORMATS and p.stem not in keep:
                    p.unlink(missing_ok=True)
                    n += 1
            except OSError:
                continue
        return n


def available_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class Drawing:
    """Jobs drawn as they are handed in (:meth:`submit`): served from ``cache`` where it holds a sound entry, else
    drawn in a process pool of ``workers`` processes (default: the available CPUs; fork, started at the first job
    to draw) while the caller goes on preparing, or, with one worker, in this process at :meth:`results`. Drawn
    outputs are stored in the cache. ``check_layout``: every PDF job is drawn (the check needs the figures)."""

    def __init__(self, cache: FigureCache | None = None, workers: int | None = None,
                 check_layout: bool = False) -> None:
        self.cache = cache
        self.workers = workers or available_cpus()
        self.check_layout = check_layout
        self.ready: dict[str, Rendered] = {}
        self._futures: dict[str, tuple[Job, Any]] = {}
        self._local: dict[str, Job] = {}
        self._pool: Any = None
        if cache is not None:
            cache.hits, cache.drawn, cache.corrupt = 0, [], []

    def __enter__(self) -> Drawing:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check(self, job: Job) -> bool:
        return self.check_layout and job.fmt == "pdf"

    def submit(self, jobs: Iterable[Job]) -> None:
        """Hand in jobs: a cached one is ready at once, the others start drawing."""
        for job in jobs:
            key = job.key
            if key in self.ready or key in self._futures or key in self._local:
                continue
            hit = self.cache.get(job) if self.cache is not None and not self._check(job) else None
            if hit is not None:
                self.ready[key] = hit
                self.cache.hits += 1  # type: ignore[union-attr]
            elif self.workers > 1 and self._start_pool():
                self._futures[key] = (job, self._pool.submit(_render_in_worker, job, self.check_layout))
            else:
                self._local[key] = job

    def _start_pool(self) -> bool:
        if self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            try:
                # fork is cheap (nothing re-imported); a process running Ray's threads spawns fresh workers instead
                ctx = mp.get_context("spawn" if "ray" in sys.modules else "fork")
                self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)
            except (ValueError, OSError) as exc:  # no fork here: draw them in turn
                print(f"reports: drawing the figures in this process ({exc})", file=sys.stderr)
                self.workers = 1
                return False
        return True

    def results(self) -> dict[str, Rendered]:
        """Wait for every job handed in; their outputs by key."""
        from concurrent.futures.process import BrokenProcessPool

        for key, (job, fut) in list(self._futures.items()):
            try:
                rendered = fut.result()
            except BrokenProcessPool as exc:  # a worker died (memory?): drawn here instead
                print(f"reports: a drawing process died ({exc}); drawing {job.name!r} in this process",
                      file=sys.stderr)
                self._local[key] = job
                continue
            finally:
                del self._futures[key]
            self.ready[key] = rendered
            _stored(self.cache, job, rendered)
        for key, job in list(self._local.items()):
            self.ready[key] = render(job, self._check(job))
            _stored(self.cache, job, self.ready[key])
            del self._local[key]
        return dict(self.ready)

    def close(self) -> None:
        """Stop the pool (jobs not yet started are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def draw(jobs: Sequence[Job], cache: FigureCache | None = None, workers: int | None = None,
         check_layout: bool = False, on_page: OnPage | None = None) -> dict[str, Rendered]:
    """Every job's output by key (a :class:`Drawing` of ``jobs``). With ``on_page`` every job is drawn in this
    process, in order, and ``on_page`` sees each PDF page with its document's page number."""
    if on_page is None:
        with Drawing(cache, workers, check_layout) as drawing:
            drawing.submit(jobs)
            return drawing.results()
    if cache is not None:
        cache.hits, cache.drawn, cache.corrupt = 0, [], []
    out: dict[str, Rendered] = {}
    page: dict[str, int] = {}
    for job in jobs:
        pdf = job.fmt == "pdf"
        r = render(job, check_layout and pdf, on_page if pdf else None, page.get(job.doc, 0) + 1)
        page[job.doc] = page.get(job.doc, 0) + r.pages
        if job.key not in out:
            out[job.key] = r
            _stored(cache, job, r)
    return out


def _stored(cache: FigureCache | None, job: Job, rendered: Rendered) -> None:
    if cache is not None:
        cache.drawn.append(job.name)
        cache.put(job, rendered)


# --- documents --------------------------------------------------------------------------------------------------
def parsed(payload: bytes) -> Any:
    """A PDF read with every object parsed (a ``pypdf.PdfReader``): what :func:`merge_pdf` takes pages from, read
    ahead while other work waits."""
    import pypdf

    reader = pypdf.PdfReader(io.BytesIO(payload))
    for gen, ids in reader.xref.items():
        for idnum in ids:
            reader.get_object(pypdf.generic.IndirectObject(idnum, gen, reader))
    return reader


def merge_pdf(parts: Iterable[Any], dest: Path, created: str | None = None) -> int:
    """Write the pages of the PDFs ``parts`` (bytes, or readers from :func:`parsed`; in order) to ``dest`` as one
    document; its creation date ``created`` (a PDF date, ``D:YYYYMMDDHHmmSSZ``) or none. The same parts give the
    same bytes. Returns the page count."""
    import pypdf

    writer = pypdf.PdfWriter()
    n = 0
    for part in parts:
        if not part:
            continue
        reader = pypdf.PdfReader(io.BytesIO(part)) if isinstance(part, bytes) else part
        for page in reader.pages:
            writer.add_page(page)
            n += 1
    writer.compress_identical_objects()  # the glyphs and styles every page repeats, stored once
    meta = {"/Creator": f"torquebench reports, Matplotlib v{matplotlib.__version__}",
            "/Producer": f"pypdf {pypdf.__version__}"}
    if created:
        meta["/CreationDate"] = created
    writer.add_metadata(meta)
    with open(dest, "wb") as f:
        writer.write(f)
    return n
