"""``make bench`` / ``python -m benchmark.tools.perf``: per-sample cost of the regressors against the naive baseline.

Measured in one run, on the same random states (CURA6 with a payload, and the UR10e when its URDF is present):

* (a) a Python loop of ``pinocchio.computeJointTorqueRegressor`` writing into an (N, n, 10n) array (the naive
  baseline of issue 2);
* (b) the batched :func:`identification.regressor.torque_regressor` (N, n, 10n);
* (c) the batched :func:`identification.regressor.observation_matrix` (N, 6n, 10n), 36x60 for six joints;
* (d) a Python loop of ``pinocchio.rnea`` (for scale);
* (b0) / (c0) the numpy fallback of (b) / (c) (what runs where no C compiler exists), on fewer samples;
* (mem) the cost of allocating and writing an output array of the size of (b) and (c) (``np.empty`` + fill): a
  floor no implementation can beat, and the reason the (c)/(b) ratio cannot fall much below the ratio of their
  output sizes (6x more bytes for the 36x60 matrix).

All cases run interleaved, ``--repeats`` times; the table gives median and minimum [us/sample], and ratios are the
median over repeats of the ratio within the same repeat (the machine is shared and noisy). Targets (issue 2):
a/b >= 4 and c/b <= 3.

Identification (``--only identification``, ``--id-samples``): rows/s of loading a CSV clip, of the regressor with
the normal-equation accumulation and of each identification variant, each with the ratio to its reference in the
same run (the row-by-row CSV parser; the QR compression of the whole regressor).

Identification at scale (``--only scale``, ``--scale-rows``, default 100k, 1M and 10M rows): rows/s and peak memory
of ``identify(method="lmi", friction="stribeck")`` (the costliest variant: a nonlinear curve fit between LMI solves)
on simulated samples of the 7-joint arm, each size in a fresh process (peak RSS of that process, its ``ru_maxrss``:
interpreter, imports, the input arrays and what identify allocates), with the reference (the curve fitted on every
sample, ``stribeck_max_samples=None``) in the same run up to ``--scale-reference-rows`` rows. The inputs are held
in memory (``4 x 8 n`` bytes per sample), and so is one torque array of the re-identification (``8 n``); everything
else is bounded by the chunk and the Stribeck subsample, so the peak is that plus a constant.

Then the learners' benchmark (:mod:`benchmark.tools.learners_bench`) runs in a separate section.

``--only executors [--profile quick]`` runs a profile under the ``serial`` and the ``local`` executor back to back
(fresh output folders, no cache) and prints both wall times and the speed-up (``make bench`` skips it: the paper
profile takes most of an hour per executor).
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin

from benchmark.data.ur10e import default_root
from identification import _fast
from identification import regressor as reg
from identification.cura6 import cura6
from identification.robot import RobotModel
from identification.urdf import from_urdf

logger = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[1]
UR10E_URDF = default_root() / "ur10e.urdf"
TARGET_LOOP_OVER_BATCHED = 4.0  # a/b >= 4
TARGET_OBS_OVER_TORQUE = 3.0  # c/b <= 3


@contextmanager
def numpy_only():
    """Temporarily disable the compiled kernel (``TORQUEBENCH_NO_C=1``)."""
    old = os.environ.get("TORQUEBENCH_NO_C")
    os.environ["TORQUEBENCH_NO_C"] = "1"
    try:
        yield
    finally:
        if old is None:
            del os.environ["TORQUEBENCH_NO_C"]
        else:
            os.environ["TORQUEBENCH_NO_C"] = old


def random_states(robot: RobotModel, n_samples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform random states within the joint bounds: q [rad] (clipped to +-pi), qd [rad/s], qdd [rad/s^2].

    The bounds are :meth:`identification.robot.RobotModel.state_bounds` (as for
    :func:`identification.base.random_states`): the robot's limits where specified (the same states as before for
    those), documented finite defaults where a URDF leaves a limit unspecified (zero, read as infinite), which would
    otherwise make every state infinite.
    """
    rng = np.random.default_rng(seed)
    q_lo, q_hi, qd_scale, qdd_scale = robot.state_bounds()
    lo, hi = np.maximum(q_lo, -np.pi), np.minimum(q_hi, np.pi)
    q = rng.uniform(lo, hi, (n_samples, robot.n))
    qd = rng.uniform(-qd_scale, qd_scale, (n_samples, robot.n))
    qdd = rng.uniform(-qdd_scale, qdd_scale, (n_samples, robot.n))
    return q, qd, qdd


def cases(robot: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, n_fallback: int
          ) -> dict[str, tuple[Callable[[], object], int]]:
    """Name -> (callable, number of samples it processes)."""
    model = robot.model
    data = model.createData()
    n, p = robot.n, 10 * robot.n
    n_s = q.shape[0]

    def pin_loop() -> np.ndarray:
        out = np.empty((n_s, n, p))
        for k in range(n_s):
            out[k] = pin.computeJointTorqueRegressor(model, data, q[k], qd[k], qdd[k])
        return out

    def rnea_loop() -> np.ndarray:
        out = np.empty((n_s, n))
        for k in range(n_s):
            out[k] = pin.rnea(model, data, q[k], qd[k], qdd[k])
        return out

    def fill(shape: tuple[int, ...]) -> Callable[[], np.ndarray]:
        def run() -> np.ndarray:
            out = np.empty(shape)
            out.fill(1.0)
            return out
        return run

    qf, qdf, qddf = q[:n_fallback], qd[:n_fallback], qdd[:n_fallback]

    def torque_numpy() -> np.ndarray:
        with numpy_only():
            return reg.torque_regressor(robot, qf, qdf, qddf)

    def obs_numpy() -> np.ndarray:
        with numpy_only():
            return reg.observation_matrix(robot, qf, qdf, qddf)

    return {
        "a": (pin_loop, n_s),
        "b": (lambda: reg.torque_regressor(robot, q, qd, qdd), n_s),
        "c": (lambda: reg.observation_matrix(robot, q, qd, qdd), n_s),
        "d": (rnea_loop, n_s),
        "b0": (torque_numpy, n_fallback),
        "c0": (obs_numpy, n_fallback),
        "mem_b": (fill((n_s, n, p)), n_s),
        "mem_c": (fill((n_s, 6 * n, p)), n_s),
    }


LABELS = {
    "a": "(a) loop of pin.computeJointTorqueRegressor",
    "b": "(b) batched torque_regressor",
    "c": "(c) batched observation_matrix",
    "d": "(d) loop of pin.rnea",
    "b0": "(b0) torque_regressor, numpy fallback",
    "c0": "(c0) observation_matrix, numpy fallback",
    "mem_b": "(mem) empty+fill, size of (b)",
    "mem_c": "(mem) empty+fill, size of (c)",
}


def measure(robot: RobotModel, n_samples: int, repeats: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Per-sample times [us], shape (repeats,), per case; all cases interleaved within each repeat."""
    q, qd, qdd = random_states(robot, n_samples, seed)
    table = cases(robot, q, qd, qdd, n_fallback=max(1, min(n_samples, 2000)))
    for fn, _ in table.values():  # warm-up: builds the kernel, touches the code paths
        fn()
    times = {name: np.empty(repeats) for name in table}
    for r in range(repeats):
        for name, (fn, count) in table.items():
            gc.collect()
            t0 = time.perf_counter()
            out = fn()
            times[name][r] = (time.perf_counter() - t0) / count * 1e6
            del out
    return times


def report(name: str, robot: RobotModel, times: dict[str, np.ndarray], n_samples: int) -> list[str]:
    n = robot.n
    lines = [f"--- {name}: n = {n} joints, N = {n_samples} states, {len(times['a'])} repeats "
             f"(obs {6 * n}x{10 * n}) ---",
             f"{'case':<46} {'median':>9} {'min':>9}  [us/sample]"]
    for key, label in LABELS.items():
        lines.append(f"{label:<46} {np.median(times[key]):9.3f} {np.min(times[key]):9.3f}")

    def ratio(x: str, y: str) -> float:
        return float(np.median(times[x] / times[y]))

    ab, cb = ratio("a", "b"), ratio("c", "b")
    ok_ab = "met" if ab >= TARGET_LOOP_OVER_BATCHED else "NOT met"
    ok_cb = "met" if cb <= TARGET_OBS_OVER_TORQUE else "NOT met"
    lines += [
        f"a/b  naive loop / batched torque regressor   = {ab:6.2f}   (target >= {TARGET_LOOP_OVER_BATCHED:g}: {ok_ab})",
        f"c/b  batched 36x60 / batched torque regressor = {cb:6.2f}   (target <= {TARGET_OBS_OVER_TORQUE:g}: {ok_cb})",
        f"     output-memory floor ratio mem(c)/mem(b)  = {ratio('mem_c', 'mem_b'):6.2f}   "
        f"(c over its floor: {ratio('c', 'mem_c'):.2f}x, b over its floor: {ratio('b', 'mem_b'):.2f}x)",
        f"a/d  regressor loop / rnea loop               = {ratio('a', 'd'):6.2f}",
        f"b0/b numpy fallback / compiled torque         = {ratio('b0', 'b'):6.2f}",
    ]
    return lines


def regressor_section(n_samples: int, repeats: int) -> None:
    lib = _fast.kernel()
    backend = (f"compiled C kernel (cache: {_fast.cache_dir()})" if lib is not None
               else f"numpy fallback ({_fast.unavailable_reason()})")
    print("== regressor cost per sample ==")
    print(f"backend of (b), (c): {backend}; numpy {np.__version__}, pinocchio {pin.__version__}")
    robots: list[tuple[str, RobotModel]] = [("CURA6 + 2 kg payload", cura6(payload=2.0))]
    if UR10E_URDF.is_file():
        robots.append(("UR10e (URDF)", from_urdf(UR10E_URDF)))
    else:
        print(f"(UR10e skipped: {UR10E_URDF} not found)")
    for name, robot in robots:
        times = measure(robot, n_samples, repeats)
        print("\n".join(report(name, robot, times, n_samples)))
        print()


def _identification_clip(path: Path, n_samples: int, seed: int = 0):
    """A simulated clip of ``n_samples`` at 50 Hz of the example folder's built-in 7-joint arm (20 s Fourier
    segments, :mod:`benchmark.example_folder`) written to ``path`` (CSV); returns the robot."""
    from benchmark import example_folder as ef
    from identification.identify import perturbed_robot

    robot = ef.builtin_arm()
    truth = perturbed_robot(robot, seed=seed)
    rng = np.random.default_rng([seed, 5])
    seg, parts, names = int(20 * ef.RATE_HZ), [], []
    for k in range(0, n_samples, seg):
        m = min(seg, n_samples - k)
        cols = ef.simulate(truth, ef.ClipPlan(f"s{k}", "identification", 50.0, 0.0, m / ef.RATE_HZ, 5, 0.7), rng)
        cols["t"] = cols["t"] + k / ef.RATE_HZ
        parts.append(np.column_stack(list(cols.values())))
        names = list(cols)
    np.savetxt(path, np.concatenate(parts), delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    return robot


def identification_section(n_samples: int) -> None:
    """Rows/s of the identification stages, each against its reference measured in the same run: load (pyarrow CSV
    reader vs the row-by-row parser, same validation), regressor (normal equations vs the QR compression) and each
    variant's identification (normal equations vs ``accumulation="qr"``, accumulation included)."""
    import tempfile

    from benchmark.clip_identification import VARIANTS, acceleration_of
    from benchmark.data import generic
    from identification.friction import friction_model
    from identification.identify import Layout, SampleCache, accumulate, identify
    from identification.normal_equations import accumulate_normal

    print(f"== identification: {n_samples} samples of a 7-joint arm, rows/s (reference measured in the same run) ==")
    rows: list[tuple[str, float, float]] = []

    def timed(fn: Callable[[], object], repeats: int = 2) -> tuple[float, object]:
        """Shortest of ``repeats`` calls [s] (the first warms imports, caches and the solver) and the result."""
        best, out = np.inf, None
        for _ in range(repeats):
            gc.collect()
            t0 = time.perf_counter()
            out = fn()
            best = min(best, time.perf_counter() - t0)
        return best, out

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "clip.csv"
        robot = _identification_clip(path, n_samples)
        t_new, (clip, _) = timed(lambda: generic.load_table(path, robot))
        fast = generic._read_csv_fast
        generic._read_csv_fast = lambda p: None
        try:
            t_ref, _ = timed(lambda: generic.load_table(path, robot))
        finally:
            generic._read_csv_fast = fast
        rows.append(("load (CSV + validation)", n_samples / t_new, n_samples / t_ref))
    qdd, _ = acceleration_of(clip, cutoff_hz=5.0)
    data = (clip.q, clip.qd, qdd, clip.tau)
    layout = Layout(robot.n, friction_model("viscous_coulomb")[0], False, 0.01)
    t_new, _ = timed(lambda: accumulate_normal(robot, layout, *data))
    t_ref, _ = timed(lambda: accumulate(robot, layout, *data))
    rows.append(("regressor + accumulation", n_samples / t_new, n_samples / t_ref))
    for label, method, fric in VARIANTS:
        t_new, _ = timed(lambda m=method, f=fric: identify(robot, *data, method=m, friction=f, cache=SampleCache()))
        t_ref, _ = timed(lambda m=method, f=fric: identify(robot, *data, method=m, friction=f, accumulation="qr"))
        rows.append((f"identify {label}", n_samples / t_new, n_samples / t_ref))
    print(f"{'stage':<40} {'rows/s':>10} {'reference':>10} {'ratio':>7}")
    for name, new, ref in rows:
        print(f"{name:<40} {new:10.0f} {ref:10.0f} {new / ref:7.1f}")
    print("(identify: one variant alone, its normal equations accumulated anew; `python -m benchmark identify` "
          "shares them between the variants of a run)")
    print()


#: Stribeck truth of the scale section's simulated arm, per joint: fc [Nm], fs [Nm], vs [rad/s], fv [Nm s/rad], fo [Nm]
SCALE_STRIBECK = np.column_stack([[1.0, 1.0, 0.8, 0.8, 0.25, 0.25, 0.2], [1.5, 1.5, 1.2, 1.2, 0.4, 0.4, 0.3],
                                  [0.1] * 7, [0.8, 0.8, 0.6, 0.6, 0.15, 0.15, 0.1],
                                  [0.1, -0.1, 0.05, 0.0, 0.02, -0.02, 0.01]])
SCALE_ROWS = (100_000, 1_000_000, 10_000_000)
SCALE_REFERENCE_ROWS = 1_000_000  # the all-sample reference is run up to this size (at 10M it takes minutes)


def scale_samples(n_samples: int, seed: int = 0
                  ) -> tuple[RobotModel, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(robot, q [rad], qd [rad/s], qdd [rad/s^2], tau [Nm])``, (N, 7) each: the example folder's 7-joint arm on
    20 s random Fourier segments at 50 Hz (70 % speed), torque of a perturbed truth + Stribeck friction
    (:data:`SCALE_STRIBECK`) + noise (0.4 % of the effort limits). Built segment by segment into the output arrays,
    so that generating adds no large temporaries to the peak memory."""
    from benchmark import example_folder as ef
    from identification.friction import stribeck_torque
    from identification.identify import perturbed_robot

    robot = ef.builtin_arm()
    truth = perturbed_robot(robot, seed=seed)
    rng = np.random.default_rng([seed, 5])
    seg = int(20 * ef.RATE_HZ)
    t = np.arange(seg) / ef.RATE_HZ
    q, qd, qdd, tau = (np.empty((n_samples, robot.n)) for _ in range(4))
    noise = ef.TORQUE_NOISE * np.asarray(truth.tau_max, dtype=float)
    for k in range(0, n_samples, seg):
        m = min(seg, n_samples - k)
        a, b, c = (x[:m] for x in ef.fourier_trajectory(truth, t, 70.0, 5, 0.7, rng))
        q[k:k + m], qd[k:k + m], qdd[k:k + m] = a, b, c
        tau[k:k + m] = truth.rnea(a, b, c) + stribeck_torque(b, SCALE_STRIBECK) + noise * rng.normal(size=a.shape)
    return robot, q, qd, qdd, tau


def _maxrss_mb() -> float:
    """Peak resident set size of this process [MB] (``ru_maxrss``, KiB on Linux)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def scale_worker(n_samples: int, reference: bool) -> dict:
    """One size of the scale section, in this (fresh) process: wall [s] and peak RSS [MB] of one ``identify``."""
    from threadpoolctl import threadpool_limits

    from identification.identify import identify

    robot, q, qd, qdd, tau = scale_samples(n_samples)
    import cvxpy  # noqa: F401  (imported by the LMI anyway: its memory is not the identification's)

    gc.collect()
    before = _maxrss_mb()
    kw = {"stribeck_max_samples": None} if reference else {}
    with threadpool_limits(limits=1, user_api="blas"):  # as every command runs (benchmark.cli.blas_pinned)
        t0 = time.perf_counter()
        model = identify(robot, q, qd, qdd, tau, method="lmi", friction="stribeck", **kw)
        wall = time.perf_counter() - t0
    return {"rows": n_samples, "reference": reference, "wall_s": wall, "peak_mb": _maxrss_mb(), "before_mb": before,
            "inputs_mb": 4 * q.nbytes / 1e6, "rms": model.residual_rms.tolist()}


def scale_section(rows: Sequence[int], reference_rows: int) -> list[str]:
    """Rows/s and peak memory of the Stribeck LMI identification per size, each run in a fresh process (and its
    all-sample reference up to ``reference_rows``); returns the printed lines."""
    import json
    import subprocess

    from identification.friction import STRIBECK_MAX_SAMPLES

    lines = [f"== identification at scale: identify(method='lmi', friction='stribeck') on N rows x 7 joints, one "
             f"process per run (Stribeck curve on <= {STRIBECK_MAX_SAMPLES} rows; reference: on all rows) ==",
             f"{'rows':>10} {'run':<10} {'wall [s]':>9} {'rows/s':>9} {'peak RSS [MB]':>14} {'before [MB]':>12} "
             f"{'inputs [MB]':>12}"]
    print("\n".join(lines), flush=True)
    for n_rows in rows:
        got: dict[bool, dict] = {}
        for reference in ((False, True) if n_rows <= reference_rows else (False,)):
            name = "reference" if reference else "default"
            cmd = [sys.executable, "-m", "benchmark.tools.perf", "--scale-worker", str(n_rows)]
            proc = subprocess.run(cmd + (["--scale-reference"] if reference else []), capture_output=True,
                                  text=True, cwd=REPO.parent)
            out = [ln for ln in proc.stdout.splitlines() if ln.startswith("SCALE ")]
            if proc.returncode != 0 or not out:
                why = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                line = f"{n_rows:>10} {name:<10} failed (exit {proc.returncode}): {why}"
            else:
                r = got[reference] = json.loads(out[-1][len("SCALE "):])
                line = (f"{n_rows:>10} {name:<10} {r['wall_s']:9.2f} {n_rows / r['wall_s']:9.0f} "
                        f"{r['peak_mb']:14.0f} {r['before_mb']:12.0f} {r['inputs_mb']:12.0f}")
            print(line, flush=True)
            lines.append(line)
        if len(got) == 2:
            new, ref = got[False], got[True]
            d_rms = max(abs(a / b - 1.0) for a, b in zip(new["rms"], ref["rms"]))
            above = (new["peak_mb"] - new["before_mb"]) / max(ref["peak_mb"] - ref["before_mb"], 1e-9)
            line = (f"{'':>10} {'ratio':<10} {new['wall_s'] / ref['wall_s']:9.2f} {'':>9} "
                    f"{new['peak_mb'] / ref['peak_mb']:14.2f}  (default / reference; peak above 'before' "
                    f"x{above:.2f}; residual RMS changed by <= {d_rms:.1e} relative)")
            print(line, flush=True)
            lines.append(line)
    note = ("(peak RSS of the whole process; 'before': after imports and the inputs. What bounds it: the inputs, "
            "4 x 8 x 7 = 224 B/row, held in memory, plus the re-identification torque, 56 B/row; the rest is the "
            "regressor chunk and the Stribeck subsample, constant in N)")
    print(note)
    lines.append(note)
    print()
    return lines


def learners_section() -> None:
    from benchmark.tools.learners_bench import main

    print("== learners ==")
    main()


def executors_section(profile: str) -> None:
    import tempfile

    from benchmark import config
    from benchmark.experiment import Runner

    print(f"== executors: profile {profile!r}, serial then local, back to back ==")
    walls = {}
    for ex in ("serial", "local"):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            Runner(config.load(profile), Path(tmp), resume=False, executor=ex).run()
            walls[ex] = time.perf_counter() - t0
        print(f"  {ex:<8} {walls[ex]:8.1f} s")
    print(f"  local speed-up over serial: x{walls['serial'] / walls['local']:.2f} ({os.cpu_count()} CPUs)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmark.tools.perf", description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["regressor", "identification", "scale", "learners", "executors"],
                    default=None, help="run one section only")
    ap.add_argument("--profile", default="quick", help="profile of the executors section (default quick)")
    ap.add_argument("-n", "--samples", type=int, default=10000, help="random states per robot (default 10000)")
    ap.add_argument("--repeats", type=int, default=7, help="timed repeats per case (default 7)")
    ap.add_argument("--id-samples", type=int, default=20000,
                    help="samples of the identification section (default 20000)")
    ap.add_argument("--scale-rows", default=",".join(str(r) for r in SCALE_ROWS),
                    help="comma-separated sizes [rows] of the scale section (default 100000,1000000,10000000)")
    ap.add_argument("--scale-reference-rows", type=int, default=SCALE_REFERENCE_ROWS,
                    help="run the all-sample reference up to this size (default 1000000)")
    ap.add_argument("--scale-worker", type=int, default=None, help=argparse.SUPPRESS)  # one size, in a child
    ap.add_argument("--scale-reference", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scale_worker is not None:
        import json

        print("SCALE " + json.dumps(scale_worker(args.scale_worker, args.scale_reference)), flush=True)
        return 0
    try:
        scale_rows = [int(r) for r in args.scale_rows.split(",") if r.strip()]
    except ValueError:
        ap.error(f"--scale-rows must be comma-separated integers, got {args.scale_rows!r}")
    if any(r < 1000 for r in scale_rows):
        ap.error("--scale-rows must be >= 1000 each")
    if args.samples < 1 or args.repeats < 1 or args.id_samples < 1000:
        ap.error("--samples and --repeats must be >= 1, --id-samples >= 1000")
    if args.only in (None, "regressor"):
        regressor_section(args.samples, args.repeats)
    if args.only in (None, "identification"):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):  # as every command runs (benchmark.cli.blas_pinned)
            identification_section(args.id_samples)
    if args.only in (None, "scale"):
        scale_section(scale_rows, args.scale_reference_rows)
    if args.only in (None, "learners"):
        learners_section()
    if args.only == "executors":
        executors_section(args.profile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
