"""Actuator faults as data: what a scenario, a campaign or a MAVLink command asks to break.

One fault is ``ACTUATOR N FAULT [VALUE] at T`` (``--fault`` of ``tiltsitl fly`` and ``tiltsitl
run``, the ``faults`` of a campaign spec), N counted from 1 as PX4 counts its instances:

- ``motor N loss F``: loss of effectiveness, thrust and drag torque times (1 - F); F in [0, 1]
  as a fraction (``0.3``) or a percentage (``30%``);
- ``motor N off``: the motor stops (no thrust, no drag torque; the rotor spins down);
- ``motor N stuck``: the motor holds the speed it has, whatever it is commanded;
- ``motor N slow [K]``: the motor's lag time constant (1.2) times K >= 1 (default 5);
- ``servo N stuck [ANGLE]``: the tilt servo freezes where it is, or (with an angle: ``0deg``,
  ``0.1rad``, a bare number is degrees) drives to that angle and holds it, whatever it is
  commanded;
- ``servo N rate RATE``: the servo's output slews at most RATE (``30deg/s``, ``0.5rad/s``; a
  bare number is deg/s);
- ``servo N lag TAU``: an extra first-order lag of time constant TAU on the servo's command
  (``0.05s``, ``50ms``; a bare number is seconds);
- ``motor N ok`` / ``servo N ok``: the actuator works again.

Servo N is the servo of the N-th tilting rotor in the airframe file's order (on the tilt-arm,
rotor N's). T is the flight's (simulated) time in seconds (``10``, ``10s``). Degrees appear
only in this text form; the values are SI (fractions, rad, rad/s, s).

Pure data and parsing: the physics (``sim.faults``) and the flight stack
(``autopilot.allocation``) each apply them their own way.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from params.errors import BadInput, Unsupported

MOTOR_FAULTS = ("loss", "off", "stuck", "slow", "ok")
SERVO_FAULTS = ("stuck", "rate", "lag", "ok")
#: the default factor of ``motor N slow``
SLOW_FACTOR = 5.0
#: the longest extra servo lag, s
MAX_LAG_S = 10.0

SYNTAX = ('ACTUATOR N FAULT [VALUE] at T, e.g. "motor 2 loss 0.3 at 10", "motor 1 off at 12", '
          '"servo 3 stuck at 10", "servo 3 stuck 0deg at 10", "servo 1 rate 30deg/s at 5", '
          '"servo 2 lag 50ms at 5", "motor 2 ok at 20"')


class FaultError(BadInput):
    """A fault that cannot be parsed or does not fit the airframe (the message says why)."""


class UnsupportedFault(FaultError, Unsupported):
    """A fault of a unit or a type that is not simulated (MAV_CMD_INJECT_FAILURE: MAV_RESULT_UNSUPPORTED)."""


@dataclass(frozen=True)
class ActuatorFault:
    """One actuator fault from time ``t_s`` (s of flight) on.

    ``unit`` is ``"motor"`` or ``"servo"``; ``index`` counts from 0 (motor i is rotor i, servo j
    the j-th tilting rotor's); ``value`` by ``kind``: ``loss`` the lost fraction (0-1), ``slow``
    the time-constant factor, servo ``stuck`` the held angle (rad) or None (where it is),
    ``rate`` the slew limit (rad/s), ``lag`` the time constant (s); None for the others.
    """

    unit: str
    index: int
    kind: str
    value: float | None = None
    t_s: float = 0.0

    def __post_init__(self) -> None:
        kinds = MOTOR_FAULTS if self.unit == "motor" else SERVO_FAULTS if self.unit == "servo" else None
        if kinds is None:
            raise FaultError(f"fault: the actuator must be 'motor' or 'servo', got {self.unit!r}")
        if self.kind not in kinds:
            raise FaultError(f"fault: a {self.unit} fault is one of {', '.join(kinds)}, got {self.kind!r}")
        if isinstance(self.index, bool) or not isinstance(self.index, int) or not 0 <= self.index < 16:
            shown = self.index + 1 if isinstance(self.index, int) else repr(self.index)
            raise FaultError(f"fault: the {self.unit} number must be 1-16, got {shown}")
        if not (isinstance(self.t_s, (int, float)) and math.isfinite(self.t_s) and self.t_s >= 0.0):
            raise FaultError(f"fault: the time must be a finite number of seconds >= 0, got {self.t_s!r}")
        v = self.value
        needs = {"loss": True, "rate": True, "lag": True, "slow": True, "stuck": self.unit == "servo" and v is not None}
        if not needs.get(self.kind, False):
            if v is not None:
                raise FaultError(f"fault: '{self.unit} {self.kind}' takes no value, got {v!r}")
            return
        if v is None or not math.isfinite(v):
            raise FaultError(f"fault: '{self.unit} {self.kind}' needs a finite value, got {v!r}")
        if self.kind == "loss" and not 0.0 <= v <= 1.0:
            raise FaultError(f"fault: a loss of effectiveness is a fraction in [0, 1] (or 0-100%), got {v:g}")
        if self.kind == "slow" and not 1.0 <= v <= 100.0:
            raise FaultError(f"fault: a slow motor's time-constant factor must be in [1, 100], got {v:g}")
        if self.kind == "rate" and not 0.0 < v <= 100.0:
            raise FaultError(f"fault: a servo rate limit must be in (0, 100] rad/s, got {v:g} rad/s")
        if self.kind == "lag" and not 0.0 < v <= MAX_LAG_S:
            raise FaultError(f"fault: a servo lag must be in (0, {MAX_LAG_S:g}] s, got {v:g} s")
        if self.kind == "stuck" and not abs(v) <= math.pi:
            raise FaultError(f"fault: a stuck servo's angle must be within +-180 deg, got {math.degrees(v):g} deg")

    @property
    def key(self) -> tuple[str, int]:
        """The actuator it breaks: a later fault of the same key replaces it."""
        return self.unit, self.index

    def describe(self) -> str:
        """The fault in the text form (values in the CLI's units), without its time."""
        head = f"{self.unit} {self.index + 1} {self.kind}"
        v = self.value
        if v is None:
            return head
        if self.kind == "loss":
            return f"{head} {100.0 * v:g}%"
        if self.kind == "slow":
            return f"{head} {v:g}"
        if self.kind == "stuck":
            return f"{head} {math.degrees(v):.6g}deg"
        if self.kind == "rate":
            return f"{head} {math.degrees(v):.6g}deg/s"
        return f"{head} {v:g}s"

    def __str__(self) -> str:
        return f"{self.describe()} at {self.t_s:g}"

    def check(self, n_rotors: int, tilts: tuple[tuple[float, float], ...]) -> "ActuatorFault":
        """This fault if it fits an airframe of ``n_rotors`` motors and servos of these (min,
        max) limits (rad); FaultError naming what does not fit otherwise."""
        if self.unit == "motor" and self.index >= n_rotors:
            raise FaultError(f"fault '{self}': the airframe has {n_rotors} motors (1-{n_rotors})")
        if self.unit == "servo":
            if not tilts:
                raise FaultError(f"fault '{self}': the airframe has no tilt servos")
            if self.index >= len(tilts):
                raise FaultError(f"fault '{self}': the airframe has {len(tilts)} tilt servos (1-{len(tilts)})")
            lo, hi = tilts[self.index]
            if self.kind == "stuck" and self.value is not None and not lo - 1e-12 <= self.value <= hi + 1e-12:
                raise FaultError(f"fault '{self}': servo {self.index + 1} moves in [{math.degrees(lo):g}, "
                                 f"{math.degrees(hi):g}] deg")
        return self


_UNITS = {
    "loss": {"%": 0.01, "": 1.0},
    "slow": {"x": 1.0, "": 1.0},
    "stuck": {"deg": math.pi / 180.0, "rad": 1.0, "": math.pi / 180.0},
    "rate": {"deg/s": math.pi / 180.0, "rad/s": 1.0, "": math.pi / 180.0},
    "lag": {"ms": 1e-3, "s": 1.0, "": 1.0},
}
_NUMBER = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(.*)$")


def _fault_value(kind: str, text: str) -> float:
    m = _NUMBER.match(text)
    units = _UNITS[kind]
    if m is None or m.group(2).lower() not in units:
        shown = ", ".join(f"'{u}'" for u in units if u) or "none"
        raise FaultError(f"fault: {text!r} is not a value for '{kind}' (a number, units {shown})")
    return float(m.group(1)) * units[m.group(2).lower()]


def parse_fault(text: str) -> ActuatorFault:
    """``ACTUATOR N FAULT [VALUE] at T`` (see the module docstring) as an :class:`ActuatorFault`;
    FaultError with the syntax otherwise."""
    words = text.split()
    low = [w.lower() for w in words]
    if len(words) < 5 or low[-2] != "at" or len(words) > 6:
        raise FaultError(f"fault {text!r}: expected {SYNTAX}")
    unit, number, kind = low[0], words[1], low[2]
    try:
        index = int(number) - 1
    except ValueError:
        raise FaultError(f"fault {text!r}: the {unit} number must be a whole number from 1, got {number!r}") from None
    if index < 0:
        raise FaultError(f"fault {text!r}: actuators count from 1, got {number}")
    when = low[-1][:-1] if low[-1].endswith("s") else low[-1]
    try:
        t_s = float(when)
    except ValueError:
        raise FaultError(f"fault {text!r}: the time after 'at' must be seconds, got {words[-1]!r}") from None
    value = None
    if len(words) == 6:
        if kind not in _UNITS or (unit == "motor" and kind == "stuck"):
            raise FaultError(f"fault {text!r}: '{unit} {kind}' takes no value")
        try:
            value = _fault_value(kind, words[3])
        except FaultError as exc:
            raise FaultError(f"fault {text!r}: {str(exc).removeprefix('fault: ')}") from None
    elif kind == "slow":
        value = SLOW_FACTOR
    try:
        return ActuatorFault(unit, index, kind, value, t_s)
    except FaultError as exc:
        raise FaultError(f"fault {text!r}: {str(exc).removeprefix('fault: ')}") from None


def airframe_limits(airframe) -> tuple[int, tuple[tuple[float, float], ...]]:
    """(motors, the tilt servos' (min, max) rad) of a ``params.Airframe``, for
    :meth:`ActuatorFault.check`."""
    return airframe.n_rotors, tuple((airframe.rotors[i].tilt.min_rad, airframe.rotors[i].tilt.max_rad)
                                    for i in airframe.tilting_rotors)


def check_faults(faults, airframe) -> tuple[ActuatorFault, ...]:
    """The faults, each checked against the airframe, in time order (a stable sort: two at the
    same time keep their order)."""
    n, tilts = airframe_limits(airframe)
    return tuple(sorted((f.check(n, tilts) for f in faults), key=lambda f: f.t_s))
