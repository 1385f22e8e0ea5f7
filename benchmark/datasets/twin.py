"""The CURA6 twin as a dataset plugin: the embedded default, SIMULATED data (see :mod:`benchmark.data.twin`)."""

from __future__ import annotations

import logging

import numpy as np

from benchmark.config_schema import view
from benchmark.data.store import config_hash
from benchmark.datasets.base import Dataset, IdentificationRuns, PayloadPair
from benchmark.errors import ConfigError

logger = logging.getLogger(__name__)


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
        """The :class:`~benchmark.data.twin.TwinConfig` of the run, from the typed ``twin`` section
        (:func:`benchmark.config_schema.view`: ``twin.overrides`` is a model of the ``TwinConfig`` fields, each value
        of its field's type, tuples included; the fields the user set are given, values as written); values the
        ``TwinConfig`` itself refuses raise :class:`ConfigError`."""
        from benchmark.data.twin import TwinConfig

        tw = view(cfg, "twin")
        over = tw.overrides.model_dump(include=tw.overrides.model_fields_set)
        scale = float(tw.noise_scale if noise_scale is None else noise_scale)
        try:
            return TwinConfig(seed=tw.seed, noise_scale=scale, **over)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"twin.overrides {over}: {exc}") from exc

    def check_config(self, cfg: dict) -> None:
        from benchmark.data.splits import SETS

        splits = cfg["splits"]
        if not isinstance(splits, list) or not splits or any(x not in SETS for x in splits):
            raise ConfigError(f"config key 'splits' = {splits!r}: expected a non-empty JSON list of "
                              f"{', '.join(SETS)}")
        for kind in ("window_sweep", "noise_sweep"):
            if cfg[kind]["enabled"] and cfg[kind]["split"] not in splits:
                raise ConfigError(f"config key '{kind}.split' = {cfg[kind]['split']!r}: expected one of the run's "
                                  f"splits {splits}")
        self.twin_config(cfg)  # values the TwinConfig refuses

    def robot(self, cfg: dict):
        from identification.cura6 import cura6

        return cura6()

    def variants(self, cfg: dict) -> list[float]:
        sweep = view(cfg, "noise_sweep")
        return sorted({self.base_variant(cfg), *(sweep.scales if sweep.enabled else ())})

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

    def load(self, cfg: dict, scale: float) -> tuple[dict, str]:
        from benchmark.data.splits import paper_splits
        from benchmark.data.twin import load_twin

        tc = self.twin_config(cfg, scale)
        clips = load_twin(tc)
        so = view(cfg, "split_options")
        sp = paper_splits(clips, n_train=so.n_train, n_test=so.n_test, by=so.val_by)
        splits = {k: v for k, v in sp.items() if k in cfg["splits"]}
        logger.info(f"twin x{scale:g} noise: {len(clips)} clips (SIMULATED); "
                    + "; ".join(v.describe() for v in splits.values()))
        if scale == self.base_variant(cfg):
            self._clips, self._tc = clips, tc
        return splits, config_hash({"twin": tc.key(), "split": cfg["split_options"]})  # the values as written

    def extra_training_clips(self, cfg: dict, split, n: int) -> list:
        """``n`` training clips of ``split``'s set beyond its own: the twin's eligible training clips the split did
        not pick (in clip order), then new ones (training clip indices from ``n_train`` on, only those whose drawn
        speed and payload fall in the set; each clip is its own seeded draw, so the twin's other clips, the test
        clips among them, are unchanged). SIMULATED, like every twin clip."""
        from benchmark.data.splits import fits_set, in_set
        from benchmark.data.twin import clip_settings, simulate_clip, true_plant

        tc, used = self._tc, set(split.picked_train) | {c.meta.name for c in split.val}
        out = [c for c in self._clips if c.meta.role == "train" and in_set(c, split.name) and c.meta.name not in used]
        plant, k = None, tc.n_train
        while len(out) < n and k < tc.n_train + 64 * max(n, 1):
            _, speed, load, _ = clip_settings(tc, "train", k)
            if fits_set(split.name, speed, load):
                plant = plant or true_plant(tc)
                out.append(simulate_clip(tc, plant, "train", k))
            k += 1
        logger.info(f"twin: {len(out[:n])} training clips beyond split {split.name}'s own for the size sweep "
                    f"(SIMULATED; {max(0, k - tc.n_train)} new clip indices drawn)")
        return out[:n]

    def noise_free_torque(self, clip) -> np.ndarray | None:
        return clip.extra.get("tau_true")

    def base_variant(self, cfg: dict) -> float:
        return view(cfg, "twin").noise_scale

    def summary(self, cfg: dict) -> str | None:
        from benchmark.data.twin import twin_summary

        return twin_summary(self._clips, self._tc)

    # --- identification on the twin's own excitation runs ----------------------------------------------------------
    def identification_runs(self, cfg: dict, splits: dict, excitation=None) -> IdentificationRuns:
        """The excitation run simulated (``identification.periods`` periods of the optimised Fourier trajectory, a
        random feasible one without the excitation stage) with no payload, and a loaded copy for the payload;
        validation on each split's test clips (payload unknown to the model)."""
        from benchmark.data.twin import simulate_trajectory, true_plant

        idc = view(cfg, "identification")
        tc = self._tc
        plant = true_plant(tc)
        optimised = excitation is not None
        if excitation is None:
            from identification.excitation import random_feasible_trajectory

            excitation = random_feasible_trajectory(self.robot(cfg), harmonics=view(cfg, "excitation").harmonics,
                                                    rng=0)
        t = np.arange(int(idc.periods * excitation.period_s * tc.rate_hz)) / tc.rate_hz
        q, qd, qdd = excitation.sample(t)
        p_kg = idc.payload_kg
        runs = [simulate_trajectory(tc, plant, t, q, qd, qdd, payload_kg=m, seed=k) for k, m in enumerate((0.0, p_kg))]
        cut = self.cutoff_hz(cfg)
        header = (f"{self.label}. Identification on the twin's own excitation run ({idc.periods} periods of the "
                  f"{'optimised' if optimised else 'random feasible'} Fourier trajectory, {len(t)} "
                  f"samples at {tc.rate_hz:g} Hz, no payload, zero-phase {cut:g} Hz acceleration); validation on "
                  "each split's test clips, pooled and per split (payload unknown to the model); the prior row is "
                  "the nominal model; tau_true is the twin's noise-free torque.")
        masses = [plant.robot.model.inertias[j].mass for j in range(1, plant.robot.n + 1)]
        return IdentificationRuns(
            title="Identification on the twin's excitation run (SIMULATED)", train=[runs[0]],
            validation={name: list(sp.test) for name, sp in splits.items()}, header=header, cutoff_hz=cut,
            reference_labels={"tau_true": "tau_true (noise-free)"}, prior_label="prior (nominal CURA6)",
            payload=(PayloadPair("loaded vs unloaded run of the excitation trajectory", runs[0], runs[1], p_kg,
                                 "true"),),
            footer=("true link masses [kg] (twin ground truth) " + " ".join(f"{x:.2f}" for x in masses),))
