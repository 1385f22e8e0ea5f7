"""Speed figures of the learners, measured in one run (``make bench`` calls :func:`main` via benchmark.tools.perf).

1. Training throughput (windows/s, Adam + MSE, batch 512, window 16 x 24 features, synthetic standardised data) of
   CNN-TCN, TCN and the LSTMs, on the threads the trainer uses. For the TCNs two variants of the same weights:
   *plain eager*: windows gathered from a ``(N, W, F)`` array per batch, transposed, the full causal sequence
   computed and its last step taken (the straightforward implementation); *pruned* (what ``fit`` uses): inputs
   stored channels-first once, only the positions the last output depends on computed
   (:meth:`learners.tcn.TCNNet.forward_last`). The two alternate step by step on the same module.
   On a machine shared with other processes, multi-threaded timings are erratic (a thread that is descheduled
   stalls the others); ``--threads 1`` gives the stable figures.
2. Sequence mode (:mod:`learners.sequence`): training targets/s of one pass over slices against the windowed
   ``fit`` path, on 1 thread (the units' setting) and on all CPUs: the networks whose receptive field fits the
   window (the same model, ``cnn_tcn_opt`` and ``cnn_tcn_rf``), and, labelled as longer-context variants that
   ``fit`` does not use, the paper's CNN-TCN over slices with its 63-step context and an LSTM run over slices.
3. Busy machine: CNN-TCN training throughput with 1 and with all CPUs' threads, alone and beside one competing
   CPU-bound process (a spinning loop), measured back to back; the ratio quiet/busy is the collapse a unit suffers
   when the machine is shared (the benchmark's units train on 1 thread each for this reason).
4. Single-window CNN-TCN inference latency on one thread: plain eager torch call, pruned eager call, TorchScript
   (frozen) and the NumPy runtime of :mod:`learners.export`, with the largest deviation from the plain call.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch

from learners.export import export_numpy, export_torchscript
from learners.lstm import LSTMPredictor
from learners.registry import make
from learners.sequence import SLICE_TARGETS
from learners.tcn import CNNTCNPredictor, parameter_report
from learners.trainer import available_cpus, configure_threads
from learners.training import Training
from learners.windows import WindowSet


def _train_throughput(module: torch.nn.Module, x: np.ndarray, y: torch.Tensor, steps: int, batch: int = 512,
                      warmup: int = 3) -> tuple[float, float | None]:
    """Windows/s of Adam steps, (pruned path used by ``fit``, plain eager path or None).

    Plain: per-batch gather from ``(N, W, F)`` + transpose + full-sequence forward. The two variants alternate
    step by step on the same module, so a change of machine load hits both alike.
    """
    torch.manual_seed(0)
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    module.train()
    n = x.shape[0]
    xt = torch.from_numpy(np.ascontiguousarray(x.transpose(0, 2, 1)))
    xw = torch.from_numpy(x)
    gen = torch.Generator().manual_seed(0)
    has_plain = hasattr(module, "forward_plain")
    spent = {True: 0.0, False: 0.0}
    for i in range(warmup + steps):
        for plain in ((False, True) if has_plain else (False,)):
            t0 = time.perf_counter()
            idx = torch.randint(0, n, (batch,), generator=gen)
            if plain:
                out = module.forward_plain(xw[idx].transpose(1, 2))
            else:
                out = module(xt.index_select(0, idx))
            opt.zero_grad(set_to_none=True)
            loss = torch.mean((out - y.index_select(0, idx)) ** 2)
            loss.backward()
            opt.step()
            if i >= warmup:
                spent[plain] += time.perf_counter() - t0
    rate = {k: steps * batch / v if v else None for k, v in spent.items()}
    return rate[False], rate[True] if has_plain else None


def _alternating(steps: dict[str, Callable[[], int]], n: int, warmup: int) -> dict[str, float]:
    """Targets/s of each Adam-step closure (it returns its number of targets), the closures taking turns step by
    step so that a change of machine load hits all alike."""
    spent = dict.fromkeys(steps, 0.0)
    done = dict.fromkeys(steps, 0)
    for i in range(warmup + n):
        for name, step in steps.items():
            t0 = time.perf_counter()
            k = step()
            if i >= warmup:
                spent[name] += time.perf_counter() - t0
                done[name] += k
    return {name: done[name] / spent[name] for name in steps}


def _window_step(module: torch.nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 512
                 ) -> Callable[[], int]:
    """One Adam step of the windowed ``fit`` path on random windows of ``x`` (N, F, W)."""
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)

    def step() -> int:
        idx = torch.randint(0, x.shape[0], (batch,), generator=gen)
        loss = torch.mean((module(x.index_select(0, idx)) - y.index_select(0, idx)) ** 2)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return batch
    return step


def _sequence_step(module: torch.nn.Module, seq: torch.Tensor, yseq: torch.Tensor, context: int,
                   batch: int = 512, targets: int = SLICE_TARGETS, recurrent: bool = False) -> Callable[[], int]:
    """One Adam step of sequence mode: ``batch // targets`` random slices of ``context + targets`` steps of the
    long sequence ``seq`` (F, T), loss on the last ``targets`` steps (for an LSTM: its per-step outputs)."""
    opt = torch.optim.Adam(module.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    k = max(1, batch // targets)
    span = context + targets
    offsets = torch.arange(span)

    def step() -> int:
        start = torch.randint(0, seq.shape[1] - span, (k,), generator=gen)
        pos = start[:, None] + offsets  # (k, span)
        xb = seq[:, pos].transpose(0, 1)  # (k, F, span)
        yb = yseq[:, pos[:, context:]].transpose(0, 1)  # (k, n, targets)
        out = module.forward_sequence(xb)[..., context:]
        loss = torch.mean((out - yb) ** 2)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return k * targets
    return step


def sequence_mode(steps: int = 12, warmup: int = 3) -> dict[str, float]:
    """Training targets/s of sequence mode (:mod:`learners.sequence`) against the windowed ``fit`` path, all on the
    current threads, taking turns step by step; ratios against the paper CNN-TCN's pruned windowed path of this
    run. Batches of 512 targets (4 slices of 128 in sequence mode), window 16 x 24 features."""
    rng = np.random.default_rng(1)
    w, f, n = 16, 24, 6
    x = torch.from_numpy(rng.normal(size=(8192, f, w)).astype(np.float32))
    y = torch.from_numpy(rng.normal(size=(8192, n)).astype(np.float32))
    seq = torch.from_numpy(rng.normal(size=(f, 200_000)).astype(np.float32))
    yseq = torch.from_numpy(rng.normal(size=(n, 200_000)).astype(np.float32))

    def build(pred):
        torch.manual_seed(0)
        return pred._build_module(f, n)

    cnn_tcn = build(CNNTCNPredictor())
    rf = {"cnn_tcn_opt": build(make("cnn_tcn_opt")), "cnn_tcn_rf": build(make("cnn_tcn_rf"))}
    lstm = build(LSTMPredictor())
    cases: dict[str, Callable[[], int]] = {
        "cnn_tcn window (pruned, fit path)": _window_step(cnn_tcn, x, y),
        "cnn_tcn sequence, 63-step context (longer-context variant)": _sequence_step(
            build(CNNTCNPredictor()), seq, yseq, cnn_tcn.receptive_field - 1)}
    for name, module in rf.items():
        assert module.receptive_field <= w, (name, module.receptive_field)
        cases[f"{name} window (pruned, fit path)"] = _window_step(module, x, y)
        cases[f"{name} sequence (R={module.receptive_field} <= W: same model)"] = _sequence_step(
            build(make("cnn_tcn_opt")) if name == "cnn_tcn_opt" else build(make(name)), seq, yseq, w - 1)
    cases["lstm window (fit path)"] = _window_step(lstm, x, y)
    cases["lstm one pass over 143-step slices (longer-context variant)"] = _sequence_step(build(LSTMPredictor()), seq,
                                                                                    yseq, w - 1)
    rates = _alternating(cases, steps, warmup)
    base = rates["cnn_tcn window (pruned, fit path)"]
    print(f"sequence mode: training targets/s, {torch.get_num_threads()} thread(s), batch 512 targets "
          f"(x: against the paper CNN-TCN's pruned windowed fit path of this run):")
    for name, r in rates.items():
        print(f"  {name:62s} {r:8.0f}   x{r / base:.2f}")
    for name in rf:
        win = rates[f"{name} window (pruned, fit path)"]
        sq = rates[f"{name} sequence (R={rf[name].receptive_field} <= W: same model)"]
        print(f"  {name}: sequence vs its own windowed path x{sq / win:.2f}")
    keys = {k: k.split(" (")[0].replace(" ", "_").replace(",", "") for k in rates}
    return {f"seq_{keys[k]}": v for k, v in rates.items()} | {"seq_base_cnn_tcn_window": base}


def _spin(stop) -> None:  # a CPU-bound competitor
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) % 2147483648


def busy_machine(x: np.ndarray, y: torch.Tensor, steps: int = 6, warmup: int = 2) -> dict[str, float]:
    """CNN-TCN training windows/s, quiet and beside one spinning process, for 1 thread and for all CPUs."""
    import multiprocessing as mp

    out: dict[str, float] = {}
    print("busy machine: CNN-TCN training [windows/s], quiet vs one competing CPU-bound process:")
    for threads in sorted({1, available_cpus()}):
        configure_threads(threads)
        rates = {}
        for busy in (False, True):
            stop = mp.Event()
            proc = mp.get_context("fork").Process(target=_spin, args=(stop,), daemon=True) if busy else None
            if proc is not None:
                proc.start()
                time.sleep(0.3)
            try:
                torch.manual_seed(0)
                rates[busy], _ = _train_throughput(CNNTCNPredictor()._build_module(24, 6), x, y, steps=steps,
                                                   warmup=warmup)
            finally:
                if proc is not None:
                    stop.set()
                    proc.join(5)
        ratio = rates[False] / rates[True]
        out[f"busy_{threads}t_quiet"], out[f"busy_{threads}t_busy"], out[f"busy_{threads}t_ratio"] = (
            rates[False], rates[True], ratio)
        print(f"  {threads} thread(s): quiet {rates[False]:8.0f}   busy {rates[True]:8.0f}   collapse x{ratio:.2f}"
              + ("   (target <= 2)" if threads == 1 else ""))
    return out


def _latency_us(f: Callable[[], object], repeat: int = 300, rounds: int = 7) -> tuple[float, float]:
    """(median, best) over ``rounds`` of the mean time per call [us]; the best is the least disturbed by other
    processes on a shared machine."""
    f()
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(repeat):
            f()
        out.append((time.perf_counter() - t) / repeat * 1e6)
    return float(np.median(out)), float(np.min(out))


def _windows(n: int, w: int = 16, joints: int = 6, seed: int = 0) -> WindowSet:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, w, 4 * joints))
    tau = x[:, -1, 3 * joints:]
    y = 0.9 * tau + 0.1 * x[:, -2, :joints]
    return WindowSet(x=x, y=y, k_next=rng.normal(size=(n, 3 * joints)), task="forecast", tau_last=tau.copy())


def single_window_latency(repeat: int, rounds: int) -> dict[str, float]:
    """Single-window CNN-TCN inference latency on one thread (eager plain and pruned, TorchScript, NumPy), median
    and best of ``rounds`` rounds of ``repeat`` calls, and each path's deviation from the plain forward; printed and
    returned (leaves torch on one thread)."""
    torch.set_num_threads(1)
    ws = _windows(1024)
    pred = CNNTCNPredictor(training=Training(max_epochs=1, progress=False, n_threads=1)).fit(ws)
    module = pred.module_.eval()
    x1 = ws.x[:1]
    xt = torch.from_numpy(((x1 - pred.x_scaler_.mean) / pred.x_scaler_.std).astype(np.float32)
                          .transpose(0, 2, 1).copy())
    traced = export_torchscript(pred)
    fast_np = export_numpy(pred)

    def eager_plain() -> np.ndarray:  # the whole predict path, as a user would call it on one window
        with torch.no_grad():
            xs = torch.from_numpy(((x1 - pred.x_scaler_.mean) / pred.x_scaler_.std).astype(np.float32)
                                  .transpose(0, 2, 1).copy())
            return pred.y_scaler_.inverse(module.forward_plain(xs).numpy())[0]

    def eager_fast() -> np.ndarray:
        with torch.inference_mode():
            return module(xt)

    def script() -> np.ndarray:
        with torch.inference_mode():
            return traced(xt)

    def numpy_one() -> np.ndarray:
        return fast_np.predict_one(ws.x[0])

    with torch.no_grad():
        ref = module.forward_plain(xt).numpy()[0]
    dev = {"eager pruned": float(np.abs(eager_fast().numpy()[0] - ref).max()),
           "TorchScript": float(np.abs(script().numpy()[0] - ref).max()),
           "NumPy": float(np.abs(fast_np.standardised_one(ws.x[0]) - ref).max())}
    lat = {k: _latency_us(f, repeat, rounds) for k, f in (("eager plain (full sequence)", eager_plain),
                                                           ("eager pruned", eager_fast), ("TorchScript", script),
                                                           ("NumPy", numpy_one))}
    print(f"single-window CNN-TCN inference latency, 1 thread [us] (target <= 200), median / best of {rounds} rounds:")
    for k, (med, best) in lat.items():
        d = f"   max |diff| vs plain {dev[k]:.1e} (standardised)" if k in dev else ""
        print(f"  {k:28s} {med:8.1f} / {best:8.1f}{d}")
    keys = {"eager plain (full sequence)": "eager_plain", "eager pruned": "eager_pruned",
            "TorchScript": "torchscript", "NumPy": "numpy"}
    res = {f"latency_us_{keys[k]}": v[0] for k, v in lat.items()}
    res.update({f"latency_us_{keys[k]}_best": v[1] for k, v in lat.items()})
    res.update({f"max_dev_{keys[k]}": v for k, v in dev.items()})
    return res


def main(steps: int = 12, quick: bool = False, threads: int | None = None) -> dict[str, float]:
    """Print and return the learners' speed figures. ``steps``: timed training batches per model;
    ``threads``: training threads (None: all available CPUs, as ``fit``)."""
    warmup, repeat, rounds = (1, 30, 3) if quick else (3, 300, 7)
    if quick:
        steps = 1
    threads = configure_threads(threads)
    print(f"learners bench: torch {torch.__version__}, {threads} thread(s) for training, batch 512, "
          f"window 16 x 24 features (synthetic data)")
    print(parameter_report())
    res: dict[str, float] = {}
    rng = np.random.default_rng(0)
    x = rng.normal(size=(8192, 16, 24)).astype(np.float32)
    y = torch.from_numpy(rng.normal(size=(8192, 6)).astype(np.float32))
    nets = {name: make(name) for name in ("cnn_tcn", "tcn", "cnn_tcn_opt", "lstm", "mc_lstm", "cnn_lstm")}
    print("training throughput [windows/s]:")
    for name, pred in nets.items():
        torch.manual_seed(0)
        module = pred._build_module(24, 6)
        fast, plain = _train_throughput(module, x, y, steps=steps, warmup=warmup)
        res[f"train_{name}"] = fast
        if plain is not None:
            res[f"train_{name}_plain"] = plain
            print(f"  {name:12s} plain eager {plain:8.0f}   pruned (used by fit) {fast:8.0f}   x{fast / plain:.2f}")
        else:
            print(f"  {name:12s} {fast:8.0f}")

    # --- sequence mode, on 1 thread (as the benchmark's units) and on all CPUs ------------------------------------
    for t in sorted({1, threads}):
        configure_threads(t)
        res.update({f"{k}_{t}t": v for k, v in sequence_mode(steps=max(2, steps), warmup=warmup).items()})
    configure_threads(threads)

    # --- quiet vs one competing process -------------------------------------------------------------------------
    res.update(busy_machine(x, y, steps=max(2, steps // 2), warmup=warmup))

    res.update(single_window_latency(repeat, rounds))  # on one core
    torch.set_num_threads(threads)
    print(f"(CPUs available: {available_cpus()})")
    return res


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    main(a.steps, a.quick, a.threads)
