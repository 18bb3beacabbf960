"""The robot: where it comes from, its Pinocchio dynamics and what the design may assume of it.

* :mod:`~sfsmc.model.sources`: a URDF path, a robot folder or a known name, resolved;
  :mod:`~sfsmc.model.urdf_checks`: the file read safely and checked before Pinocchio sees it.
* :mod:`~sfsmc.model.robot`: the true and the nominal Pinocchio models in joint coordinates;
  :mod:`~sfsmc.model.uncertainty`: how the nominal model differs from the true one;
  :mod:`~sfsmc.model.dynamics`: ABA, RNEA and the Coriolis matrix on one state or a batch;
  :mod:`~sfsmc.model.plant`: what a simulated plant provides, and the paper's pendulum.
* :mod:`~sfsmc.model.bounds`: the inertia and uncertainty bounds of eqs 25-29, sampled;
  :mod:`~sfsmc.model.certified_bounds` and :mod:`~sfsmc.model.inertia_polynomial`: rigorous
  enclosures of them over the joint box.

Imports: only :mod:`sfsmc.exceptions`, :mod:`sfsmc.settings` and :mod:`sfsmc.specs` of the
toolkit (the bottom layer; ``tests/test_layers.py``).
"""
