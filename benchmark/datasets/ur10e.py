"""The UR10e recordings as a dataset plugin: MEASURED data (see :mod:`benchmark.data.ur10e` and its PROVENANCE).

Splits that separate regimes (``ur10e.splits``; every ``ur10e.decimate``-th sample, 100 Hz / 4 = 25 Hz by default):

* ``excitation_iid`` (in-distribution): the 18 unloaded excitation runs of ``identification_data/``, leave-runs-out
  over ``ur10e.folds`` rotating folds (:func:`benchmark.data.splits.run_folds`: whole runs, the sorted names dealt
  round-robin); fold i tests on its runs and trains on the others. Unit splits ``excitation_iid~fold1..k``; the
  tables show the mean over folds with the fold spread beside the seed spread.
* one training on all 18 unloaded runs (unit split ``transfer``), scored in three test parts, each its own table:
  ``motion_transfer`` (the point-to-point validation trajectory, the source's own validation run),
  ``motion_transfer_jointwise`` (the six one-joint-at-a-time runs of ``jointwise_motion/``, motion never seen in
  training) and ``load_transfer`` (the 4 loaded excitation runs, 2.6-2.8 kg: the payload is unknown to every
  predictor -- no predictor's input holds it, and the classical models identify on unloaded runs only, as the
  paper's multi-load sets).

Validation (early stopping, ridge weights, gates, kernel hyperparameters): ``split_options.val_by``, ``"clip"`` by
default: whole held-out training runs (leave-run-out, every 5th run); ``"block"``: the last 20 % of every run.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmark.data.store import config_hash
from benchmark.data.ur10e import require_root
from benchmark.datasets.base import ContactRecordings, Dataset, IdentificationRuns, PayloadPair
from benchmark.errors import ConfigError

logger = logging.getLogger(__name__)

#: the regime splits (``ur10e.splits``) -> their title
SPLITS = {
    "excitation_iid": "UR10e excitation runs, leave-runs-out folds (unloaded, in-distribution)",
    "motion_transfer": "UR10e unloaded excitation runs -> point-to-point validation trajectory (motion transfer)",
    "load_transfer": "UR10e unloaded excitation runs -> loaded excitation runs, 2.6-2.8 kg (load transfer)",
}
#: the test parts the ``transfer`` training is scored on: part -> (regime, title)
PARTS = {
    "motion_transfer": ("motion_transfer", SPLITS["motion_transfer"]),
    "motion_transfer_jointwise": ("motion_transfer", "UR10e unloaded excitation runs -> one-joint-at-a-time runs "
                                                     "(motion transfer)"),
    "load_transfer": ("load_transfer", SPLITS["load_transfer"]),
}
#: which regime split a part belongs to (``ur10e.splits`` names regime splits)
PART_OF = {"motion_transfer": "motion_transfer", "motion_transfer_jointwise": "motion_transfer",
           "load_transfer": "load_transfer"}
TRANSFER = "transfer"
IID = "excitation_iid"


class UR10eDataset(Dataset):
    name = "ur10e"
    simulated = False
    config_section = "ur10e"

    @property
    def label(self) -> str:
        return "MEASURED data (UR10e)"

    def root(self, cfg: dict) -> Path:
        from benchmark.data.ur10e import default_root

        return Path(cfg["ur10e"]["root"]) if cfg["ur10e"]["root"] else default_root()

    def gains(self, cfg: dict):
        from benchmark.data.ur10e import GAIN_SETS

        return GAIN_SETS[cfg["ur10e"]["gains"]]

    def check_config(self, cfg: dict) -> None:
        """What the typed ``ur10e`` section (:mod:`benchmark.config_schema`: gains, decimate, folds, split names)
        leaves: at least one split."""
        if not cfg["ur10e"]["splits"]:
            raise ConfigError(f"config key 'ur10e.splits' = []; expected a non-empty list of {', '.join(SPLITS)}")

    def robot(self, cfg: dict):
        from identification.urdf import from_urdf

        return from_urdf(self.root(cfg) / "ur10e.urdf", drive_gain=self.gains(cfg), name="ur10e")

    def split_names(self, cfg: dict) -> list[str]:
        """The unit splits: the folds of ``excitation_iid``, then ``transfer`` (scored in its test parts)."""
        from benchmark.data.splits import fold_name

        u = cfg["ur10e"]
        out = [fold_name(IID, i) for i in range(1, int(u["folds"]) + 1)] if IID in u["splits"] else []
        if any(p in u["splits"] for p in ("motion_transfer", "load_transfer")):
            out.append(TRANSFER)
        return out

    def default_split(self, cfg: dict) -> str:
        names = self.split_names(cfg)
        return TRANSFER if TRANSFER in names else names[0]

    def split_title(self, name: str) -> tuple[str, str]:
        from benchmark.data.splits import parse_fold

        base, fold = parse_fold(name)
        if base == IID:
            return "", SPLITS[IID] + (f", fold {fold}" if fold is not None else "")
        if name in PARTS:
            return "", PARTS[name][1]
        return "", "UR10e unloaded excitation runs -> " + ", ".join(PARTS)

    def rate_hz(self, cfg: dict) -> float:
        return 100.0 / int(cfg["ur10e"]["decimate"])

    def load(self, cfg: dict, scale: float) -> tuple[dict, str]:
        from benchmark.data.splits import Split, train_validation
        from benchmark.data.ur10e import payload_of
        from benchmark.ur10e_identification import VALIDATION_FILE, identification_files

        root = require_root(self.root(cfg))
        step = int(cfg["ur10e"]["decimate"])

        def one(p: Path, role: str):
            return self._clip(cfg, p, step=step, role=role)

        from benchmark.data.splits import fold_splits

        u = cfg["ur10e"]
        by = cfg["split_options"]["val_by"]
        unloaded = [one(p, "train") for p in identification_files(root)]
        splits: dict[str, Split] = {}
        if IID in u["splits"]:
            splits.update(fold_splits(unloaded, IID, int(u["folds"]), by, rule=f"UR10e (MEASURED) unloaded "
                                      f"excitation runs, every {step}th sample,", regime="in_distribution"))
        parts = [p for p in PARTS if PART_OF[p] in u["splits"]]
        if parts:
            files = {"motion_transfer": [root / VALIDATION_FILE],
                     "motion_transfer_jointwise": sorted((root / "jointwise_motion").glob("*.csv")),
                     "load_transfer": [p for p in sorted((root / "identification_data").glob("*.csv"))
                                       if payload_of(p.name) != 0.0]}
            test_parts = {}
            for p in parts:
                if not files[p]:
                    raise FileNotFoundError(f"UR10e split part {p!r}: no files in {root} (see PROVENANCE.md)")
                test_parts[p] = [one(f, "test") for f in files[p]]
            train, val = train_validation(unloaded, by, 0.2)
            first = next(iter(test_parts.values()))
            splits[TRANSFER] = Split(
                name=TRANSFER, train=train, val=val, test=first, val_mode=by, test_parts=test_parts,
                rule=f"UR10e (MEASURED): the {len(unloaded)} unloaded excitation runs -> {', '.join(parts)}, every "
                     f"{step}th sample; no predictor is told the payload",
                picked_train=[c.meta.name for c in unloaded], regime=PARTS[parts[0]][0],
                part_regimes={p: PARTS[p][0] for p in parts})
        for sp in splits.values():
            logger.info(sp.describe())
        return splits, config_hash({"ur10e": cfg["ur10e"], "root": str(root.resolve()), "val_by": by})

    def _clip(self, cfg: dict, path: Path, step: int = 1, role: str = ""):
        """One recording, repaired (every dropped row logged), torque = gain x current, every
        ``step``-th sample."""
        from benchmark.data.ur10e import load_ur10e_csv_report

        clip, report = load_ur10e_csv_report(path, repair=True, gains=self.gains(cfg))
        if report.dropped_rows:
            logger.warning(str(report))
        if step == 1 and not role:
            return clip
        sl = slice(0, None, step)
        return replace(clip, t=clip.t[sl], q=clip.q[sl], qd=clip.qd[sl], current=clip.current[sl],
                       tau=clip.tau[sl], extra={k: v[sl] for k, v in clip.extra.items()},
                       meta=replace(clip.meta, role=role) if role else clip.meta)

    def identification_runs(self, cfg: dict, splits: dict, excitation=None) -> IdentificationRuns:
        """Every unloaded excitation run at the full 100 Hz; validation on the point-to-point run (never fitted);
        reflected rotor inertia; the vendor's ``tau_des`` as a reference row; the payload from the 14-harmonic
        unloaded/loaded pair (the 15-harmonic pair as a cross-check)."""
        from benchmark.ur10e_identification import (
            PAYLOAD_PAIR,
            PAYLOAD_PAIR_CHECK,
            STATED_PAYLOAD_KG,
            VALIDATION_FILE,
            identification_files,
        )

        root = require_root(self.root(cfg))
        files = identification_files(root)
        cut = self.cutoff_hz(cfg)
        gains = cfg["ur10e"]["gains"]
        pairs = tuple(PayloadPair(f"{Path(b).stem} vs {Path(a).stem} (gains {gains})" + (", cross-check" if k else ""),
                                  self._clip(cfg, root / a), self._clip(cfg, root / b), STATED_PAYLOAD_KG)
                      for k, (a, b) in enumerate((PAYLOAD_PAIR, PAYLOAD_PAIR_CHECK)))
        header = (f"{self.label}. Identification on the {len(files)} unloaded excitation runs (100 Hz, torque = "
                  f"{gains} gains x current, zero-phase {cut:g} Hz acceleration, reflected rotor inertia); "
                  f"validation on {Path(VALIDATION_FILE).name}, never used for fitting; the prior row is the URDF's "
                  "own model; 'vendor tau_des' is the controller's own model (rigid body + rotor, no friction).")
        return IdentificationRuns(
            title="UR10e identification (MEASURED)", train=[self._clip(cfg, f) for f in files],
            validation={"point-to-point": [self._clip(cfg, root / VALIDATION_FILE)]}, header=header,
            cutoff_hz=cut, rotor_inertia=True, reference_labels={"tau_des": "vendor tau_des"}, payload=pairs)

    def contact_recordings(self, cfg: dict, rate_hz: float) -> ContactRecordings | None:
        """The push recordings of ``collision/`` at ``rate_hz`` (every k-th sample) with their labels
        (:func:`benchmark.datasets.ur10e_contacts.push_labels`, the run's gain set); None where the folder has none."""
        from benchmark.datasets.ur10e_contacts import collision_files, push_labels

        root = self.root(cfg)
        files = collision_files(root)
        if not files:
            return None
        labels = push_labels(root, cfg["ur10e"]["gains"])
        clips = []
        for f in files:
            clip = self._clip(cfg, f)
            native = 1.0 / float(np.median(np.diff(clip.t)))
            clips.append(self._clip(cfg, f, step=max(1, int(round(native / rate_hz))),
                                    role="test"))
        return ContactRecordings(clips=clips, files=[f.name for f in files], labels=labels, label=self.label,
                                 title="the labelled UR10e push episodes (collision/ recordings, labels: "
                                       "benchmark.detection.labels)",
                                 table="ur10e_pushes", reference_row="momentum observer (UR10e model)",
                                 reference_runs="UR10e excitation runs")
