"""In-process tooling: the flight stack composed with the physics in one process (design time).

The closed-loop harness (``harness``: 1 kHz physics, a controller at 100 Hz), the scenarios
(``scenarios``), the flights and their figures (``fly``, ``metrics``, ``demo``), flight logs
and figures (``flightlog``, ``plot``), the results report (``results``), the thesis' measurement
noise on the fed-back state (``noise``), the numerical hover linearization (``linearize``) and
the runners of the robustness analysis (``analysis``). Every function returns data; the
command line (``sim.cli``) only prints it. The physics modules (``sim.model``,
``sim.dynamics``, ...) never import this package.
"""
