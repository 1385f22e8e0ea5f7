"""Collision detection as the downstream test of a joint-torque model.

* :mod:`.contacts`: known external joint torques injected into clips (impulses and sustained pushes, per joint, at
  rest and in motion), with their exact truth;
* :mod:`.observer`: the generalised-momentum observer on a model identified elsewhere (Pinocchio ``M``, ``C``, ``g``);
* :mod:`.detector`: per-joint thresholds for a fixed false-alarm rate, detection metrics, ROC;
* :mod:`.labels`: reproducible offline labels of real contact episodes from a residual a dataset gives (the UR10e's
  pushes: :mod:`benchmark.datasets.ur10e_contacts`).

Nothing here names a dataset, loads a file or identifies a model: data and models come in as arguments.

The stage that runs them on every predictor of the benchmark is :mod:`benchmark.stages.detection`; its figures are
in :mod:`reports.detection_figures`.
"""
