"""Simulation: the closed loop of Fig. 3 for one run or many.

:mod:`~mecanum.sim.lanes` (runs that share a reference, advanced by the compiled loop between their
events), :mod:`~mecanum.sim.simulate` (``simulate``, ``simulate_batch``), :mod:`~mecanum.sim.results`
(``SimulationResult``, ``BatchResult``).
"""
