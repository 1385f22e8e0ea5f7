"""The CURA6 twin as a dataset plugin: the embedded default, SIMULATED data (see :mod:`benchmark.data.twin`)."""

from __future__ import annotations

import time
from dataclasses import fields

import numpy as np

from benchmark.data.store import config_hash
from benchmark.datasets.base import Dataset
from benchmark.errors import ConfigError
from benchmark.store import atomic_write_json


class TwinDataset(Dataset):
    """CURA6 twin: the paper's three splits, every noise scale of the run's noise sweep."""

    name = "twin"
    simulated = True
    config_section = "twin"
    paper_reference = True
    default_output = True

    @property
    def label(self) -> str:
        return "SIMULATED data (CURA6 twin)"

    def twin_config(self, cfg: dict, noise_scale: float | None = None):
        """The :class:`~benchmark.data.twin.TwinConfig` of the run (``twin.overrides`` checked against its fields)."""
        from benchmark.data.twin import TwinConfig

        over = dict(cfg["twin"]["overrides"])
        valid = {f.name: f for f in fields(TwinConfig)}
        bad = sorted(set(over) - set(valid))
        if bad:
            raise ConfigError(f"unknown config key(s) twin.overrides.{bad}; valid: {sorted(valid)}")
        for k, v in over.items():
            if isinstance(v, list):
                over[k] = tuple(v)
        scale = float(cfg["twin"]["noise_scale"] if noise_scale is None else noise_scale)
        try:
            return TwinConfig(seed=cfg["twin"]["seed"], noise_scale=scale, **over)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"twin.overrides {over}: {exc}") from exc

    def check_config(self, cfg: dict) -> None:
        from benchmark.data.splits import SETS
        from benchmark.data.twin import TwinConfig

        splits = cfg["splits"]
        if not isinstance(splits, list) or not splits or any(x not in SETS for x in splits):
            raise ConfigError(f"config key 'splits' = {splits!r}: expected a non-empty JSON list of "
                              f"{', '.join(SETS)}")
        for kind in ("window_sweep", "noise_sweep"):
            if cfg[kind]["enabled"] and cfg[kind]["split"] not in splits:
                raise ConfigError(f"config key '{kind}.split' = {cfg[kind]['split']!r}: expected one of the run's "
                                  f"splits {splits}")
        self.twin_config(cfg)  # unknown fields and values the TwinConfig refuses
        defaults = TwinConfig()
        for k, v in cfg["twin"]["overrides"].items():
            d = getattr(defaults, k)
            if isinstance(d, bool) != isinstance(v, bool) or (
                    isinstance(d, (int, float)) and not isinstance(v, (int, float))) or (
                    isinstance(d, tuple) and not isinstance(v, (list, tuple))):
                raise ConfigError(f"config key 'twin.overrides.{k}' = {v!r}: expected a value like the default "
                                  f"{d!r} ({type(d).__name__})")

    def robot(self, cfg: dict):
        from identification.robot import cura6

        return cura6()

    def variants(self, cfg: dict) -> list[float]:
        scales = [float(cfg["twin"]["noise_scale"])]
        if cfg["noise_sweep"]["enabled"]:
            scales += [float(s) for s in cfg["noise_sweep"]["scales"]]
        return sorted(set(scales))

    def split_names(self, cfg: dict) -> list[str]:
        return list(cfg["splits"])

    def default_split(self, cfg: dict) -> str:
        return cfg["splits"][0]

    def split_title(self, name: str) -> tuple[str, str]:
        from benchmark.data.splits import SETS

        if name in SETS:
            return SETS[name].table, SETS[name].title
        return "", name

    def rate_hz(self, cfg: dict) -> float:
        return float(self.twin_config(cfg).rate_hz)

    def load(self, cfg: dict, scale: float, log=print) -> tuple[dict, str]:
        from benchmark.data.splits import paper_splits
        from benchmark.data.twin import load_twin

        tc = self.twin_config(cfg, scale)
        clips = load_twin(tc)
        so = cfg["split_options"]
        sp = paper_splits(clips, n_train=so["n_train"], n_test=so["n_test"], by=so["val_by"])
        splits = {k: v for k, v in sp.items() if k in cfg["splits"]}
        log(f"twin x{scale:g} noise: {len(clips)} clips (SIMULATED); "
            + "; ".join(v.describe() for v in splits.values()))
        if scale == float(cfg["twin"]["noise_scale"]):
            self._clips, self._tc = clips, tc
        return splits, config_hash({"twin": tc.key(), "split": so})

    def noise_free_torque(self, clip) -> np.ndarray | None:
        return clip.extra.get("tau_true")

    def summary(self, runner) -> str | None:
        from benchmark.data.twin import twin_summary

        return twin_summary(self._clips, self._tc)

    # --- identification on the twin's own excitation runs ----------------------------------------------------------
    def identification(self, runner) -> dict:
        """Simulate the excitation run (and a loaded copy), identify every variant, validate on the test clips of
        each split, estimate the payload."""
        from benchmark.data.preprocess import prepare
        from benchmark.data.twin import simulate_trajectory, true_plant
        from benchmark.stages.identification import VARIANTS, format_identification, identify_variant
        from identification.payload import identify_payload

        cfg = runner.cfg
        idc = cfg["identification"]
        tc = self._tc
        plant = true_plant(tc)
        robot = runner.robot
        cutoff = self.cutoff_hz(cfg)
        exc = getattr(runner, "excitation", None)
        if exc is None:
            from identification.excitation import random_feasible_trajectory

            traj = random_feasible_trajectory(robot, harmonics=cfg["excitation"]["harmonics"], rng=0)
            sample, period = traj.sample, traj.period_s
        else:
            sample, period = exc.sample, exc.period_s
        t = np.arange(int(idc["periods"] * period * tc.rate_hz)) / tc.rate_hz
        q, qd, qdd = sample(t)
        runs = {m: prepare(simulate_trajectory(tc, plant, t, q, qd, qdd, payload_kg=m, seed=k), filter="zero_phase",
                           cutoff_hz=cutoff)
                for k, m in enumerate((0.0, float(idc["payload_kg"])))}
        run0 = runs[0.0]
        test_sets = {name: [prepare(c, filter="zero_phase", cutoff_hz=cutoff) for c in sp.test]
                     for name, sp in runner.splits[float(cfg["twin"]["noise_scale"])].items()}
        header = ["SIMULATED data (CURA6 twin). Identification on the twin's own excitation run "
                  f"({idc['periods']} periods of the optimised Fourier trajectory, {len(t)} samples at "
                  f"{tc.rate_hz:g} Hz, no payload, zero-phase {cutoff:g} Hz acceleration); validation on each split's "
                  "test clips (payload unknown to the model). Error = MAE / max |tau| of the joint in the split [%]; "
                  "RMS = RMSE / RMS torque [%]; rel = 100 ||e||_F / ||tau||_F."]
        models, validation = {}, {}
        for label, method, fric in VARIANTS:
            t0 = time.perf_counter()
            entry, val = identify_variant(robot, run0, method, fric, test_sets)
            entry["fit_s"] = time.perf_counter() - t0
            models[label], validation[label] = entry, val
        lines = header + [""] + format_identification(models, robot.n)
        true_masses = [plant.robot.model.inertias[j].mass for j in range(1, robot.n + 1)]
        lines.append("true link masses [kg] (twin ground truth) " + " ".join(f"{x:.2f}" for x in true_masses))
        p_kg = float(idc["payload_kg"])
        runl = runs[p_kg]
        est = identify_payload(robot, (run0.q, run0.qd, run0.qdd, run0.tau), (runl.q, runl.qd, runl.qdd, runl.tau),
                               friction="viscous_coulomb")
        lines.append(f"payload from a loaded and an unloaded run of the same trajectory: {est.mass:.3f} +- "
                     f"{est.mass_se:.3f} kg (true {p_kg:g} kg, {100 * (est.mass / p_kg - 1):+.1f}%), com "
                     f"[{', '.join(f'{x:.3f}' for x in est.com)}] m")
        text = "\n".join(lines)
        runner.log(text)
        res = {"title": "Identification on the twin's excitation run (SIMULATED)", "text": text,
               "validation": validation, "models": models,
               "payload": {"mass_kg": est.mass, "mass_se_kg": est.mass_se, "true_kg": p_kg,
                           "com_m": est.com.tolist()}}
        atomic_write_json(runner.out / "identification.json", res)
        return res

