"""The one threads helper (:mod:`learners.threads`): it pins BLAS / OpenMP (threadpoolctl) and torch's intra-op
threads and gives back what was there, nested too; and no module of the project but the helper limits threads
itself (read from the source with :mod:`ast`)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from learners import threads

REPO = Path(__file__).resolve().parents[1]
#: the packages whose modules must leave thread limits to the helper (the tests set up their own processes)
PACKAGES = ("benchmark", "identification", "learners", "reports")
HELPER = REPO / "learners" / "threads.py"
#: the calls that limit threads: threadpoolctl's, and torch's
LIMITING = frozenset({"threadpool_limits", "set_num_threads"})
#: modules outside this change's reach that still call them, each with why; remove a line when its module moves to
#: the helper (the test fails on any module not listed)
NOT_YET: dict[str, str] = {
    "benchmark/tools/perf.py": "timing tool: threadpool_limits(1) around its sections (another owner)",
    "benchmark/tools/learners_bench.py": "timing tool: torch.set_num_threads around latency runs (another owner)",
    "benchmark/tools/latency.py": "new timing tool (another owner): its set/limit/restore is `with pinned(1):`",
}


def _pools() -> dict[tuple[str, str], int]:
    """Every threadpoolctl pool loaded in this process -> its thread count."""
    from threadpoolctl import threadpool_info

    return {(p["user_api"], p["filepath"]): p["num_threads"] for p in threadpool_info()}


def _ours(pools: dict[tuple[str, str], int]) -> dict[tuple[str, str], int]:
    """The pools of numpy, scipy and torch (what :func:`threads.load_numeric_libraries` loads): another package's
    runtime may not go above one thread (SCS's OpenBLAS, loaded through cvxpy by other tests, stays at 1)."""
    from benchmark.executors import NUMERIC_PACKAGES, _package_of

    return {k: v for k, v in pools.items() if _package_of(k[1]) in NUMERIC_PACKAGES}


@pytest.fixture()
def loaded() -> None:
    """numpy's and scipy's OpenBLAS and torch's OpenMP loaded, so every pool is seen before and after."""
    threads.load_numeric_libraries()


def test_pinned_pins_every_pool_and_torch_and_restores(loaded) -> None:
    import torch

    before_pools, before_torch = _pools(), torch.get_num_threads()
    with threads.pinned(1) as n:
        assert n == 1
        inside = _pools()
        assert {api for api, _ in inside} >= {"blas", "openmp"}
        assert all(v == 1 for v in inside.values())
        assert torch.get_num_threads() == 1
    assert _pools() == before_pools and torch.get_num_threads() == before_torch


def test_pinned_nests_and_restores_each_level(loaded) -> None:
    import torch

    before_pools, before_torch = _pools(), torch.get_num_threads()
    with threads.pinned(2):
        outer_pools = _pools()
        assert _ours(outer_pools) and all(v == 2 for v in _ours(outer_pools).values())
        assert torch.get_num_threads() == 2
        with threads.pinned(1):
            assert all(v == 1 for v in _pools().values()) and torch.get_num_threads() == 1
        assert _pools() == outer_pools and torch.get_num_threads() == 2
    assert _pools() == before_pools and torch.get_num_threads() == before_torch


def test_pinned_restores_after_an_exception(loaded) -> None:
    import torch

    before_pools, before_torch = _pools(), torch.get_num_threads()
    with pytest.raises(RuntimeError, match="inside"), threads.pinned(1):
        raise RuntimeError("inside")
    assert _pools() == before_pools and torch.get_num_threads() == before_torch


def test_blas_only_leaves_openmp_and_torch_alone(loaded) -> None:
    import torch

    before = _pools()
    with threads.pinned(2), threads.pinned(1, pools="blas", torch=False):  # what every command runs under
        inside = _pools()
        assert all(v == 1 for (api, _), v in inside.items() if api == "blas")
        assert all(v == 2 for (api, _), v in _ours(inside).items() if api != "blas")
        assert torch.get_num_threads() == 2
    assert _pools() == before


def test_pools_none_pins_torch_only(loaded) -> None:
    import torch

    before = torch.get_num_threads()
    with threads.pinned(2, pools="blas"):
        blas = _pools()
        with threads.pinned(1, pools="none") as n:
            assert n == 1 and torch.get_num_threads() == 1
            assert {k: v for k, v in _pools().items() if k[0] == "blas"} == {k: v for k, v in blas.items()
                                                                             if k[0] == "blas"}
    assert torch.get_num_threads() == before


def test_pinned_sets_torch_even_when_it_already_reads_n(loaded) -> None:
    """Issue 26: torch set to 2 inside a ``threadpool_limits(2)`` that then gave OpenMP back its 1 reads 1, but the
    MKL linked into torch (no threadpoolctl pool) still multiplies with two threads; a GEMM with a long reduction
    and a small output (a layer's weight gradient) then differs in its last bits. :func:`threads.pinned` sets
    torch's count even when it reads ``n``, so the product inside is the one of a clean process."""
    import torch
    from threadpoolctl import threadpool_limits

    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(6, 8192, generator=g), torch.randn(8192, 64, generator=g)
    before = torch.get_num_threads()
    try:
        with threads.pinned(1):
            clean = (a @ b).numpy().tobytes()
        torch.set_num_threads(1)
        with threadpool_limits(limits=2):
            torch.set_num_threads(2)  # what pinned's restore did inside such a limit, before the fix
        assert torch.get_num_threads() == 1  # OpenMP's count, given back by threadpoolctl
        with threads.pinned(1):
            assert (a @ b).numpy().tobytes() == clean
    finally:
        torch.set_num_threads(before)


def test_none_means_the_available_cpus_and_a_bad_pools_value_is_refused() -> None:
    assert threads.resolve(None) == threads.resolve(0) == threads.available_cpus() >= 1
    assert threads.resolve(3) == 3
    with pytest.raises(ValueError, match="pools must be"), threads.pinned(1, pools="omp"):  # type: ignore[arg-type]
        pass


def test_pin_is_process_wide_until_changed(loaded) -> None:
    """:func:`threads.pin` (a pool worker's start) is not undone; checked here by undoing it by hand."""
    import torch

    before_pools, before_torch = _pools(), torch.get_num_threads()
    with threads.pinned(before_torch):  # restores what pin changes, whatever the test process had
        assert threads.pin(1) == 1
        assert all(v == 1 for v in _pools().values()) and torch.get_num_threads() == 1
    assert _pools() == before_pools and torch.get_num_threads() == before_torch


def test_the_helpers_of_the_project_are_the_one_helper() -> None:
    """Every place that pins threads goes through :mod:`learners.threads` (identity, not a copy)."""
    from benchmark import executors
    from learners import trainer, training

    assert executors.available_cpus is training.available_cpus is trainer.available_cpus is threads.available_cpus


def _limiting_calls(path: Path) -> list[str]:
    """``line: call`` of every call of a function named like :data:`LIMITING` in ``path`` (``f(...)``,
    ``mod.f(...)``), docstrings and comments aside."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
            if name in LIMITING:
                out.append(f"{node.lineno}: {ast.unparse(f)}(...)")
    return out


def test_the_checker_sees_calls_not_mentions(tmp_path) -> None:
    src = tmp_path / "m.py"
    src.write_text('"""Mentions threadpool_limits(1) in a docstring."""\nimport torch\n'
                   "from threadpoolctl import threadpool_limits\n"
                   "# torch.set_num_threads(2)\ntorch.set_num_threads(1)\nthreadpool_limits(limits=1)\n")
    assert _limiting_calls(src) == ["5: torch.set_num_threads(...)", "6: threadpool_limits(...)"]


def test_no_module_but_the_helper_limits_threads() -> None:
    files = [f for p in PACKAGES for f in sorted((REPO / p).rglob("*.py")) if "__pycache__" not in f.parts]
    assert len(files) > 50 and HELPER in files
    assert _limiting_calls(HELPER)  # the oracle: the helper's own calls are found
    bad = {str(f.relative_to(REPO)): calls for f in files if f != HELPER and (calls := _limiting_calls(f))}
    for rel in NOT_YET:
        bad.pop(rel, None)
    assert not bad, "thread limits set outside learners/threads.py (use learners.threads.pinned / pin):\n" + "\n".join(
        f"  {rel}:{c}" for rel, calls in sorted(bad.items()) for c in calls)
