"""A dataset folder as a dataset plugin: any serial arm, MEASURED or SIMULATED as its manifest says.

``python -m benchmark run --dataset path/to/folder`` runs the whole benchmark on it. The folder holds the robot's
URDF, one file per clip in the generic schema (:mod:`benchmark.data.generic`: CSV with a header or Parquet; ``t``
[s], ``q1..qn`` [rad], ``qd1..qdn`` [rad/s], ``tau1..taun`` [Nm] and/or ``i1..in`` [A]; optional ``qdd1..qdn``
[rad/s^2] and ``tau_true1..n`` [Nm]) and a manifest, ``dataset.json`` or ``dataset.toml`` (TOML needs Python >= 3.11,
``tomllib``). The manifest format, with an example, is in ``docs/datasets.md``; :func:`parse_manifest` checks it and
every error names the manifest file and the key.

* **Robot**: :func:`identification.urdf.from_urdf` on ``robot.urdf`` with the manifest's ``drive_gains`` [Nm/A],
  ``lock_joints``, ``base_link`` / ``tip_link`` and ``remove_bodies``; it is the classical predictors' prior.
* **Clips**: each has a role -- ``train`` and ``test`` (the predictors' splits), ``identification`` and
  ``validation`` (the identification stage) -- and optional speed [% of the joint velocity limits] and load [kg]
  labels, which split rules select on.
* **Splits**: named; each part (``train``, ``test``) is a list of clip names or a rule on role and labels. The
  early-stopping validation is 20 % (``validation.fraction``) of the training clips, whole clips (``"clip"``: every
  5th) or the last 20 % of each (``"block"``); per split, manifest-wide, or the config's ``split_options.val_by``.
* **Acceleration**: the low-pass cut-off is a dataset setting (``acceleration.cutoff_hz``, default the config's
  ``preprocess.cutoff_hz``); the order must be the preprocessing's (2). Clips with ``qdd1..qdn`` columns use those
  instead of differentiating, for the identification stage and for every predictor's windows (such a clip enters
  its split already prepared, :class:`benchmark.data.preprocess.Prepared`, so the unit's filter does not apply to
  it); the run's log, the summary and the identification text say so.
* **Identification stage**: every variant of :data:`benchmark.clip_identification.VARIANTS` on the
  ``identification`` clips, validated on the ``validation`` clips, beside the URDF's own model (the prior row); the
  core is :mod:`benchmark.clip_identification`. Without identification clips the default split's training clips are used
  (and its test clips without validation clips); the text says so.
* **Noise floor**: with ``simulated: true`` and ``tau_true1..n`` columns, :meth:`FolderDataset.noise_free_torque`.
* **Checked before the run starts** (:meth:`FolderDataset.load`, called before the run takes its lock): every file
  is a path inside the folder, no two clips name the same file (resolved path) or hold the same content (SHA-256),
  every clip in the schema at ``rate_hz``, every split's clips long enough, enough identification samples.
* **Resampling**: ``resample_hz`` (below ``rate_hz``) runs everything at that rate; each clip goes through the causal
  anti-alias filter of :func:`benchmark.data.preprocess.resample` first; the log, summary and identification text
  say so.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.data.store import config_hash
from benchmark.datasets.base import Dataset, IdentificationRuns
from benchmark.datasets.manifest import (  # noqa: F401 (the manifest's schema and checks, re-exported)
    ACCEL_KEYS,
    CLIP_KEYS,
    FORMAT_VERSION,
    MANIFEST_NAMES,
    ROBOT_KEYS,
    ROLES,
    RULE_KEYS,
    SPLIT_KEYS,
    SUPPORTED_ORDER,
    TOP_KEYS,
    VALIDATION_KEYS,
    ClipSpec,
    Manifest,
    ManifestError,
    Rule,
    SplitSpec,
    describe_part,
    find_manifest,
    parse_manifest,
    read_manifest,
    select,
)
from benchmark.errors import ConfigError

logger = logging.getLogger(__name__)

#: how resampled clips were made, for the log, the summary and the identification text
RESAMPLE_TEXT = "causal elliptic anti-alias filter, benchmark.data.preprocess.resample"


def _column_names(path: Path) -> list[str]:
    """Column names of a clip file from its header line (CSV) or schema (Parquet), without reading the data; []
    when unreadable (the loader reports that file properly)."""
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names)
        with open(path, encoding="utf-8-sig", errors="replace") as fh:
            for line in fh:
                if line.strip():
                    return [x.strip() for x in line.split(",")]
    except Exception:  # noqa: BLE001 - a look-ahead only; load() raises the real error
        return []
    return []


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


# --- the plugin ----------------------------------------------------------------------------------------------------
class FolderDataset(Dataset):
    """A dataset folder (module docstring); ``simulated`` and ``label`` come from its manifest."""

    name = "folder"
    config_section = None

    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        self.manifest_path = find_manifest(self.root)
        self.manifest = parse_manifest(read_manifest(self.manifest_path), self.manifest_path, self.root)
        self.simulated = self.manifest.simulated  # type: ignore[misc]  # per instance: the manifest says
        self._robot = None
        self._clips: dict | None = None  # clip name -> Clip (raw, extras grouped)
        self._qdd_given: list[str] = []

    @property
    def label(self) -> str:
        return self.manifest.label

    def describe(self) -> dict[str, Any]:
        m = self.manifest
        qdd = list(self._qdd_given) if self._clips is not None else [
            c.name for c in m.clips if "qdd1" in _column_names(m.root / c.file)]
        return {"name": self.name, "dataset": m.name, "simulated": self.simulated, "label": self.label,
                "path": str(self.root), "manifest": str(self.manifest_path), "rate_hz": m.run_rate_hz,
                "recorded_rate_hz": m.rate_hz, "resample_hz": m.resample_hz, "qdd_given": qdd}

    # --- the protocol ------------------------------------------------------------------------------------------
    def robot(self, cfg: dict | None = None):
        """The URDF's model with the manifest's gains, locked joints, sub-chain and removed bodies (cached)."""
        if self._robot is None:
            from identification.urdf import from_urdf

            m = self.manifest
            try:
                robot = from_urdf(m.urdf, name=m.robot_name, base_link=m.base_link, tip_link=m.tip_link,
                                  lock_joints=m.lock_joints, remove_bodies=m.remove_bodies, package_dirs=[m.root])
            except (ValueError, FileNotFoundError) as exc:
                raise ManifestError(f"{m.file}: key 'robot': {exc}") from exc
            if m.drive_gains is not None:
                g = np.asarray(m.drive_gains, float)
                if g.size == 1:
                    g = np.full(robot.n, g[0])
                if g.size != robot.n:
                    raise ManifestError(f"{m.file}: key 'robot.drive_gains' has {g.size} values, the robot of "
                                        f"{m.urdf.name} has {robot.describe_joints()} (one gain per joint, or one "
                                        "for all) [Nm/A]")
                robot = replace(robot, drive_gain=g)
            self._robot = robot
        return self._robot

    def split_names(self, cfg: dict) -> list[str]:
        """The manifest's splits, a folded one as its folds ``<name>~fold1..k``."""
        from benchmark.data.splits import fold_name

        out = []
        for name, sp in self.manifest.splits.items():
            out += [fold_name(name, i) for i in range(1, sp.folds + 1)] if sp.folds else [name]
        return out

    def split_title(self, name: str) -> tuple[str, str]:
        from benchmark.data.splits import parse_fold

        base, fold = parse_fold(name)
        sp = self.manifest.splits.get(name) or self.manifest.splits.get(base)
        if sp is None:
            return "", name
        return "", sp.title + (f", fold {fold} of {sp.folds}" if fold is not None and name not in
                               self.manifest.splits else "")

    def split_clips(self, name: str) -> tuple[SplitSpec, list[str], list[str]]:
        """``(spec, training clip names, test clip names)`` of split ``name`` (a fold ``<base>~fold<i>`` of a
        folded split: its fold of the pool tests, the rest of the pool trains, whole clips)."""
        from benchmark.data.splits import parse_fold, run_folds

        m = self.manifest
        if name in m.splits and not m.splits[name].folds:
            sp = m.splits[name]
            return sp, select(m.clips, sp.train), select(m.clips, sp.test)
        base, fold = parse_fold(name)
        sp = m.splits.get(base)
        if sp is None or not sp.folds or fold is None or not 1 <= fold <= sp.folds:
            raise ManifestError(f"{m.file}: no split {name!r}; splits: {', '.join(self.split_names({}))}")
        pool = select(m.clips, sp.train)
        test = run_folds(pool, sp.folds)[fold - 1]
        return sp, [n for n in pool if n not in test], list(test)

    def rate_hz(self, cfg: dict) -> float:
        """The run's rate [Hz]: the manifest's ``resample_hz`` where given, else its ``rate_hz``."""
        return self.manifest.run_rate_hz

    def cutoff_hz(self, cfg: dict) -> float:
        """The manifest's ``acceleration.cutoff_hz`` [Hz], else the config's ``preprocess.cutoff_hz``."""
        c = self.manifest.cutoff_hz
        return float(cfg["preprocess"]["cutoff_hz"]) if c is None else c

    def check_config(self, cfg: dict) -> None:
        cut = self.cutoff_hz(cfg)
        if cut >= self.manifest.run_rate_hz / 2:
            raise ConfigError(f"config key 'preprocess.cutoff_hz' = {cut:g} Hz: must be below the Nyquist frequency "
                              f"{self.manifest.run_rate_hz / 2:g} Hz of dataset {self.manifest.file} (or set "
                              "'acceleration.cutoff_hz' in the manifest)")

    def noise_free_torque(self, clip) -> np.ndarray | None:
        """The clip's ``tau_true1..n`` columns [Nm] when the manifest says the data are simulated, else None."""
        if not self.simulated:
            return None
        extra = getattr(clip, "extra", None)
        return extra.get("tau_true") if extra is not None else getattr(clip, "tau_true", None)

    # --- loading -------------------------------------------------------------------------------------------------
    def clips(self) -> dict:
        """Every clip of the manifest (name -> :class:`benchmark.data.schema.Clip`), loaded once and checked: the
        generic schema, the sample rate, drive gains where a file holds current only; resampled to ``resample_hz``
        where the manifest gives it (:func:`benchmark.data.preprocess.resample_clip`)."""
        if self._clips is not None:
            return self._clips
        from benchmark.clip_identification import load_clip
        from benchmark.data.preprocess import resample_clip
        from benchmark.data.schema import BadInputError, ClipMeta

        m = self.manifest
        robot = self.robot()
        for note in robot.notes:  # locked joints, unspecified limits, links without <inertial>
            logger.info(f"{m.urdf.name}: {note}")
        out = {}
        for spec in m.clips:
            path = m.root / spec.file
            meta = ClipMeta(robot=robot.name, name=spec.name, payload_kg=spec.load_kg, speed_pct=spec.speed_pct,
                            role=spec.role, source=str(path))
            clip = load_clip(path, robot, repair=m.repair, meta=meta,
                             gains_from=None if m.drive_gains else f"{m.file} key 'robot.drive_gains'")
            if len(clip) > 2:
                dt = float(np.median(np.diff(clip.t)))
                if abs(dt * m.rate_hz - 1.0) > 0.02:
                    ms = abs(dt * m.rate_hz / 1000.0 - 1.0) <= 0.02
                    raise BadInputError(f"{path}: median time step {dt:.6g} s ({1 / dt:.4g} Hz), but {m.file} key "
                                        f"'rate_hz' = {m.rate_hz:g} Hz" + (
                                            f"; column 't' looks like milliseconds (a step of {dt:.6g} ms): t must "
                                            "be in seconds [s]" if ms else ""))
            if m.resample_hz is not None:
                clip = resample_clip(clip, m.resample_hz)
            if "qdd" in clip.extra:
                self._qdd_given.append(spec.name)
            out[spec.name] = clip
        if self._qdd_given:
            logger.info(f"{m.name}: qdd columns given in {len(self._qdd_given)} clip(s) "
                        f"({', '.join(self._qdd_given)}): they are the acceleration there, used instead of "
                        "differentiating the velocity (every task, no filter)")
        if m.resample_hz is not None:
            logger.info(f"{m.name}: every clip resampled from {m.rate_hz:g} Hz to {m.resample_hz:g} Hz "
                        f"({RESAMPLE_TEXT})")
        self._clips = out
        return out

    def _identification_clips(self, cfg: dict, clips: dict) -> tuple[list, list, list[str]]:
        """``(identification clips, validation clips, notes)`` of the identification stage: the roles, else the
        default split's training / test clips (the notes say so)."""
        ident = [c for c in clips.values() if c.meta.role == "identification"]
        valid = [c for c in clips.values() if c.meta.role == "validation"]
        default = self.default_split(cfg)
        notes = []
        if not ident:
            ident = [clips[n] for n in self.split_clips(default)[1]]
            notes.append(f"no identification clips in the manifest: identified on the training clips of split "
                         f"{default!r}")
        if not valid:
            valid = [clips[n] for n in self.split_clips(default)[2]]
            notes.append(f"no validation clips in the manifest: validated on the test clips of split {default!r}")
        return ident, valid, notes

    def _check_identification(self, cfg: dict, clips: dict) -> None:
        """Enough identification samples for every variant of the identification stage (``BadInputError``
        naming the clips' files otherwise), checked with the dataset, before any stage runs."""
        from benchmark.clip_identification import VARIANTS
        from benchmark.data.schema import BadInputError
        from identification.friction import friction_model
        from identification.identify import Layout
        from identification.regressor import DEFAULT_COULOMB_EPS

        n = self.robot().n
        ident, valid, _ = self._identification_clips(cfg, clips)
        label, p = max(((lbl, Layout(n, friction_model(f)[0], False, DEFAULT_COULOMB_EPS).p)
                        for lbl, _, f in VARIANTS), key=lambda x: x[1])
        rows = sum(len(c) for c in ident)
        if rows * n < p:
            files = ", ".join(f"{c.meta.source} ({len(c)} samples)" for c in ident)
            raise BadInputError(f"{files}: the identification clips hold {rows} samples x {n} joints < the {p} "
                                f"parameters of {label}; the identification stage needs at least {-(-p // n)} "
                                "samples (many more to identify anything)")
        short = [c for c in valid if len(c) < 2]
        if short:
            raise BadInputError(f"{short[0].meta.source}: validation clip {short[0].meta.name!r} has {len(short[0])} "
                                "sample(s); the identification stage scores on at least 2")

    def _prepared_if_given(self, clip):
        """A clip with ``qdd`` columns as an already prepared clip (its acceleration used as given), else as is."""
        if "qdd" not in clip.extra:
            return clip
        from benchmark.data.preprocess import Prepared

        return Prepared(t=np.asarray(clip.t, float), q=np.asarray(clip.q, float), qd=np.asarray(clip.qd, float),
                        qdd=np.asarray(clip.extra["qdd"], float), tau=np.asarray(clip.tau, float),
                        filter="given (qdd columns)", cutoff_hz=float("nan"), name=clip.meta.name,
                        tau_true=clip.extra.get("tau_true"))

    def build_splits(self, cfg: dict) -> dict:
        """``{name: Split}`` of raw clips (clips with qdd columns already prepared), 80/20 train/validation."""
        from benchmark.data.schema import BadInputError
        from benchmark.data.splits import Split, parse_fold, train_validation
        from benchmark.data.windows import max_window

        m = self.manifest
        clips = self.clips()
        need = max_window(cfg) + 2
        out = {}
        for name in self.split_names(cfg):
            sp, train_names, test_names = self.split_clips(name)
            by = sp.validation or m.val_by or cfg["split_options"]["val_by"]
            picked = [clips[n] for n in train_names]
            if by == "clip":
                if len(picked) < 2:
                    raise ManifestError(f"{m.file}: key 'splits.{name}.train' selects {len(picked)} clip, too few "
                                        f"for whole-clip validation; set 'splits.{name}.validation' = \"block\"")
            train, val = train_validation(picked, by, m.val_fraction)
            test = [clips[n] for n in test_names]
            for c in train + val + test:
                if len(c) < need:
                    raise BadInputError(f"{c.meta.source}: clip {c.meta.name!r} of split {name!r} has {len(c)} "
                                        f"samples, fewer than the {need} the run needs (longest window + 2)")
            fold = parse_fold(name)[1] if sp.folds else None
            rule = (f"train {describe_part(sp.train)} -> test {describe_part(sp.test)}" if not sp.folds else
                    f"{describe_part(sp.train)}, fold {fold} of {sp.folds}: test clips {', '.join(test_names)}")
            out[name] = Split(name=name, train=[self._prepared_if_given(c) for c in train],
                              val=[self._prepared_if_given(c) for c in val],
                              test=[self._prepared_if_given(c) for c in test], val_mode=by, rule=rule,
                              picked_train=list(train_names), regime=sp.regime, fold=fold, n_folds=sp.folds)
        return out

    def load(self, cfg: dict, scale: float) -> tuple[dict, str]:
        """Every file checked (the run calls this before it takes its lock): no two clips with the same content,
        every clip in the schema, every split and the identification stage's clips usable."""
        m = self.manifest
        files = {c.name: _file_digest(m.root / c.file) for c in m.clips}
        seen: dict[str, int] = {}
        for k, c in enumerate(m.clips):
            j = seen.setdefault(files[c.name], k)
            if j != k:
                raise ManifestError(f"{m.file}: key 'clips[{k}].file' = {c.file!r} has the same content as "
                                    f"clips[{j}].file = {m.clips[j].file!r} (sha256 {files[c.name]}): one recording in "
                                    "two clips could put it on both sides of a split; keep one (see docs/datasets.md)")
        splits = self.build_splits(cfg)
        if cfg["identification"]["enabled"]:
            self._check_identification(cfg, self.clips())
        logger.info(f"{m.name} ({self.label}): {len(m.clips)} clips; "
                    + "; ".join(v.describe() for v in splits.values()))
        key = {"manifest": read_manifest(m.file), "files": files, "urdf": _file_digest(m.urdf),
               "val_by": {n: s.val_mode for n, s in splits.items()}}
        return splits, config_hash(key)

    def summary(self, cfg: dict) -> str | None:
        from benchmark.data.summary import describe_clips

        m = self.manifest
        robot = self.robot(cfg)
        clips = self.clips()
        cut = self.cutoff_hz(cfg)
        lines = [f"{self.label}: dataset folder {self.root} (manifest {m.file.name})"]
        if m.description:
            lines.append(m.description)
        lines.append(f"robot {robot.name} from {m.urdf.name}: {robot.n} joints ({', '.join(robot.joint_names)})"
                     + (f", locked {dict(robot.locked_joints)}" if robot.locked_joints else "")
                     + f"; drive gains [Nm/A] {' '.join(f'{g:g}' for g in robot.drive_gain)}")
        rate = (f"sample rate {m.rate_hz:g} Hz" if m.resample_hz is None else
                f"recorded at {m.rate_hz:g} Hz, resampled to {m.resample_hz:g} Hz ({RESAMPLE_TEXT})")
        lines.append(f"{rate}; acceleration: Butterworth order {m.order} low-pass at {cut:g} Hz "
                     f"({'manifest' if m.cutoff_hz is not None else 'config preprocess.cutoff_hz'}) + difference"
                     + (f"; qdd columns given (used as is) in {', '.join(self._qdd_given)}" if self._qdd_given else ""))
        tau_true = [n for n, c in clips.items() if "tau_true" in c.extra]
        if self.simulated:
            lines.append("noise-free torque (tau_true columns): " + (f"{len(tau_true)} of {len(clips)} clips"
                                                                      if tau_true else "none (no noise floor row)"))
        for role in ROLES:
            sel = [c for c in clips.values() if c.meta.role == role]
            if sel:
                lines.append(describe_clips(sel, f"role {role}"))
        for name, sp in m.splits.items():
            lines.append(f"split {name} ({sp.title}): train {describe_part(sp.train)}; test "
                         + (describe_part(sp.test) if not sp.folds else f"{sp.folds} rotating folds of those clips"))
        return "\n".join(lines)

    # --- identification ------------------------------------------------------------------------------------------
    def identification_runs(self, cfg: dict, splits: dict, excitation=None) -> IdentificationRuns:
        """The identification clips, validated on the validation clips (the roles; else the default split's
        training and test clips, and the text says so)."""
        m = self.manifest
        cut = self.cutoff_hz(cfg)
        ident, valid, notes = self._identification_clips(cfg, self.clips())
        if m.resample_hz is not None:
            notes.append(f"every clip resampled from {m.rate_hz:g} Hz to {m.resample_hz:g} Hz ({RESAMPLE_TEXT})")
        header = (f"{self.label}. Identification on the identification clips, validation on the validation clips "
                  f"(never used for fitting); acceleration zero-phase {cut:g} Hz where no qdd columns are given; the "
                  "prior row is the URDF's own model (inertias, <dynamics> friction), never fitted.")
        return IdentificationRuns(
            title=f"Identification on {m.name} ({'SIMULATED' if self.simulated else 'MEASURED'})", train=ident,
            validation={"validation": valid}, header=header, cutoff_hz=cut,
            reference_labels={"tau_true": "tau_true (noise-free)"}, notes=tuple(notes))
