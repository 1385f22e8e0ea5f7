"""Measuring tools, apart from the core packages: they run the core and print numbers, nothing imports them.

* :mod:`.perf` -- ``make bench`` (``python -m benchmark.tools.perf``): speed and memory figures as ratios against a
  baseline measured in the same run (regressor, identification, CSV reading, executors, the learners below);
* :mod:`.learners_bench` -- the learners' training and inference speed (windowed vs fast paths);
* :mod:`.prior_sweep` -- the LMI prior-weight sweep on simulated CURA6 runs that chose
  :data:`identification.lmi.DEFAULT_REGULARIZATION` (``docs/identification.md``).
"""
