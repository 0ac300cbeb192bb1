"""The names the command lines offer, importable without the laws, their numba kernels or scipy
(a usage error must answer in well under a second): the controllers with their one-line
descriptions and actuation needs (``autopilot.control.CONTROLLERS`` builds its factories on
this table) and the reference flights (the keys of ``autopilot.references.REFERENCES``; a test
keeps the two in step)."""

from __future__ import annotations

#: controller name -> (needs full actuation, one-line description)
CONTROLLER_INFO: dict[str, tuple[bool, str]] = {
    "geometric": (True, "geometric control, fully actuated case, thesis §3.1 (3.1)-(3.18), Table 3.1"),
    "geometric-int": (True, "geometric control with integral action (thesis future work 1)"),
    "geometric-cone": (True, "geometric control with dynamic reference attitude and thrust cone, thesis §3.2"),
    "fl-dynext": (True, "feedback linearization with dynamic extension and energy optimisation, thesis §2.1"),
    "fl": (True, "feedback linearization with integral action, thesis §2.2 (2.45)-(2.58)"),
    "loopshaping": (False, "paper §4.5 PI + lead per axis with T_u decoupling, outer position loop (tandem)"),
    "hover-hold": (True, "simple PD pose hold (demo)"),
}

#: the reference flights (scenarios), in ``autopilot.references.REFERENCES`` order
REFERENCE_NAMES: tuple[str, ...] = ("hover", "hover-attitude", "eight", "eight-level", "eight-cone", "poly",
                                    "disturbance")
