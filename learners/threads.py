"""Threads of the numeric libraries, limited in one place: the only module that calls
``threadpoolctl.threadpool_limits`` or ``torch.set_num_threads`` (a test greps the source tree for others).

A result's last digits depend on how many threads computed it: the BLAS runtimes (the OpenBLAS builds numpy and
scipy ship), the OpenMP runtime (torch's libgomp) and torch's intra-op pool. Whoever pins them says how many and
which, and gets them back afterwards:

* :func:`pinned`: a context; limited inside, restored on exit. Used by every network ``fit``
  (:func:`learners.training.fit_scope`: BLAS and torch), every benchmark unit and the run's driver
  (:func:`benchmark.executors.pinned_threads`: every pool and torch) and every command (``benchmark.cli``: BLAS).
* :func:`pin`: the same, for the rest of the process (never restored): a pool worker's start
  (:mod:`benchmark.executors.pool`) and :func:`learners.trainer.configure_threads`.

Both take ``pools``: which threadpoolctl pools, ``"all"`` (BLAS and OpenMP), ``"blas"`` or ``"none"``; ``torch``:
torch's intra-op threads too (torch is imported only then); ``load``: import numpy, ``scipy.linalg`` (and torch)
first, because threadpoolctl limits only the runtimes loaded when the limit is set. ``n``: None or 0 means
:func:`available_cpus`. Nothing here is imported at module level: importing this module costs nothing.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from types import ModuleType
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from threadpoolctl import threadpool_limits

#: which threadpoolctl pools to limit: every BLAS and OpenMP runtime, the BLAS runtimes only, or none
Pools = Literal["all", "blas", "none"]
#: ``pools`` -> threadpoolctl's ``user_api`` (None: every API)
_USER_API: dict[str, str | None] = {"all": None, "blas": "blas"}


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def resolve(n: int | None) -> int:
    """The thread count ``n`` stands for: ``n`` itself, or :func:`available_cpus` when None or 0."""
    return int(n) if n else available_cpus()


def load_numeric_libraries(torch: bool = True) -> None:
    """Import what loads the BLAS / OpenMP runtimes (numpy's and scipy's OpenBLAS; with ``torch``, torch's OpenMP),
    so that a limit set next covers them."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401 - scipy ships its own OpenBLAS

    if torch:
        import torch as _torch  # noqa: F401 - and torch its OpenMP


def _check(pools: str) -> None:
    """``pools`` is one of :data:`Pools`."""
    if pools not in ("all", "blas", "none"):
        raise ValueError(f"pools must be 'all', 'blas' or 'none', got {pools!r}")


def _limit_pools(n: int, pools: Pools) -> threadpool_limits:
    """threadpoolctl's limit of ``pools`` at ``n`` threads: set when built, undone when used as a context exits."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=n, user_api=_USER_API[pools])


def _prepare(n: int | None, pools: Pools, torch: bool, load: bool) -> tuple[int, ModuleType | None]:
    """What :func:`pinned` and :func:`pin` start with: the checked ``pools``, the thread count, torch (or None when
    ``torch`` is False) and, with ``load``, the numeric libraries loaded so that their pools can be limited."""
    _check(pools)
    n = resolve(n)
    tm: ModuleType | None = None
    if torch:
        import torch as tm
    if load:
        load_numeric_libraries(torch)
    return n, tm


def _set_torch(tm: ModuleType, n: int) -> None:
    """``torch.set_num_threads(n)``, even when ``torch.get_num_threads()`` already reads ``n``: torch reports its
    OpenMP runtime's count, which threadpoolctl changes behind torch's back, while the MKL that torch links in (no
    threadpoolctl pool) keeps the count of torch's last ``set_num_threads``. A process where torch was set to 2
    inside a ``threadpool_limits(2)`` that then restored OpenMP to 1 reads 1 but multiplies with two MKL threads:
    a GEMM with a long reduction and a small output (a layer's weight gradient, 6 x 512 @ 512 x 64) then splits
    the sum and differs in its last bits (issue 26: a serial unit fitted in the test process after
    ``tests/test_env_independence.py`` did not give the bytes of a fresh process). Only the setter makes every
    one of torch's pools ``n``."""
    tm.set_num_threads(n)


@contextlib.contextmanager
def pinned(n: int | None = None, *, pools: Pools = "all", torch: bool = True, load: bool = False) -> Iterator[int]:
    """Inside: the ``pools`` at ``n`` threads and (``torch``) torch's intra-op threads at ``n``; on exit both are
    what they were. Nests. Yields the thread count.

    Torch's count is read before the pools are limited (limiting OpenMP changes what torch reports), set on entry
    and set back on exit, always: see :func:`_set_torch`."""
    n, tm = _prepare(n, pools, torch, load)
    before = tm.get_num_threads() if tm is not None else n
    with contextlib.ExitStack() as stack:
        if pools != "none":
            stack.enter_context(_limit_pools(n, pools))
        if tm is not None:
            _set_torch(tm, n)
        try:
            yield n
        finally:
            if tm is not None:
                _set_torch(tm, before)


def pin(n: int | None = None, *, pools: Pools = "all", torch: bool = True, load: bool = False) -> int:
    """The ``pools`` and (``torch``) torch's intra-op threads at ``n`` for the rest of the process, not restored
    (a worker process's start). Torch's count is set even when it already reads ``n`` (:func:`_set_torch`).
    Returns the thread count."""
    n, tm = _prepare(n, pools, torch, load)
    if pools != "none":
        _limit_pools(n, pools)  # threadpoolctl sets the limits when the object is built; not entering it keeps them
    if tm is not None:
        _set_torch(tm, n)
    return n
