"""The sampled closed loop: the plant integrated under a zero-order-hold controller.

* :mod:`~sfsmc.simulation.loop`: one run (:func:`~sfsmc.simulation.loop.simulate`);
  :mod:`~sfsmc.simulation.batch`: B runs advanced together; :mod:`~sfsmc.simulation.results`:
  the arrays a run returns.
* The plant: :mod:`~sfsmc.simulation.rk4` (the Python integrator's stage arithmetic) and
  :mod:`~sfsmc.simulation.plant_step` (the RK4 sample compiled in C++ around Pinocchio's ABA).
* What acts on it and what it follows: :mod:`~sfsmc.simulation.disturbances` (d(t) of eq 1),
  :mod:`~sfsmc.simulation.references` (q_d(t)) and
  :mod:`~sfsmc.simulation.online_reference` (ruckig, from the measured state).
* What the controller sees: :mod:`~sfsmc.simulation.sensing` (encoder, noise, delay, velocity
  estimates) and :mod:`~sfsmc.simulation.differentiator` (Levant's, implicitly discretized).

Imports: :mod:`sfsmc.control`, :mod:`sfsmc.model` and the bottom layer, nothing above
(``tests/test_layers.py``).
"""
