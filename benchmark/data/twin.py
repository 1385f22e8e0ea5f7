"""The CURA6 twin: a SIMULATED CURA6-like dataset, used when the real CURA6 release is absent.

Every number computed from it is from simulated data and must be labelled so.

Motions
    Random point-to-point moves within the joint limits, all joints starting together, each on its own
    cosine-blended trapezoidal velocity profile (smooth velocity, continuous acceleration; asynchronous PTP),
    computed analytically. Peak joint speed = the clip's ``speed_pct`` of ``qd_max``; peak acceleration = the
    clip's acceleration fraction x ``accel_scale`` x ``qdd_max`` ("brisk" moves: the CURA6 moves 5 kg within
    1.2 m, paper Section II.A; shoulder and wrist are planned gentler than the base so that torques stay inside
    the drive limits), derated by ``1 - payload_accel_derate m / 5 kg`` with payload ``m`` (as cobot controllers
    derate for the set payload). Targets within ``q_range`` (joint 2 within 34 deg of upright), random rests
    between moves. The robot tracks the motion exactly.
Ground truth torque [Nm] (what the classical model does not hold)
    ``tau_true = tau_rb + tau_rotor + tau_friction + tau_ripple`` with

    * ``tau_rb = pin.rnea`` of the **true** arm: nominal CURA6 links perturbed per link (seeded by ``param_seed``):
      mass x (1 + U(-mass_dev, mass_dev)), centre of mass + U(-com_dev, com_dev) m per axis, rotational inertia
      about the COM x (1 + U(-inertia_dev, inertia_dev)) (a positive scaling of a PSD matrix: physically
      consistent), plus the clip's payload (an 8 cm box 6 cm out along the flange axis, its COM up to
      ``payload_com_offset`` off the axis, drawn per clip);
    * ``tau_rotor = I_r qdd``: reflected rotor inertia, nominal ``robot.rotor_inertia`` x (1 + U(+-rotor_dev));
    * ``tau_friction``: Stribeck + Coulomb + viscous + load-dependent Coulomb,
      ``h(T) [(fc + (fs - fc) exp(-(qd/vs)^2)) + mu |tau_rb + tau_rotor|] tanh(qd/eps) + h(T) fv qd``,
      with slow thermal drift ``h(T) = 1 + drift (1 - T(t))``, ``T`` warming from a random per-clip ``T0`` toward 1
      with time constant ``thermal_tau_s`` (cold joints have ``drift`` = 25 % more friction);
    * ``tau_ripple``: harmonic-drive ripple at twice the wave-generator frequency (``2 K2 q``) plus once per output
      revolution, amplitude growing with the transmitted load.
Signals as the robot gives them
    position quantised to the encoder (``2 pi / (encoder_counts K2)`` rad), feedback velocity = true velocity +
    noise, quantised to ``q_res / velocity_window_s``; motor current ``I = tau_true / (K1 K2) + noise``,
    quantised to a 12-bit ADC over +- ``tau_max / (K1 K2)``. Measured torque ``tau = K1 K2 I`` (paper Eq. 2).
Current noise (a documented parameter, swept by ``noise_scale``)
    Calibrated on the UR10e at rest (torque noise std 0.46, 0.41, 0.20, 0.13, 0.13, 0.13 Nm with drive gains
    10.0, 10.7, 8.46, 9.00, 9.48, 10.1 Nm/A): the *current* noise std [A] of the UR10e drives (torque std / gain:
    0.046, 0.038, 0.024, 0.014, 0.014, 0.013 A) is taken as that of the CURA6 drives and multiplied by the CURA6
    gains K1 K2 (19, 19, 19, 11, 11, 11 Nm/A), giving :data:`NOISE_STD_NM` = 0.87, 0.73, 0.45, 0.16, 0.15, 0.14 Nm
    at ``noise_scale = 1`` (at rest). The std grows at low current (current-sensor offset and PWM dead-time
    dominate there): ``sigma(I) = sigma0 (1 + low_load_gain exp(-|I| / I0)) / (1 + low_load_gain)`` with
    ``I0 = 0.1 I_max``, so noise is relatively larger at low load.

Clips: ``n_train`` training clips of ``train_samples`` and ``n_test`` test clips of U(``test_samples``) samples at
``rate_hz``; clip ``k`` belongs to the group ``GROUP_PATTERN[k % 16]``: ``A`` low speed (5-20 %) and load 0-4 kg,
``B`` speed 5-70 % and load 0-0.8 kg, ``C`` speed 5-70 % and load 3.6-4.1 kg, ``O`` other (20-70 %, 0.8-3.6 kg).
With 91 clips each group A, B, C has 28-29 clips, so each of the paper's three sets has >= 15 train and test clips.
Deterministic: clip ``k`` draws from ``numpy.random.default_rng([seed, role, k])``. The cache key is the config
plus :data:`VERSION`: bump VERSION whenever the generator's code changes what it produces.

How the generated data compares with the paper's (per-set maxima, noise floor, classical residual) is measured by
``python -m benchmark twin`` (:func:`twin_summary`); the figures of one run are in ``docs/twin.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from benchmark.data.schema import Clip, ClipMeta
from benchmark.data.splits import SETS
from benchmark.data.ur10e import UR10E_DRIVE_GAINS
from identification.cura6 import CURA6_GEAR_RATIO, CURA6_MOTOR_CONSTANT, cura6
from identification.robot import Payload, RobotModel

logger = logging.getLogger(__name__)

GENERATOR = "torquebench.cura6_twin"
VERSION = "1.0"

#: UR10e at-rest torque noise [Nm] and its drive gains [Nm/A]: the calibration source of the current noise
UR10E_REST_NOISE_NM = np.array([0.46, 0.41, 0.20, 0.13, 0.13, 0.13])
UR10E_REST_NOISE_A = UR10E_REST_NOISE_NM / UR10E_DRIVE_GAINS
NOISE_STD_NM = UR10E_REST_NOISE_A * (CURA6_MOTOR_CONSTANT * CURA6_GEAR_RATIO)

#: the paper's implied maximum operating torque per set (MAE / error%, Tables III, IV, V) [Nm]
PAPER_MAXIMA = {name: np.array(s.paper_maxima_nm) for name, s in SETS.items()}

GROUP_PATTERN = "ABCABCABCABCABCO"
#: group -> (speed % range, payload kg range)
GROUPS = {"A": ((5.0, 20.0), (0.0, 4.0)), "B": ((5.0, 70.0), (0.0, 0.8)), "C": ((5.0, 70.0), (3.6, 4.1)),
          "O": ((20.0, 70.0), (0.8, 3.6))}


def _doc(default, doc: str):
    """A :class:`TwinConfig` field with its meaning and unit (``metadata["doc"]``): the description of
    ``twin.overrides.<field>`` in the config models and ``benchmark/profiles/README.md``."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class TwinConfig:
    """Everything that defines a twin dataset (its hash keys the cache). Each field's meaning and unit is its
    ``metadata["doc"]``; its type annotation is what ``twin.overrides`` accepts for it (:mod:`benchmark.config_schema`
    builds that model from these fields and types)."""

    seed: int = 0
    n_train: int = _doc(91, "training clips (each of the paper's three sets gets >= 15 of them)")
    n_test: int = _doc(91, "test clips")
    train_samples: int = _doc(10_000, "samples per training clip")
    test_samples: tuple[int, int] = _doc((2_000, 3_000), "uniform range of a test clip's length")
    rate_hz: float = _doc(24.0, "sample rate [Hz]")
    noise_scale: float = _doc(1.0, "multiplies the current (and velocity) noise; sweeps use 1, 3, 6")
    low_load_gain: float = _doc(1.0, "noise at zero current is (1 + gain) / 1 x the high-current noise")
    param_seed: int = _doc(2024, "draws the true parameters")
    mass_dev: float = _doc(0.15, "relative")
    com_dev: float = _doc(0.02, "m per axis")
    inertia_dev: float = _doc(0.25, "relative")
    rotor_dev: float = _doc(0.10, "relative")
    fc: tuple[float, ...] = _doc((4.5, 5.0, 3.5, 1.0, 1.0, 1.0), "Coulomb [Nm]")
    stribeck_ratio: float = _doc(1.4, "fs / fc")
    vs: float = _doc(0.05, "Stribeck velocity [rad/s]")
    fv: tuple[float, ...] = _doc((7.0, 7.0, 4.5, 1.0, 1.0, 1.2), "viscous [Nm s/rad]")
    mu_load: float = _doc(0.05, "load-dependent Coulomb, fraction of |tau_rb + tau_rotor| (gear efficiency ~0.95)")
    friction_eps: float = _doc(0.005, "rad/s, tanh smoothing of sign(qd)")
    thermal_drift: float = _doc(0.25, "cold friction is (1 + drift) x warm")
    thermal_tau_s: float = _doc(900.0, "s")
    ripple_nm: tuple[float, ...] = _doc((0.35, 0.35, 0.25, 0.05, 0.04, 0.03), "2 K2 q harmonic [Nm] at no load")
    ripple_out_nm: tuple[float, ...] = _doc((0.25, 0.25, 0.2, 0.03, 0.03, 0.02), "once per output revolution [Nm]")
    encoder_counts: int = _doc(4096, "per motor revolution")
    velocity_window_s: float = _doc(0.004, "s, the drive's velocity estimate window (sets its quantisation)")
    velocity_noise: float = _doc(0.002, "rad/s std at noise_scale 1")
    adc_bits: int = _doc(12, "current ADC resolution [bits] over +- tau_max / (K1 K2)")
    q_range: tuple[float, ...] = _doc((3.0, 0.6, 1.5, 3.0, 2.0, 3.0), "rad, targets within +- this (and the limits)")
    max_step: tuple[float, ...] = _doc((1.6, 1.2, 1.4, 2.0, 2.0, 2.0), "rad, largest move per segment")
    accel_frac: tuple[float, float] = _doc((0.5, 1.0), "per-clip peak acceleration / (accel_scale qdd_max)")
    accel_scale: tuple[float, ...] = _doc((1.0, 0.4, 0.5, 0.25, 0.5, 1.0), "per-joint share of qdd_max planned")
    payload_accel_derate: float = _doc(0.5, "accel limits x (1 - derate payload / 5 kg), as cobot controllers do")
    payload_com_offset: float = _doc(0.03, "m, largest radial offset of a payload's COM from the flange axis")
    rest_s: tuple[float, float] = _doc((0.2, 3.0), "rest between moves [s]")
    keep_components: bool = _doc(False, "keep tau_rb, tau_rotor, tau_friction, tau_ripple, qdd_true in clip.extra")

    def key(self) -> dict:
        """The config as a JSON-serialisable dict (``keep_components`` included)."""
        return json.loads(json.dumps(asdict(self)))


def small_config(n_train: int = 6, n_test: int = 6, train_samples: int = 400,
                 test_samples: tuple[int, int] = (200, 260), **kw) -> TwinConfig:
    """A cheap twin for tests: few short clips (6 + 6 clips of 200-400 samples by default)."""
    return TwinConfig(n_train=n_train, n_test=n_test, train_samples=train_samples, test_samples=test_samples, **kw)


# --- the true arm ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TruePlant:
    """The twin's ground truth: true rigid-body arm (no payload), true reflected rotor inertia [kg m^2]."""

    robot: RobotModel
    rotor_inertia: np.ndarray
    nominal: RobotModel = field(repr=False)


def true_plant(config: TwinConfig) -> TruePlant:
    """The true arm: nominal CURA6 perturbed as documented in the module docstring (physically consistent)."""
    from identification.parameters import perturbed_model

    nominal = cura6()
    rng = np.random.default_rng([config.param_seed, 7])
    model = perturbed_model(nominal.model, rng, config.mass_dev, config.com_dev, config.inertia_dev)
    robot = replace(nominal, model=model, name="cura6_true")
    rotor = nominal.rotor_inertia * (1.0 + rng.uniform(-config.rotor_dev, config.rotor_dev, nominal.n))
    return TruePlant(robot=robot, rotor_inertia=rotor, nominal=nominal)


def parameter_deviation(plant: TruePlant) -> dict[str, np.ndarray]:
    """How far the truth is from nominal: per link mass ratio, COM shift [m], inertia ratio; rotor ratio."""
    nom, tru = plant.nominal.model, plant.robot.model
    out = {"mass_ratio": [], "com_shift_m": [], "inertia_ratio": []}
    for j in range(1, nom.njoints):
        out["mass_ratio"].append(tru.inertias[j].mass / nom.inertias[j].mass)
        out["com_shift_m"].append(float(np.linalg.norm(tru.inertias[j].lever - nom.inertias[j].lever)))
        out["inertia_ratio"].append(float(np.trace(tru.inertias[j].inertia) / np.trace(nom.inertias[j].inertia)))
    res = {k: np.array(v) for k, v in out.items()}
    res["rotor_ratio"] = plant.rotor_inertia / plant.nominal.rotor_inertia
    return res


# --- motion ---------------------------------------------------------------------------------------------------
def _profile(tau: np.ndarray, V: float, A: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Path parameter s in [0, 1] of one move: cosine-blended trapezoid with peak rate V [1/s], accel A [1/s^2].

    Returns ``(s, s', s'', T)`` at local times ``tau`` (clipped to [0, T]).
    """
    if V * (math.pi * V / (2 * A)) > 1.0:  # no cruise phase: peak rate limited by distance
        V = math.sqrt(2 * A / math.pi)
    ta = math.pi * V / (2 * A)
    tc = max(0.0, (1.0 - V * ta) / V)
    T = 2 * ta + tc
    t = np.clip(tau, 0.0, T)
    s = np.empty_like(t)
    sd = np.empty_like(t)
    sdd = np.empty_like(t)
    w = math.pi / ta
    a1 = t < ta
    a3 = t > ta + tc
    a2 = ~(a1 | a3)
    x = t[a1]
    s[a1] = 0.5 * V * (x - np.sin(w * x) / w)
    sd[a1] = 0.5 * V * (1 - np.cos(w * x))
    sdd[a1] = 0.5 * V * w * np.sin(w * x)
    x = t[a2] - ta
    s[a2] = 0.5 * V * ta + V * x
    sd[a2] = V
    sdd[a2] = 0.0
    x = T - t[a3]
    s[a3] = 1.0 - 0.5 * V * (x - np.sin(w * x) / w)
    sd[a3] = 0.5 * V * (1 - np.cos(w * x))
    sdd[a3] = -0.5 * V * w * np.sin(w * x)
    return s, sd, sdd, T


def motion(config: TwinConfig, robot: RobotModel, n_samples: int, speed_pct: float, accel_frac: float,
           rng: np.random.Generator, payload_kg: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random point-to-point motion sampled at ``rate_hz``: ``(t [s], q [rad], qd [rad/s], qdd [rad/s^2])``."""
    n = robot.n
    dt = 1.0 / config.rate_hz
    t = np.arange(n_samples) * dt
    lim = np.minimum(np.minimum(-robot.q_min, robot.q_max), np.asarray(config.q_range))
    v_lim = robot.qd_max * speed_pct / 100.0
    derate = 1.0 - config.payload_accel_derate * min(payload_kg, 5.0) / 5.0
    a_lim = robot.qdd_max * np.asarray(config.accel_scale) * accel_frac * derate
    max_step = np.asarray(config.max_step)
    q = np.empty((n_samples, n))
    qd = np.zeros((n_samples, n))
    qdd = np.zeros((n_samples, n))
    cur = rng.uniform(-lim, lim)
    t0 = 0.0
    t_end = t[-1] + dt
    while t0 < t_end:
        rest = rng.uniform(*config.rest_s)
        m = (t >= t0) & (t < t0 + rest)
        q[m] = cur
        t0 += rest
        if t0 >= t_end:
            break
        target = np.clip(cur + rng.uniform(-1, 1, n) * max_step, -lim, lim)
        delta = target - cur
        ad = np.maximum(np.abs(delta), 1e-9)
        V, A = v_lim / ad, a_lim / ad  # per joint: each joint moves at its own limits (asynchronous PTP)
        Ts = [_profile(np.zeros(1), V[j], A[j])[3] for j in range(n)]
        T = max(Ts)
        m = (t >= t0) & (t < t0 + T)
        for j in range(n):
            s, sd, sdd, _ = _profile(t[m] - t0, V[j], A[j])
            q[m, j] = cur[j] + s * delta[j]
            qd[m, j] = sd * delta[j]
            qdd[m, j] = sdd * delta[j]
        cur = target
        t0 += T
    return t, q, qd, qdd


# --- one clip --------------------------------------------------------------------------------------------------
def clip_settings(config: TwinConfig, role: str, k: int) -> tuple[str, float, float, np.random.Generator]:
    """Group, speed [%], payload [kg] and the clip's random generator (``role`` 'train' or 'test', index ``k``)."""
    rng = np.random.default_rng([config.seed, 0 if role == "train" else 1, k])
    group = GROUP_PATTERN[k % len(GROUP_PATTERN)]
    (s_lo, s_hi), (m_lo, m_hi) = GROUPS[group]
    speed = float(rng.uniform(s_lo, s_hi))
    load = float(rng.uniform(m_lo, m_hi))
    return group, round(speed, 2), round(load, 3), rng


def _respond(config: TwinConfig, plant: TruePlant, robot: RobotModel, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
             qdd: np.ndarray, rng: np.random.Generator):
    """The true arm's response to the motion ``(t, q, qd, qdd)``: true torque and the measured signals.

    Returns ``(tau_true, i_meas, q_meas, qd_meas, (tau_rb, tau_rotor, tau_fric, tau_rip, i_true))``.
    """
    n = robot.n
    T = t.shape[0]
    model, data = robot.model, robot.model.createData()
    tau_rb = np.empty((T, n))
    for i in range(T):
        tau_rb[i] = pin.rnea(model, data, q[i], qd[i], qdd[i])
    tau_rotor = plant.rotor_inertia * qdd
    # friction with thermal drift
    temp0 = rng.uniform(0.0, 1.0, n)
    temp = 1.0 - (1.0 - temp0) * np.exp(-t[:, None] / config.thermal_tau_s)
    h = 1.0 + config.thermal_drift * (1.0 - temp)
    fc = np.asarray(config.fc)
    fv = np.asarray(config.fv)
    fs = fc * config.stribeck_ratio
    load_abs = np.abs(tau_rb + tau_rotor)
    sgn = np.tanh(qd / config.friction_eps)
    tau_fric = h * ((fc + (fs - fc) * np.exp(-((qd / config.vs) ** 2)) + config.mu_load * load_abs) * sgn + fv * qd)
    # gear ripple
    phase = rng.uniform(0, 2 * math.pi, (2, n))
    grow = 1.0 + load_abs / robot.tau_max
    tau_rip = (np.asarray(config.ripple_nm) * grow * np.sin(2 * CURA6_GEAR_RATIO * q + phase[0])
               + np.asarray(config.ripple_out_nm) * np.sin(q + phase[1]))
    tau_true = tau_rb + tau_rotor + tau_fric + tau_rip
    # measured signals
    gain = robot.drive_gain
    i_true = tau_true / gain
    i_max = robot.tau_max / gain
    sig0 = NOISE_STD_NM / gain * config.noise_scale
    g = config.low_load_gain
    sig = sig0 * (1.0 + g * np.exp(-np.abs(i_true) / (0.1 * i_max))) / (1.0 + g)
    i_meas = i_true + sig * rng.standard_normal((T, n))
    lsb = 2 * i_max / 2**config.adc_bits
    i_meas = np.clip(np.round(i_meas / lsb) * lsb, -i_max, i_max)
    q_res = 2 * math.pi / (config.encoder_counts * CURA6_GEAR_RATIO)
    q_meas = np.round(q / q_res) * q_res
    v_res = q_res / config.velocity_window_s
    qd_meas = qd + config.velocity_noise * config.noise_scale * rng.standard_normal((T, n))
    qd_meas = np.round(qd_meas / v_res) * v_res
    return tau_true, i_meas, q_meas, qd_meas, (tau_rb, tau_rotor, tau_fric, tau_rip, i_true)


def simulate_clip(config: TwinConfig, plant: TruePlant, role: str, k: int) -> Clip:
    """Clip ``k`` of ``role``: kinematics, true torque and its components, measured signals."""
    group, speed, load, rng = clip_settings(config, role, k)
    if role == "train":
        T = config.train_samples
    else:
        T = int(rng.integers(config.test_samples[0], config.test_samples[1] + 1))
    accel_frac = float(rng.uniform(*config.accel_frac))
    r_off = config.payload_com_offset * math.sqrt(rng.uniform())
    ang = rng.uniform(0, 2 * math.pi)
    payload = Payload(mass=load, com=(r_off * math.cos(ang), r_off * math.sin(ang), 0.06))
    robot = plant.robot.with_payload(payload)
    t, q, qd, qdd = motion(config, robot, T, speed, accel_frac, rng, payload_kg=load)
    tau_true, i_meas, q_meas, qd_meas, parts = _respond(config, plant, robot, t, q, qd, qdd, rng)
    gain = robot.drive_gain
    tau_rb, tau_rotor, tau_fric, tau_rip, i_true = parts
    extra = {"tau_true": tau_true}
    if config.keep_components:
        extra.update(tau_rb=tau_rb, tau_rotor=tau_rotor, tau_friction=tau_fric, tau_ripple=tau_rip, qdd_true=qdd,
                     q_true=q, qd_true=qd, i_true=i_true)
    meta = ClipMeta(robot="cura6", name=f"{role}_{k:03d}", payload_kg=load, speed_pct=speed, role=role,
                    source="simulated",
                    extra={"group": group, "accel_frac": round(accel_frac, 4), "seed": config.seed,
                           "noise_scale": config.noise_scale, "payload_com_m": list(payload.com)})
    return Clip(t=t, q=q_meas, qd=qd_meas, meta=meta, current=i_meas, tau=i_meas * gain, extra=extra)


def simulate_trajectory(config: TwinConfig, plant: TruePlant, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                        qdd: np.ndarray, payload_kg: float = 0.0, seed: int = 0, name: str = "excitation") -> Clip:
    """The twin's measured response to a given motion (e.g. an excitation trajectory), same physics and sensors
    as the dataset clips; the payload sits on the flange axis 6 cm out. Deterministic by ``(config.seed, seed)``."""
    rng = np.random.default_rng([config.seed, 2, seed])
    payload = Payload(mass=float(payload_kg), com=(0.0, 0.0, 0.06))
    robot = plant.robot.with_payload(payload)
    t, q, qd, qdd = (np.asarray(a, dtype=float) for a in (t, q, qd, qdd))
    tau_true, i_meas, q_meas, qd_meas, _ = _respond(config, plant, robot, t, q, qd, qdd, rng)
    meta = ClipMeta(robot="cura6", name=name, payload_kg=float(payload_kg), speed_pct=None, role="identification",
                    source="simulated", extra={"seed": config.seed, "noise_scale": config.noise_scale})
    return Clip(t=t, q=q_meas, qd=qd_meas, meta=meta, current=i_meas, tau=i_meas * robot.drive_gain,
                extra={"tau_true": tau_true})


def make_twin(config: TwinConfig | None = None, progress: bool = False) -> list[Clip]:
    """Generate the twin in memory (no cache): train clips first, then test clips."""
    config = config or TwinConfig()
    plant = true_plant(config)
    jobs = [("train", k) for k in range(config.n_train)] + [("test", k) for k in range(config.n_test)]
    it = jobs
    if progress:
        from tqdm import tqdm

        it = tqdm(jobs, desc="CURA6 twin (simulated)", unit="clip")
    return [simulate_clip(config, plant, role, k) for role, k in it]


def cache_folder(config: TwinConfig, cache_dir: str | Path | None = None) -> Path:
    """``<cache>/twin-<config hash>``."""
    from benchmark.data.store import config_hash, default_cache_dir

    base = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return base / f"twin-{config_hash({'generator': GENERATOR, 'version': VERSION, **config.key()})}"


def load_twin(config: TwinConfig | None = None, cache_dir: str | Path | None = None, refresh: bool = False,
              progress: bool = True, info: dict | None = None) -> list[Clip]:
    """The twin for ``config``: read from the cache when a complete matching copy exists, else generated + cached.

    ``info`` (optional dict) receives ``generated`` (bool), ``seconds`` and ``folder``.
    """
    from benchmark.data.store import config_hash, load_clips, read_manifest, save_clips

    t0 = time.perf_counter()
    info = {} if info is None else info
    config = config or TwinConfig()
    info["folder"] = str(cache_folder(config, cache_dir))
    folder = cache_folder(config, cache_dir)
    key = {"generator": GENERATOR, "version": VERSION, **config.key()}
    man = read_manifest(folder)
    if man is not None and not refresh and man.get("config_hash") == config_hash(key):
        try:
            clips = load_clips(folder)[0]
            info.update(generated=False, seconds=time.perf_counter() - t0)
            return clips
        except Exception as exc:  # a damaged cache is regenerated, never used
            logger.warning(f"twin cache {folder} unreadable ({exc}); regenerating")
    clips = make_twin(config, progress=progress)
    save_clips(clips, folder, {"generator": GENERATOR, "version": VERSION, "seed": config.seed,
                               "config": config.key(), "config_hash": config_hash(key), "simulated": True})
    info.update(generated=True, seconds=time.perf_counter() - t0)
    return clips


# --- summary / CLI ---------------------------------------------------------------------------------------------
def twin_summary(clips: Sequence[Clip], config=None) -> str:
    """Per-split summary of a twin dataset (clearly labelled SIMULATED)."""
    from benchmark.data.splits import paper_split
    from benchmark.data.summary import _fmt, classical_residual, describe_clips, fit_classical, noise_floor

    config = config or TwinConfig()
    lines = ["=" * 100, "CURA6 TWIN -- SIMULATED DATA (not the real CURA6 dataset); every figure below is simulated",
             "=" * 100]
    dev = parameter_deviation(true_plant(config))
    lines.append("true vs nominal parameters: mass ratio " + _fmt(dev["mass_ratio"], 6, 3) + "; COM shift [m] "
                 + _fmt(dev["com_shift_m"], 6, 3) + "; inertia ratio " + _fmt(dev["inertia_ratio"], 6, 3)
                 + "; rotor ratio " + _fmt(dev["rotor_ratio"], 6, 3))
    lines.append(f"current noise x{config.noise_scale:g}: std at rest [Nm] "
                 + _fmt(NOISE_STD_NM * config.noise_scale, 6, 3) + "  (UR10e-calibrated, scaled by K1 K2)")
    for role in ("train", "test"):
        lines.append(describe_clips([c for c in clips if c.meta.role == role], f"all {role}"))
    lines.append("")
    t0 = time.perf_counter()
    predict = fit_classical([c for c in clips if c.meta.role == "train"], step=16)
    t_fit = time.perf_counter() - t0
    n = clips[0].q.shape[1]
    lines.append("joint:                              " + " ".join(f"{'j' + str(j + 1):>7}" for j in range(n)))
    for name in SETS:
        try:
            sp = paper_split(clips, name, n_train=min(15, _count(clips, name, "train")),
                             n_test=min(15, _count(clips, name, "test")))
        except ValueError as exc:
            lines.append(f"{name}: {exc}")
            continue
        picked = [c for c in clips if c.meta.name in set(sp.picked_train) and c.meta.role == "train"]
        both = picked + sp.test
        lines.append(f"--- {name} [{sp.rule}] ---")
        lines.append(describe_clips(picked, "  train (15 picked)"))
        lines.append(describe_clips(sp.test, "  test"))
        tmax = np.max([np.abs(c.tau).max(axis=0) for c in both], axis=0)
        paper = PAPER_MAXIMA[name]
        lines.append("  max |tau| twin [Nm]                " + _fmt(tmax))
        lines.append("  max |tau| paper [Nm]               " + _fmt(paper))
        lines.append("  gap twin - paper [Nm]              " + _fmt(tmax - paper))
        if all("tau_true" in c.extra for c in both):
            lines.append("  noise floor MAE [Nm]               " + _fmt(noise_floor(sp.test), 7, 3))
        mae, rms = classical_residual(picked, sp.test, predict=predict)
        lines.append("  classical residual MAE [Nm]        " + _fmt(mae, 7, 2))
        lines.append("  classical residual MAE [% of max]  " + _fmt(100 * mae / tmax))
        lines.append("  classical residual RMS [% of max]  " + _fmt(100 * rms / tmax))
    lines.append("(classical = OLS on the base parameters of the nominal CURA6 + viscous/Coulomb friction, identified"
                 " once on all training clips (every 16th sample, mixed payloads, payload unknown, zero-phase"
                 f" acceleration; {t_fit:.1f} s), evaluated on each set's test clips)")
    lines.append("Where the twin stays below the paper's maxima (joint 1: no gravity load; joint 3: its gravity torque"
                 " is below joint 2's on this arm), the physics is kept plausible and the gap is printed instead.")
    return "\n".join(lines)


def _count(clips: Sequence[Clip], name: str, role: str) -> int:
    from benchmark.data.splits import in_set

    return sum(1 for c in clips if c.meta.role == role and in_set(c, name))


def cli_main(argv: list[str] | None = None) -> int:
    """``python -m benchmark twin [--seed S] [--noise-scale X] [--refresh] [--small]``: generate/reuse, summarise."""
    from benchmark.logs import configure_logging

    configure_logging()
    ap = argparse.ArgumentParser(prog="python -m benchmark twin", description=cli_main.__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise-scale", type=float, default=1.0, help="current-noise factor (sweeps: 1, 3, 6)")
    ap.add_argument("--refresh", action="store_true", help="regenerate even if cached")
    ap.add_argument("--small", action="store_true", help="a small twin (48 + 48 short clips), for a quick look")
    ap.add_argument("--cache", default=None, help="cache folder (default $TORQUEBENCH_CACHE or <repo>/.cache)")
    args = ap.parse_args(argv)
    if args.small:
        cfg = small_config(n_train=48, n_test=48, train_samples=1500, test_samples=(400, 600), seed=args.seed,
                           noise_scale=args.noise_scale)
    else:
        cfg = TwinConfig(seed=args.seed, noise_scale=args.noise_scale)
    info: dict = {}
    clips = load_twin(cfg, cache_dir=args.cache, refresh=args.refresh, info=info)
    how = "generated and cached" if info["generated"] else "loaded from the cache"
    print(f"dataset: {info['folder']}  ({how} in {info['seconds']:.1f} s)")
    print(twin_summary(clips, cfg))
    return 0
