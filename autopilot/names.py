"""The reference flights' names the command lines offer, importable without the references'
maths (the keys of ``autopilot.references.REFERENCES``; a test keeps the two in step). The
control laws' names come from their declarations (``autopilot.control.registered``)."""

from __future__ import annotations

#: the reference flights (scenarios), in ``autopilot.references.REFERENCES`` order
REFERENCE_NAMES: tuple[str, ...] = ("hover", "hover-attitude", "eight", "eight-level", "eight-cone", "poly",
                                    "leg", "turn", "disturbance")
