"""The UR10e's real contact recordings and their labels (``collision/`` of the UR10e set: MEASURED, unlabelled in the
source), as :meth:`benchmark.datasets.ur10e.UR10eDataset.contact_recordings` hands them to the detection stage.

In ``collision/ur-20_01_22-push_pose_{1,2}.csv`` (about 18.5 s each at ~100 Hz) the arm holds a pose under position
control while a person pushes it by hand; the source gives no labels. They are made by the generic offline labeller
(:func:`benchmark.detection.labels.label_episodes`) on the residual of the UR10e's own identified model:

Residual
    ``r = tau - model(q, qd, qdd)`` [Nm] at the native rate, ``tau`` = drive gains (``drvGains`` by default) x current,
    ``model`` = LMI + viscous/Coulomb + rotor inertia identified on every unloaded excitation run of
    ``identification_data/`` (:func:`benchmark.ur10e_identification.identification_files`, zero-phase 2 Hz
    acceleration; :func:`identified_model`). The arm is almost still (|qd| < 0.03 rad/s), so the residual is the
    holding torque minus the model's gravity: flat at rest, shifted by the hand's torque during a push (tens of Nm on
    joints 1-3). At rest it is white (lag-1 autocorrelation 0.04); its noise scale
    (:func:`benchmark.detection.labels.noise_scale`) measured: 0.5, 0.5, 0.2, 0.12, 0.12, 0.12 Nm.

:func:`label_ur10e_pushes` returns the episodes; :func:`push_labels` also the residual traces for the figure.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from benchmark.detection.labels import VARIANTS, LabelParams, PushEpisode, PushLabels, label_episodes, noise_scale

COLLISION_DIR = "collision"
#: how the labels' model is described on them
LABEL_MODEL = "LMI + viscous/Coulomb + rotor inertia on the unloaded UR10e excitation runs"


@lru_cache(maxsize=4)
def identified_model(root: str, gains: str = "drvGains"):
    """LMI + viscous/Coulomb + rotor inertia on the unloaded excitation runs of ``root`` (cached per process): the
    model the labels are made on (the UR10e's, not the detection stage's)."""
    from benchmark.data.ur10e import GAIN_SETS
    from benchmark.ur10e_identification import identification_files, load_samples
    from identification.identify import identify
    from identification.urdf import from_urdf

    g = GAIN_SETS[gains]
    robot = from_urdf(Path(root) / "ur10e.urdf", drive_gain=g, name="ur10e")
    s = load_samples(identification_files(Path(root)), g, "zero_phase")
    return identify(robot, s.q, s.qd, s.qdd, s.tau, method="lmi", friction="viscous_coulomb", rotor_inertia=True)


def collision_files(root: str | Path) -> list[Path]:
    """The push recordings (``collision/*.csv``), sorted."""
    return sorted((Path(root) / COLLISION_DIR).glob("*.csv"))


def push_residuals(root: str | Path, gains: str = "drvGains") -> dict[str, dict]:
    """``{file: {"t" [s], "r" (T, 6) [Nm], "sigma" (6,) [Nm]}}`` of every collision file at the native rate."""
    from benchmark.data.preprocess import acceleration
    from benchmark.data.ur10e import GAIN_SETS, load_ur10e_csv_report

    model = identified_model(str(Path(root).resolve()), gains)
    out = {}
    for f in collision_files(root):
        clip, _ = load_ur10e_csv_report(f, repair=True, gains=GAIN_SETS[gains])
        qdd = acceleration(clip.t, clip.qd, kind="zero_phase")
        r = clip.tau - model.predict(clip.q, clip.qd, qdd)
        out[f.name] = {"t": clip.t, "r": r, "sigma": noise_scale(r)}
    return out


def push_labels(root: str | Path, gains: str = "drvGains", params: LabelParams | None = None,
                variants: tuple[LabelParams, ...] = VARIANTS) -> PushLabels:
    """Episodes of every collision file with their uncertainty, and the residual traces (module docstring);
    ``params``: the labeller's (default :class:`~benchmark.detection.labels.LabelParams`)."""
    return label_episodes(push_residuals(root, gains), params or LabelParams(), variants, model=LABEL_MODEL,
                          gains=gains)


def label_ur10e_pushes(root: str | Path, gains: str = "drvGains") -> list[PushEpisode]:
    """The labelled push episodes of the UR10e ``collision/`` files in ``root`` (module docstring)."""
    return push_labels(root, gains).episodes
