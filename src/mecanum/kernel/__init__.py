"""The numerical kernels: every block's per-sample equations, compiled, below everything else.

- :mod:`~mecanum.kernel.trapezoid`: the trapezoid's closed forms on plain floats and the planners'
  tolerances (run as Python by :mod:`mecanum.model.profiles`, compiled by ``replan``);
- :mod:`~mecanum.kernel.random`: numpy's PCG64 and ziggurat normal draws, compiled bit for bit;
- :mod:`~mecanum.kernel.loop`: the frozen loop records (``LoopParams``, ``PlanArrays``, ``Knots``)
  and state (``RunState``, ``LaneStats``, ``Trace``), the stages of a sample and ``advance``;
- :mod:`~mecanum.kernel.replan`: the reconfiguration policies on knot arrays.

The kernel imports nothing else of the package: the model's classes call down into it (lazily, so
numba loads on first use), never the reverse. Importing this package loads no submodule.
"""
