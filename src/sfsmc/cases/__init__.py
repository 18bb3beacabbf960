"""What a command runs: the scenario and its plan, the verbs, and what a run gives back.

* :mod:`~sfsmc.cases.scenario` (the TOML file) and :mod:`~sfsmc.cases.plan` (everything a
  command runs, resolved once); :mod:`~sfsmc.cases.case`: one case designed, simulated and
  measured; :mod:`~sfsmc.cases.verdict`: what a run did that was not asked.
* The verbs: :mod:`~sfsmc.cases.bound`, :mod:`~sfsmc.cases.track`, :mod:`~sfsmc.cases.compare`
  (with the paper's analysis figures, :mod:`~sfsmc.cases.analyses`).
* The outputs: :mod:`~sfsmc.cases.metrics` (eqs 87-88 and the usual indices),
  :mod:`~sfsmc.cases.figures` (PNG; :mod:`~sfsmc.cases.figure_helper` draws them in a process
  made ready while the run computes), :mod:`~sfsmc.cases.rundir` (run directories, written
  whole or not at all), :mod:`~sfsmc.cases.serialize` (plain JSON).
* :mod:`~sfsmc.cases.design_cache`: designs kept between commands (same robot, inputs, code).

Imports: :mod:`sfsmc.simulation`, :mod:`sfsmc.control`, :mod:`sfsmc.model` and the bottom layer;
never :mod:`sfsmc.campaign`, :mod:`sfsmc.viz` or :mod:`sfsmc.cli` (``tests/test_layers.py``).
"""
