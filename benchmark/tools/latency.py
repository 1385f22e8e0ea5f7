"""``python -m benchmark.tools.latency``: controller-rate cost of one prediction, per registered predictor.

For every name of :data:`learners.registry.REGISTRY` (fitted for 1 epoch / a small identification budget on a small
simulated CURA6 twin: weights do not change the cost, the architecture does, so every architecture keeps its
registry size), on its task (the forecast where it supports it, else its first task), window 16, one thread
(BLAS and torch), measured in the same run and interleaved in short chunks so that a change of the machine's load
hits all runtimes of a predictor alike:

* ``stream``: the streaming runtime of :func:`learners.streaming.streaming` (one new sample per call, the ring
  buffer included; ``kind`` says which runtime);
* ``predict``: the baseline, the predictor's batch ``predict`` on a one-window :class:`~learners.windows.WindowSet`;
* ``numpy``: the existing NumPy single-window runtime (:class:`learners.export.NumpyTCN`) where it exists.

Latencies are per call [us], p50 / p99 of the individual calls (``time.perf_counter`` around each call). The
NumPy runtimes (``stream`` of every kind but the adapter, and ``numpy``) get ``--calls`` calls (default 10,000);
the torch / identified-model paths (``predict``, and ``stream`` of the adapter kind, which calls ``predict``)
take 0.4-6 ms per call here, so they get as many calls as fit in ``--budget`` seconds (at least 200): the ``calls``
columns say how many. Ratios are ``baseline p50 / stream p50`` of this run. ``rel`` is the largest
``|stream - predict|`` over the test clip relative to ``max(1 Nm, max |predict|)``; for the NumPy network runtimes
also against the same network evaluated in float64 (``f64``) and, for scale, the float32 ``predict``'s own
distance to it (``pred-f64``): the float32 runtimes differ from ``predict`` by float32 rounding, of either. The
machine's load (``os.getloadavg``) is printed before and after: on a shared machine, compare ratios, not absolute
numbers.

:func:`latency_rows` returns the rows (``name, p50_us, p99_us, kind`` first) for a report's "cost per prediction"
table. ``--quick``: 1,000 calls, a 0.3 s budget, a smoke test.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

#: window length of the timed predictors (the paper's)
WINDOW = 16
#: fit budget: 1 epoch for the networks, small identification / kernel budgets for the others (fit-only options;
#: the options that set a predictor's size, e.g. inducing points or random features, keep their defaults)
FIT_OPTIONS = {"max_epochs": 1, "progress": False, "n_threads": 1, "max_samples": 2000, "hyper_samples": 200,
               "iterations": 3, "max_fit_samples": 2000}
MIN_CALLS = 200


@dataclass
class LatencyRow:
    """One predictor's cost per prediction [us] (one thread): its streaming runtime (``p50_us``, ``p99_us``,
    ``kind``) and the baselines of the same run (None where there is none)."""

    name: str
    p50_us: float
    p99_us: float
    kind: str
    task: str
    calls: int
    predict_p50_us: float
    predict_p99_us: float
    predict_calls: int
    numpy_p50_us: float | None = None
    numpy_p99_us: float | None = None
    numpy_calls: int | None = None
    max_rel_diff: float | None = None
    max_rel_f64: float | None = None
    predict_rel_f64: float | None = None
    error: str | None = None

    @property
    def ratio_predict(self) -> float:
        """How many times faster the streaming runtime is than the one-window ``predict`` (p50)."""
        return self.predict_p50_us / self.p50_us

    @property
    def ratio_numpy(self) -> float | None:
        """How many times faster than the existing NumPy single-window runtime (p50), where there is one."""
        return None if self.numpy_p50_us is None else self.numpy_p50_us / self.p50_us

    def as_dict(self) -> dict:
        return asdict(self)


def _task(name: str) -> str:
    from learners.registry import TASKS_OF

    return "forecast" if "forecast" in TASKS_OF[name] else TASKS_OF[name][0]


def _data(tasks: Sequence[str], seed: int = 0) -> dict:
    """task -> (train, val, test) windows of a small simulated CURA6 twin (one clip each)."""
    from benchmark.data.twin import make_twin, small_config
    from benchmark.data.windows import make_windows

    clips = make_twin(small_config(n_train=2, n_test=1, train_samples=400, test_samples=(300, 300), seed=seed))
    train = [c for c in clips if c.meta.role == "train"]
    test = [c for c in clips if c.meta.role == "test"]
    return {t: (make_windows(train[:1], WINDOW, t), make_windows(train[1:], WINDOW, t), make_windows(test, WINDOW, t))
            for t in tasks}


def _predict_f64(pred, ws) -> np.ndarray | None:
    """The fitted network evaluated in float64 on ``ws`` [Nm] (a reference for float32 runtimes); None for a
    predictor that is not one plain network."""
    import copy

    import torch

    from learners.trainer import NetworkPredictor

    if not isinstance(pred, NetworkPredictor) or type(pred)._offset is not NetworkPredictor._offset:
        return None
    module = copy.deepcopy(pred.module_).double().eval()
    x = (np.asarray(ws.x, dtype=np.float64) - pred.x_scaler_.mean) / pred.x_scaler_.std
    with torch.no_grad():
        z = module(torch.from_numpy(np.ascontiguousarray(x.transpose(0, 2, 1)))).numpy()
    return pred.y_scaler_.inverse(z) + pred._offset(ws)


def _fit(name: str, train, val, robot):
    from learners.registry import REGISTRY, make, option_names

    valid = set(option_names(name))
    kw = {k: v for k, v in FIT_OPTIONS.items() if k in valid}
    if REGISTRY[name][0].needs_robot:
        kw["robot"] = robot
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make(name, **kw).fit(train, val)


def _samples(ws) -> np.ndarray:
    """The sample sequence (T, F) whose sliding windows are ``ws`` (the windows of one clip, consecutive)."""
    return np.concatenate([ws.x[0], ws.x[1:, -1]], axis=0).astype(np.float64)


def _one_windows(ws, count: int = 64) -> list:
    from learners.windows import WindowSet

    out = []
    for b in range(min(count, len(ws))):
        tl = None if ws.tau_last is None else ws.tau_last[b:b + 1]
        out.append(WindowSet(x=ws.x[b:b + 1], y=ws.y[b:b + 1], k_next=ws.k_next[b:b + 1], task=ws.task,
                             tau_last=tl))
    return out


def _cycle(f: Callable, items: Sequence) -> Callable[[], object]:
    state = {"i": 0}
    n = len(items)

    def call() -> object:
        i = state["i"]
        state["i"] = i + 1 if i + 1 < n else 0
        return f(items[i])
    return call


def measure(funcs: dict[str, Callable[[], object]], calls: dict[str, int | None], budget_s: float,
            min_calls: int = MIN_CALLS, chunk_s: float = 0.05) -> dict[str, np.ndarray]:
    """Per-call times [us] of each zero-argument callable, interleaved in chunks of ~``chunk_s`` seconds.

    ``calls[k]``: the number of calls of ``k``, or None: as many as fit in ``budget_s`` (at least ``min_calls``)."""
    pc = time.perf_counter
    est = {}
    for k, f in funcs.items():  # warm-up and a cost estimate
        for _ in range(3):
            f()
        t0 = pc()
        for _ in range(5):
            f()
        est[k] = max((pc() - t0) / 5, 1e-7)
    target = {k: calls[k] if calls.get(k) else max(min_calls, int(budget_s / est[k])) for k in funcs}
    chunk = {k: max(1, min(target[k], int(chunk_s / est[k]))) for k in funcs}
    times = {k: np.empty(target[k]) for k in funcs}
    done = dict.fromkeys(funcs, 0)
    gc.collect()
    while any(done[k] < target[k] for k in funcs):
        for k, f in funcs.items():
            n = min(chunk[k], target[k] - done[k])
            buf, i0 = times[k], done[k]
            for i in range(i0, i0 + n):
                t0 = pc()
                f()
                buf[i] = pc() - t0
            done[k] += n
    return {k: v * 1e6 for k, v in times.items()}


def _pct(t: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(t, 50)), float(np.percentile(t, 99))


def latency_rows(names: Sequence[str] | None = None, calls: int = 10_000, budget_s: float = 1.0,
                 quick: bool = False, progress: Callable[[str], None] | None = None) -> list[LatencyRow]:
    """Fit, check and time every registered predictor (or ``names``); one :class:`LatencyRow` each.

    Runs with BLAS and torch on one thread (restored afterwards). ``calls``: calls of the NumPy runtimes;
    ``budget_s``: seconds per torch / identified-model runtime; ``quick``: 1,000 calls and 0.3 s."""
    import torch
    from threadpoolctl import threadpool_limits

    from identification.cura6 import cura6
    from learners.export import NumpyTCN
    from learners.registry import REGISTRY
    from learners.streaming import streaming

    if quick:
        calls, budget_s = min(calls, 1000), min(budget_s, 0.3)
    names = list(REGISTRY) if names is None else list(names)
    unknown = [n for n in names if n not in REGISTRY]
    if unknown:
        raise ValueError(f"unknown predictor(s) {unknown}; valid: {', '.join(REGISTRY)}")
    data = _data(sorted({_task(n) for n in names}))
    robot = cura6()
    rows: list[LatencyRow] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            for name in names:
                task = _task(name)
                train, val, test = data[task]
                try:
                    rows.append(_one(name, task, train, val, test, robot, calls, budget_s, streaming, NumpyTCN))
                except Exception as e:  # one predictor failing to fit or run is a row, not the end of the table
                    rows.append(LatencyRow(name, float("nan"), float("nan"), "error", task, 0, float("nan"),
                                           float("nan"), 0, error=f"{type(e).__name__}: {e}"))
                if progress is not None:
                    progress(format_row(rows[-1]))
    finally:
        torch.set_num_threads(threads)
    return rows


def _one(name, task, train, val, test, robot, calls, budget_s, streaming, numpy_cls) -> LatencyRow:
    pred = _fit(name, train, val, robot)
    st = streaming(pred)
    samples = _samples(test)
    # equality over the test clip (the stream starts afresh; outputs from the first full window on)
    st.reset()
    out = st.run(samples)[WINDOW - 1:]
    ref = pred.predict(test)
    scale = max(1.0, float(np.abs(ref).max()))
    rel = float(np.abs(out - ref).max() / scale)
    numpy_rt = ref64 = None
    if st.kind in ("exact-stream", "window-numpy", "numpy-window"):
        ref64 = _predict_f64(pred, test)
        try:
            numpy_rt = numpy_cls(pred)
        except ValueError:
            numpy_rt = None
    st.reset()
    for s in samples[:WINDOW]:  # a full window, so every timed call computes
        st.step(s)
    funcs: dict[str, Callable[[], object]] = {"stream": _cycle(st.step, samples[WINDOW:])}
    ones = _one_windows(test)
    funcs["predict"] = _cycle(pred.predict, ones)
    if numpy_rt is not None:
        funcs["numpy"] = _cycle(numpy_rt.predict_one, [w.x[0] for w in ones])
    fixed = {"stream": None if st.kind == "adapter" else calls, "predict": None, "numpy": calls}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = measure(funcs, fixed, budget_s)
    p50, p99 = _pct(t["stream"])
    q50, q99 = _pct(t["predict"])
    row = LatencyRow(name, p50, p99, st.kind, task, t["stream"].size, q50, q99, t["predict"].size,
                     max_rel_diff=rel)
    if ref64 is not None:
        row.max_rel_f64 = float(np.abs(out - ref64).max() / scale)
        row.predict_rel_f64 = float(np.abs(ref - ref64).max() / scale)
    if "numpy" in t:
        row.numpy_p50_us, row.numpy_p99_us = _pct(t["numpy"])
        row.numpy_calls = t["numpy"].size
    return row


HEADER = (f"{'predictor':22s} {'runtime':13s} {'calls':>6s} {'p50':>8s} {'p99':>8s} | {'predict p50':>11s} "
          f"{'p99':>8s} {'calls':>6s} {'x':>6s} | {'NumPy p50':>9s} {'p99':>8s} {'x':>5s} | {'rel':>7s} {'f64':>7s} "
          f"{'pred-f64':>8s}")


def format_row(r: LatencyRow) -> str:
    """One table line (latencies [us]; ``x``: baseline p50 / stream p50)."""
    if r.error is not None:
        return f"{r.name:22s} {'error':13s} {r.error}"
    num = (f"{r.numpy_p50_us:9.1f} {r.numpy_p99_us:8.1f} {r.ratio_numpy:5.2f}" if r.numpy_p50_us is not None
           else f"{'-':>9s} {'-':>8s} {'-':>5s}")
    f64 = (f"{r.max_rel_f64:7.1e} {r.predict_rel_f64:8.1e}" if r.max_rel_f64 is not None
           else f"{'-':>7s} {'-':>8s}")
    return (f"{r.name:22s} {r.kind:13s} {r.calls:6d} {r.p50_us:8.1f} {r.p99_us:8.1f} | {r.predict_p50_us:11.1f} "
            f"{r.predict_p99_us:8.1f} {r.predict_calls:6d} {r.ratio_predict:6.1f} | {num} | {r.max_rel_diff:7.1e} "
            f"{f64}")


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} / {b:.2f} / {c:.2f} (1 / 5 / 15 min) on {os.cpu_count()} CPUs"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmark.tools.latency", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1,000 calls, a 0.3 s budget: a smoke test")
    ap.add_argument("--calls", type=int, default=10_000, help="calls of each NumPy runtime (default 10,000)")
    ap.add_argument("--budget", type=float, default=1.0,
                    help="seconds per torch / identified-model runtime of a predictor (default 1.0)")
    ap.add_argument("--names", nargs="*", default=None, help="registered names (default: all)")
    args = ap.parse_args(argv)
    if args.calls < 1 or args.budget <= 0:
        ap.error("--calls must be >= 1 and --budget > 0")
    import numpy
    import torch

    t0 = time.perf_counter()
    print(f"== cost per prediction: one new sample per call, window {WINDOW}, one thread [us] ==")
    print(f"numpy {numpy.__version__}, torch {torch.__version__}; before: {_load()}")
    print(HEADER)
    latency_rows(args.names, args.calls, args.budget, args.quick, progress=print)
    print(f"after: {_load()}; {time.perf_counter() - t0:.0f} s")
    print("runtime: exact-stream = per-layer caches, newest step only; window-numpy = window ring + single-window "
          "NumPy forward; exact-linear = one product; numpy-window = ring + learners.export.NumpyTCN; adapter = "
          "ring + the predictor's predict. x = baseline p50 / runtime p50 (same run). rel = max |stream - "
          "predict| / max(1 Nm, max |predict|) over the test clip; f64: the same against the network in float64; "
          "pred-f64: the float32 predict against it.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
