"""The control law: the controllers, the SFSMC design and gains, and its fixed-time bounds.

* :mod:`~sfsmc.control.controllers`: one module a controller (SFSMC and the paper's baselines),
  all implementing :class:`~sfsmc.control.controllers.controller.Controller`;
  :mod:`~sfsmc.control.registry`: a controller by name, built from a scenario's gains table.
* :mod:`~sfsmc.control.design`: bounds, form, gains, sigma and T_max decided once for a robot;
  :mod:`~sfsmc.control.gains`: Table 1's gains, validated.
* :mod:`~sfsmc.control.switching`: the element-wise functions of eqs 6-8, 30-35, 43, 67;
  :mod:`~sfsmc.control.discretization`: the implicit solve of the reaching law;
  :mod:`~sfsmc.control.sfsmc_step`: one sample of the law, compiled.
* :mod:`~sfsmc.control.fixed_time`: T_max (eqs 46-48) as printed, as the proof supports and
  for the sampled law as shipped.

Imports: :mod:`sfsmc.model` and the bottom layer, nothing above (``tests/test_layers.py``).
"""
