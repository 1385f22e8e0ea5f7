"""Collision detection as the downstream test of a joint-torque model.

* :mod:`.contacts`: known external joint torques injected into clips (impulses and sustained pushes, per joint, at
  rest and in motion), with their exact truth;
* :mod:`.observer`: the generalised-momentum observer on an identified model (Pinocchio ``M``, ``C``, ``g``);
* :mod:`.detector`: per-joint thresholds for a fixed false-alarm rate, detection metrics, ROC;
* :mod:`.labels`: reproducible labels of the UR10e push episodes (MEASURED, unlabelled in the source).

The stage that runs them on every predictor of the benchmark is :mod:`benchmark.stages.detection`; its figures are
in :mod:`reports.detection_figures`.
"""
