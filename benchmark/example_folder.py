"""``python -m benchmark example-folder OUT``: write an example dataset folder for a 7-joint arm (SIMULATED).

The folder is what :class:`benchmark.datasets.folder.FolderDataset` reads (``docs/datasets.md``): the robot's URDF,
one CSV (or Parquet) file per clip in the generic schema and a ``dataset.json`` manifest. It takes about a second
and is small enough for the tests to run the whole benchmark on it.

* **Robot**: the Franka Emika Panda URDF that the ``example-robot-data`` package ships (``panda.urdf``, copied as
  published), its two prismatic finger joints locked closed by the manifest's ``robot.lock_joints``. Without that
  package: a 7-joint arm built in code from a modified-DH table (:func:`builtin_arm`) and written with
  :meth:`identification.robot.RobotModel.to_urdf`.
* **Truth** (never seen by the benchmark): the URDF's inertias perturbed as the CURA6 twin's are
  (:func:`identification.identify.perturbed_robot`: masses +-15 %, COM +-2 cm, inertias +-25 %), viscous + Coulomb
  friction :data:`VISCOUS` [Nm s/rad] and :data:`COULOMB` [Nm] per joint (the URDF's prior is 0.003 Nm s/rad, no
  Coulomb), the clip's load [kg] as a box at the flange (:class:`identification.robot.Payload`).
* **Motion**: per clip a random periodic Fourier trajectory around the middle of the joint ranges, its amplitude
  set so that the fastest joint reaches the clip's speed label [% of its velocity limit] (position amplitude at
  most ``fill`` of the half range). Torque = ``pin.rnea`` of the truth (:meth:`RobotModel.rnea`) with the analytic
  acceleration + friction; measured torque adds Gaussian noise :data:`TORQUE_NOISE` x the joint's effort limit,
  measured velocity :data:`VELOCITY_NOISE` [rad/s]. Columns ``t, q1..7, qd1..7, tau1..7, tau_true1..7`` (the
  noise-free torque, for the noise-floor row).
* **Clips** (50 Hz): 6 training clips (speeds 20/40/60 %, loads 0/1.5 kg, 8 s), 4 test clips (6 s), 2 unloaded
  identification runs (5 harmonics, 20 s) and 1 validation run (10 s, Parquet). Two splits: ``all_loads`` (rules
  on role) and ``slow_to_fast`` (named clips: the 20/40 % training clips -> the 60 % test clips, block validation).
  Acceleration filter cut-off 5 Hz (a dataset setting).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RATE_HZ = 50.0  # Hz
CUTOFF_HZ = 5.0  # Hz, the manifest's acceleration filter cut-off
VISCOUS = (0.8, 0.8, 0.6, 0.6, 0.15, 0.15, 0.1)  # Nm s/rad, true viscous friction per joint
COULOMB = (1.0, 1.0, 0.8, 0.8, 0.25, 0.25, 0.2)  # Nm, true Coulomb friction per joint
TORQUE_NOISE = 0.004  # torque noise std as a fraction of the joint's effort limit
VELOCITY_NOISE = 0.003  # rad/s, velocity noise std
COULOMB_EPS = 0.01  # rad/s, the smooth sign of the Coulomb term (identification.regressor.DEFAULT_COULOMB_EPS)
PANDA_LOCKS = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}


@dataclass(frozen=True)
class ClipPlan:
    """One clip to simulate: name, role, speed [% of the velocity limits], load [kg], duration [s], harmonics."""

    name: str
    role: str
    speed_pct: float
    load_kg: float
    duration_s: float
    harmonics: int = 3
    fill: float = 0.5  # largest position amplitude, fraction of each joint's half range
    suffix: str = ".csv"


def _plans() -> list[ClipPlan]:
    plans = [ClipPlan(f"train_s{s}_l{str(m).replace('.', 'p')}", "train", s, m, 8.0)
             for s in (20, 40, 60) for m in (0.0, 1.5)]
    plans += [ClipPlan(f"test_s{s}_l{str(m).replace('.', 'p')}", "test", s, m, 6.0)
              for s, m in ((20, 0.0), (60, 0.0), (40, 1.5), (60, 1.5))]
    plans += [ClipPlan("ident_a", "identification", 60, 0.0, 20.0, harmonics=5, fill=0.7),
              ClipPlan("ident_b", "identification", 45, 0.0, 20.0, harmonics=5, fill=0.7),
              ClipPlan("validation", "validation", 50, 0.0, 10.0, harmonics=4, fill=0.6, suffix=".parquet")]
    return plans


def panda_urdf() -> Path | None:
    """``panda.urdf`` of the installed ``example-robot-data`` package, or None."""
    try:
        files = importlib.metadata.distribution("example-robot-data").files or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in files:
        if str(f).endswith("robots/panda_description/urdf/panda.urdf"):
            return Path(str(f.locate()))
    return None


#: a 7-joint arm (modified DH, Craig: alpha_{i-1} [deg], a_{i-1} [m], d_i [m], offset [deg]), KUKA-iiwa-like
BUILTIN_MDH = np.array([[0.0, 0.0, 0.34, 0.0], [-90.0, 0.0, 0.0, 0.0], [90.0, 0.0, 0.40, 0.0],
                        [90.0, 0.0, 0.0, 0.0], [-90.0, 0.0, 0.40, 0.0], [-90.0, 0.0, 0.0, 0.0],
                        [90.0, 0.0, 0.126, 0.0]])
BUILTIN_LINKS = tuple(dict(mass=m, radius=r, frac=0.5, offset=(0.0, 0.0, 0.0)) for m, r in
                      ((4.0, 0.07), (4.0, 0.07), (3.0, 0.06), (2.7, 0.06), (1.7, 0.05), (1.8, 0.05), (0.3, 0.04)))


def builtin_arm():
    """The fallback 7-joint arm (:data:`BUILTIN_MDH`, assumed cylinder links), as a RobotModel."""
    from identification.cura6 import model_from_mdh
    from identification.robot import RobotModel

    model = model_from_mdh(BUILTIN_MDH, BUILTIN_LINKS, name="arm7", flange=0.05)
    q = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
    return RobotModel(name="arm7", model=model, q_min=-q, q_max=q.copy(),
                      qd_max=np.deg2rad([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0]), qdd_max=np.full(7, 10.0),
                      tau_max=np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0]), drive_gain=np.ones(7),
                      rotor_inertia=np.zeros(7), viscous=np.full(7, 0.003), coulomb=np.zeros(7))


def fourier_trajectory(robot, t: np.ndarray, speed_pct: float, harmonics: int, fill: float,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2] (T, n): a random Fourier series of period ``t[-1] - t[0]``
    around the middle of the joint ranges; the fastest joint reaches ``speed_pct`` % of its velocity limit, no
    joint leaves ``fill`` of its half range."""
    n = robot.n
    lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    center, half = (lo + hi) / 2, (hi - lo) / 2
    period = float(t[-1] - t[0]) + 1.0 / RATE_HZ
    w = 2 * np.pi / period
    k = np.arange(1, harmonics + 1)[:, None]
    a, b = rng.normal(size=(harmonics, n)) / k, rng.normal(size=(harmonics, n)) / k
    arg = w * k[None, :, 0] * t[:, None]  # (T, K)
    s, c = np.sin(arg), np.cos(arg)
    f = s @ a + c @ b - b.sum(axis=0)  # starts at 0: the clip starts at the centre
    fd = w * ((c * k[:, 0]) @ a - (s * k[:, 0]) @ b)
    fdd = -(w**2) * ((s * k[:, 0] ** 2) @ a + (c * k[:, 0] ** 2) @ b)
    amp_pos = fill * half / np.abs(f).max(axis=0)
    amp_vel = speed_pct / 100.0 * np.asarray(robot.qd_max, float) / np.abs(fd).max(axis=0)
    amp = np.minimum(amp_pos, amp_vel)
    return center + amp * f, amp * fd, amp * fdd


def simulate(truth, plan: ClipPlan, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The columns of one clip (module docstring): time [s], positions [rad], measured velocity [rad/s], measured
    and noise-free torque [Nm]."""
    from identification.friction import smooth_sign

    t = np.arange(int(round(plan.duration_s * RATE_HZ))) / RATE_HZ
    q, qd, qdd = fourier_trajectory(truth, t, plan.speed_pct, plan.harmonics, plan.fill, rng)
    plant = truth.with_payload(plan.load_kg) if plan.load_kg > 0 else truth
    tau_true = (plant.rnea(q, qd, qdd) + np.asarray(VISCOUS) * qd + np.asarray(COULOMB) * smooth_sign(qd, COULOMB_EPS))
    tau = tau_true + rng.normal(size=tau_true.shape) * TORQUE_NOISE * np.asarray(truth.tau_max, float)
    qd_meas = qd + rng.normal(size=qd.shape) * VELOCITY_NOISE
    n = truth.n
    cols = {"t": t}
    for prefix, arr in (("q", q), ("qd", qd_meas), ("tau", tau), ("tau_true", tau_true)):
        for j in range(n):
            cols[f"{prefix}{j + 1}"] = arr[:, j]
    return cols


def _write(path: Path, cols: dict[str, np.ndarray]) -> None:
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({k: np.asarray(v, float) for k, v in cols.items()}), path)
        return
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def generate(out: str | Path, seed: int = 0, robot_source: str = "auto") -> Path:
    """Write the example folder into ``out`` (created; files of an earlier example are overwritten) and return it.

    ``robot_source``: ``"panda"`` (example-robot-data, an error if it is not installed), ``"builtin"`` (the arm of
    :func:`builtin_arm`) or ``"auto"`` (the Panda when available).
    """
    from identification.identify import perturbed_robot
    from identification.urdf import from_urdf

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    src = panda_urdf() if robot_source in ("auto", "panda") else None
    if robot_source == "panda" and src is None:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data); use "
                                "robot_source='builtin'")
    if src is not None:
        urdf = out / "panda.urdf"
        shutil.copyfile(src, urdf)
        locks: dict[str, float] | None = dict(PANDA_LOCKS)
        robot_desc = "Franka Emika Panda (example-robot-data's panda.urdf as published, fingers locked)"
        short = "Franka Emika Panda"
        nominal = from_urdf(urdf, lock_joints=locks, name="panda")
    else:
        urdf = out / "arm7.urdf"
        builtin_arm().to_urdf(urdf)
        locks = None
        robot_desc = "a 7-joint arm built in code (benchmark.example_folder.builtin_arm)"
        short = "7-joint arm built in code"
        nominal = from_urdf(urdf, name="arm7")
    truth = perturbed_robot(nominal, seed=seed)
    rng = np.random.default_rng([seed, 2024])
    clips = []
    for plan in _plans():
        path = out / f"{plan.name}{plan.suffix}"
        _write(path, simulate(truth, plan, rng))
        clips.append({"file": path.name, "role": plan.role, "speed_pct": plan.speed_pct, "load_kg": plan.load_kg})
    slow = [c["file"].rsplit(".", 1)[0] for c in clips if c["role"] == "train" and c["speed_pct"] <= 40]
    fast = [c["file"].rsplit(".", 1)[0] for c in clips if c["role"] == "test" and c["speed_pct"] >= 60]
    manifest = {
        "format": 1,
        "name": out.resolve().name,
        "label": f"{short}, simulated with Pinocchio",
        "description": (f"Example folder dataset (benchmark.example_folder, seed {seed}): {robot_desc}; truth = "
                        "the URDF's inertias perturbed (masses +-15 %, COM +-2 cm, inertias +-25 %) + viscous/"
                        "Coulomb friction + the clip's load at the flange; Gaussian torque and velocity noise."),
        "simulated": True,
        "rate_hz": RATE_HZ,
        "robot": {"urdf": urdf.name, **({"lock_joints": locks} if locks else {})},
        "acceleration": {"cutoff_hz": CUTOFF_HZ, "order": 2},
        "validation": {"by": "clip", "fraction": 0.2},
        "clips": clips,
        "splits": {
            "all_loads": {"title": "All speeds and loads", "train": {"role": "train"}, "test": {"role": "test"}},
            "slow_to_fast": {"title": "Slow (<= 40 %) training clips -> fast (60 %) test clips", "train": slow,
                             "test": fast, "validation": "block"},
        },
    }
    (out / "dataset.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return out


def cli_main(argv: list[str] | None = None) -> int:
    """Entry point: write the folder, print what it holds."""
    from benchmark.logs import configure_logging

    configure_logging()
    ap = argparse.ArgumentParser(prog="python -m benchmark example-folder", description=__doc__.split("\n")[0])
    ap.add_argument("out", help="folder to write (created)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the truth's perturbation, motions and noise")
    ap.add_argument("--robot", default="auto", choices=("auto", "panda", "builtin"),
                    help="panda: example-robot-data's Panda; builtin: a 7-joint arm built in code (default auto)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        out = generate(args.out, seed=args.seed, robot_source=args.robot)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}")
        return 2
    m = json.loads((out / "dataset.json").read_text())
    roles: dict[str, int] = {}
    for c in m["clips"]:
        roles[c["role"]] = roles.get(c["role"], 0) + 1
    print(f"example dataset folder written to {out} in {time.perf_counter() - t0:.1f} s: robot {m['robot']['urdf']}, "
          + ", ".join(f"{v} {k} clips" for k, v in roles.items()) + f", splits {', '.join(m['splits'])}")
    print(f"run it: python -m benchmark run --dataset {out}")
    return 0
