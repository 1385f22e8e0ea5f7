"""The stages of a benchmark run, one module each; :mod:`benchmark.experiment` sequences them.

* :mod:`.windows` -- the windows of a unit (aligned targets, every predictor scored on the same samples);
* :mod:`.units` -- one unit: fit, predict, score; failures and learning curves recorded;
* :mod:`.identification` -- excitation design and the identification stage (the dataset plugin supplies the runs);
* :mod:`.tabulate` -- noise floors, the paper's tables, the traces;
* :mod:`.summary` -- the automatically written comparison;
* :mod:`.results` -- the typed results the stages return and ``results.json`` holds.

Nothing here branches on a dataset's name: dataset facts come from the plugin (:mod:`benchmark.datasets`).
"""
