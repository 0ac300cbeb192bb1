"""The reference flights of the thesis and the paper: what the vehicle is asked to fly.

Shared by the in-process scenarios (``sim.inprocess.scenarios``, which add the initial state and the
disturbances) and by the SITL flight-control process (which flies the same references behind
MAVLink). Times in seconds, positions in metres NED, angles in radians.

- ``hover``: take off from the ground at the origin to [0, 0, -2.5] over 0-8 s, hold to 30 s,
  land over 30-38 s, disarm at 39 s; 40 s.
- ``hover-attitude``: hold [0, 0, -2.5]; roll 0 -> 15 deg and pitch 0 -> 25 deg over 2-7 s (one
  quintic rotation to Rz(0) Ry(25) Rx(15)), held to 30 s.
- ``eight``: the lemniscate (2.40) at -2.5 m, phase rate 0.5 rad/s ramped in over 5 s (and out
  over the last 5 s), 3 laps, yaw along the path tangent, roll 15 deg sin(2 omega t) with its
  amplitude ramped in and out with the phase rate; starts hovering at the crossing point.
- ``eight-level``: ``eight`` at 0.3 rad/s without the roll sinusoid.
- ``eight-cone``: ``eight`` with a roll of +-30 deg and, for ``geometric-cone``, a thrust cone
  theta_M = 15 deg (thesis §3.2.5).
- ``poly``: thesis §2.2.3: take off from [0.5, 1, 0] at yaw 70 deg to [0, 0, -2.5] level over
  0-10 s; yaw +90 deg over 20-25 s; pitch +25 deg over 25-35 s; -180 deg about z_b over 45-55 s;
  back to level over 75-85 s; land at the origin over 85-95 s; 97 s.
- ``leg``: hover at [0, 0, -2.5], then north at 8 m/s: the speed ramped in over 4 s, 20 s at
  8 m/s (160 m), ramped out over 4 s, held; level attitude (a fully actuated vehicle tilts its
  rotors; the others' laws pitch as they must); 40 s. The trims of ``tiltsitl analyze trim``.
- ``turn``: a level circle of 16 m radius at 8 m/s (4 m/s^2 of centripetal acceleration) about
  [16, 0], a right turn (clockwise seen from above) entered from hover at the origin heading west:
  the phase rate ramped in over 4 s from 2 s and out over 4 s, one lap in all, yaw along the
  path; 21 s.
- ``disturbance``: hover at [0.5, 1, -1] for 120 s (the physics adds F = [1, 1, 0] N from 30 s
  and tau = [0, 0.1, 0] N m from 60 s).

Each reference has its tracking :class:`Bounds` (position error max, attitude error max, final
position error): what a flight must hold to be called *stable* (``docs/verdicts.md``). They are a
requirement on the flight, not a record of one law: about twice the worst seed law's figures
(``docs/results.md``, all laws, both airframes, with the Table 4.1 noise), rounded up, so a law
that flies the scenario as the seeds' laws do passes and one that is off by a factor of two does
not. ``eight-cone`` allows 30 deg (the cone law trades attitude for its thrust cone, 18.5 deg);
``disturbance`` allows 1 m and 45 deg (a law without integral action holds the torque step with
a steady 33 deg error and the force step with 0.19 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from autopilot import jet as J
from autopilot.rotation import euler_to_rot
from params.errors import BadInput
from autopilot.trajectory import (AttitudeSegments, Circle, EulerAttitude, Leg, Lemniscate, QuinticPath,
                                  Trajectory, constant_attitude, quintic_profile)


@dataclass(frozen=True)
class Bounds:
    """A scenario's tracking bounds: the flight is *stable* when all three hold (strictly), as
    ``sim.inprocess.metrics.judge`` reads them. Errors as the metrics define them: position error
    |p - p_d| over the flight, attitude error angle(R_d^T R) over the flight, and the largest
    position error over the last second (the vehicle has settled where it was asked to be)."""

    pos_err_max_m: float
    att_err_max_deg: float
    final_pos_err_m: float

    def __post_init__(self):
        for name in ("pos_err_max_m", "att_err_max_deg", "final_pos_err_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise BadInput(f"tracking bound {name} must be a positive number, got {v!r}")

    def as_dict(self) -> dict[str, float]:
        return {"pos_err_max_m": float(self.pos_err_max_m), "att_err_max_deg": float(self.att_err_max_deg),
                "final_pos_err_m": float(self.final_pos_err_m)}


#: the bounds of a reference that names none (a flight file, a user's Reference without ``bounds``)
DEFAULT_BOUNDS = Bounds(0.5, 20.0, 0.25)


@dataclass(frozen=True)
class Reference:
    name: str
    description: str
    trajectory: Trajectory
    duration: float
    start_position: tuple[float, float, float]
    start_rotation: np.ndarray
    airborne: bool
    #: per-controller constructor options this reference needs (e.g. the cone of eight-cone)
    controller_options: dict = field(default_factory=dict)
    #: the tracking bounds a stable flight of it holds (the verdict, ``tiltsitl fly --help``)
    bounds: Bounds = DEFAULT_BOUNDS

    def options_for(self, controller: str) -> dict:
        return dict(self.controller_options.get(controller, {}))


def _eight(name: str, omega: float, roll_amp_deg: float, description: str, bounds: Bounds,
           controller_options: dict | None = None) -> Reference:
    lem = Lemniscate(omega=omega, laps=3.0, ramp=5.0, t_start=0.0, height=-2.5)
    amp = math.radians(roll_amp_deg)
    t1 = lem.t_start + lem.ramp + lem.cruise_time

    def angles(t: float):
        # roll amplitude follows the phase rate: A(t) = amp (ramp up - ramp down)
        up = quintic_profile(t, lem.t_start, lem.t_start + lem.ramp)
        down = quintic_profile(t, t1, t1 + lem.ramp)
        a = J.Jet.from_derivatives([amp * (u - d) for u, d in zip(up, down)])
        roll = a * J.sin(2.0 * omega * J.Jet([t, 1.0]))
        return roll, J.Jet.const(0.0), lem.tangent_yaw(t)

    att = EulerAttitude(angles)
    return Reference(name, description, Trajectory(lem, att), duration=math.ceil(lem.t_end) + 2.0,
                     start_position=(0.0, 0.0, -2.5), start_rotation=att(0.0)[0], airborne=True,
                     controller_options=controller_options or {}, bounds=bounds)


def _hover() -> Reference:
    path = QuinticPath(((0.0, (0.0, 0.0, 0.0)), (8.0, (0.0, 0.0, -2.5)), (30.0, (0.0, 0.0, -2.5)),
                        (38.0, (0.0, 0.0, 0.0))))
    ref = Trajectory(path, constant_attitude(np.eye(3)), armed=lambda t: t < 39.0)
    return Reference("hover", "take off to 2.5 m, hold, land", ref, 40.0, (0.0, 0.0, 0.0), np.eye(3), False,
                     bounds=Bounds(0.3, 10.0, 0.1))


def _hover_attitude() -> Reference:
    target = euler_to_rot(math.radians(15.0), math.radians(25.0), 0.0)
    att = AttitudeSegments(np.eye(3), ((2.0, 7.0, ("to", target)),))
    ref = Trajectory(QuinticPath(((0.0, (0.0, 0.0, -2.5)),)), att)
    return Reference("hover-attitude", "hover holding roll 15 deg, pitch 25 deg", ref, 30.0,
                     (0.0, 0.0, -2.5), np.eye(3), True, bounds=Bounds(0.3, 10.0, 0.1))


def _poly() -> Reference:
    path = QuinticPath(((0.0, (0.5, 1.0, 0.0)), (10.0, (0.0, 0.0, -2.5)), (85.0, (0.0, 0.0, -2.5)),
                        (95.0, (0.0, 0.0, 0.0))))
    r0 = euler_to_rot(0.0, 0.0, math.radians(70.0))
    d = math.radians
    att = AttitudeSegments(r0, (
        (0.0, 10.0, ("to", np.eye(3))),
        (20.0, 25.0, ("body", (0, 0, 1), d(90.0))),
        (25.0, 35.0, ("body", (0, 1, 0), d(25.0))),
        (45.0, 55.0, ("body", (0, 0, 1), d(-180.0))),
        (75.0, 85.0, ("to", np.eye(3))),
    ))
    ref = Trajectory(path, att, armed=lambda t: t < 96.0)
    return Reference("poly", "thesis §2.2.3 polynomial trajectory", ref, 97.0, (0.5, 1.0, 0.0), r0, False,
                     bounds=Bounds(0.4, 10.0, 0.1))


def _leg() -> Reference:
    leg = Leg(speed=8.0, cruise=20.0, ramp=4.0, t_start=4.0)
    return Reference("leg", "north at 8 m/s for 20 s, level", Trajectory(leg, constant_attitude(np.eye(3))), 40.0,
                     leg.start, np.eye(3), True, bounds=Bounds(0.3, 45.0, 0.1))


def _turn() -> Reference:
    circle = Circle(radius=16.0, speed=8.0, laps=1.0, ramp=4.0, t_start=2.0, centre=(16.0, 0.0))
    att = EulerAttitude(lambda t: (J.Jet.const(0.0), J.Jet.const(0.0), circle.tangent_yaw(t)))
    return Reference("turn", "a 16 m circle at 8 m/s, yaw along the path", Trajectory(circle, att),
                     math.ceil(circle.t_end) + 2.0, (0.0, 0.0, -2.5), att(0.0)[0], True,
                     bounds=Bounds(0.4, 45.0, 0.2))


def _disturbance() -> Reference:
    ref = Trajectory(QuinticPath(((0.0, (0.5, 1.0, -1.0)),)), constant_attitude(np.eye(3)))
    return Reference("disturbance", "hover with a 1 N + 1 N force from 30 s and 0.1 N m pitch torque from 60 s",
                     ref, 120.0, (0.5, 1.0, -1.0), np.eye(3), True, bounds=Bounds(1.0, 45.0, 0.5))


REFERENCES: dict[str, Callable[[], Reference]] = {
    "hover": _hover,
    "hover-attitude": _hover_attitude,
    "eight": lambda: _eight("eight", 0.5, 15.0, "lemniscate at 0.5 rad/s with roll 15 deg sin(2 w t)",
                            Bounds(0.5, 15.0, 0.2)),
    "eight-level": lambda: _eight("eight-level", 0.3, 0.0, "lemniscate at 0.3 rad/s, level", Bounds(0.3, 10.0, 0.1)),
    "eight-cone": lambda: _eight("eight-cone", 0.5, 30.0,
                                 "lemniscate at 0.5 rad/s with roll 30 deg sin(2 w t), thrust cone 15 deg",
                                 Bounds(0.6, 30.0, 0.3), {"geometric-cone": {"theta_m": math.radians(15.0)}}),
    "poly": _poly,
    "leg": _leg,
    "turn": _turn,
    "disturbance": _disturbance,
}


def build_reference(spec: str) -> Reference:
    """The reference flight ``spec`` names: a built-in (:data:`REFERENCES`), a flight file
    ``FILE.csv`` (rows ``t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]]``, ``params.flightfile``), or a
    user's ``FILE.py:NAME`` / ``package.module:NAME`` whose NAME is a :class:`Reference` or a
    function of no argument that returns one. BadInput (one line: the file, the line) otherwise."""
    if spec in REFERENCES:
        return REFERENCES[spec]()
    if isinstance(spec, str) and spec.lower().endswith(".csv"):
        return flight_file_reference(spec)
    if not isinstance(spec, str) or ":" not in spec:
        raise BadInput(f"unknown scenario {spec!r}; known scenarios: {', '.join(REFERENCES)} (or FILE.csv, "
                         "FILE.py:NAME, package.module:NAME)")
    from autopilot.plugins import load_module, split_spec, where

    head, name = split_spec(spec, "scenario")
    module, source = load_module(spec, head, "scenario")
    obj = getattr(module, name, None)
    if obj is None:
        raise BadInput(f"scenario {spec!r}: no {name} in {source.path or head}")
    if not isinstance(obj, Reference) and callable(obj):
        try:
            obj = obj()
        except Exception as exc:        # noqa: BLE001 - a user's code: its error, one line
            raise BadInput(f"scenario {spec!r}: {name}() failed: {where(exc)}") from None
    if not isinstance(obj, Reference):
        raise BadInput(f"scenario {spec!r}: {name} is not an autopilot.references.Reference (nor a function that "
                         f"returns one), it is a {type(obj).__name__}")
    return obj


def flight_file_reference(path: str) -> Reference:
    """A flight file as a reference flight: its rows' trajectory (``RowTrajectory``), starting at
    its first row's pose (in the air when that row is above the ground, d < -0.05 m: airborne),
    for its last row's time rounded up to a tenth of a second."""
    from pathlib import Path

    from autopilot.trajectory import RowTrajectory
    from params.flightfile import read_flight_file

    rows = read_flight_file(path)
    traj = RowTrajectory(rows)
    rot = traj(0.0).rotation
    start = tuple(float(v) for v in rows[0, 1:4])
    return Reference(Path(path).stem, f"flight file {path}", traj, math.ceil(traj.duration * 10.0 - 1e-9) / 10.0,
                     start, rot, start[2] < -0.05)
