"""The truth's hover trim, from the physics itself: solve ``f(x, u) = 0`` for a level hover.

The flight stack has its own (belief) trim from its allocation (thesis (1.65)-(1.69)); the
physics must not borrow it. Here the unknowns are each rotor's force along its nominal thrust
axis and, for a tilting rotor, along its lateral (tilt) axis, ``v = Kt Omega^2 (cos a, sin a)``
(the physical decomposition of the thrust ``Kt Omega^2 t(a)``, ``t(a) = cos a axis + sin a
lateral``). The rigid-body accelerations of :func:`sim.dynamics.f` at rest (level, zero rates,
rotor speeds and servo outputs held at the values ``v`` gives) are affine in ``v``: their
Jacobian is taken by central differences of ``f`` and the minimum-norm ``v`` that zeroes them is
solved (then polished by two Newton steps; the Jacobian is taken about a point with positive
thrusts, where the map is smooth). Rotors with a pinned ``hover_speed_rad_s`` (the
tandem's small rotors, paper w_eq2 = w_eq4) hover at that speed untilted. Then ``Omega =
sqrt(|v| / Kt)``, ``a = atan2(v_lat, v_axis)`` and the throttle from the motor map (1.1).

The minimum-norm choice is the one the allocation makes, so for a consistent pair of physics
and allocation the two trims agree to round-off (``tests/test_trim.py``: 1e-9 on both shipped
airframes). A sign error on either side (the spin-sign class of bug) breaks that agreement.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from autopilot.rotation import euler_to_quat
from params.errors import BadInput
from sim.dynamics import f
from sim.model import R_KT, R_OFFSET, R_SLOPE, R_TILT, PlantParams, initial_state, pack_input, pack_params, set_wind

_ALTITUDE_M = -10.0          # evaluated well above the ground: no contact forces


class TrimError(BadInput):
    """The truth airframe cannot hover level (residual, range or sign)."""


@dataclass(frozen=True, eq=False)
class PhysicsTrim:
    rotor_speed_rad_s: np.ndarray     #: rad/s per rotor
    tilt_rad: np.ndarray              #: rad per tilt servo (``airframe.tilting_rotors`` order)
    throttle_pct: np.ndarray          #: % per rotor, from the motor map (1.1)
    residual: float                   #: max |accelerations| at the trim (m/s^2 and rad/s^2)

    def state(self, p: PlantParams, position=(0.0, 0.0, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
        """A physics state at this trim (rotors spinning, servos at rest at the trim tilt)."""
        return initial_state(p, position=position, quaternion=quaternion, rotor_speed=self.rotor_speed_rad_s,
                             tilt=self.tilt_rad)


def _actuators(p: PlantParams, v_axis: np.ndarray, v_lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kt = p.rotor[:, R_KT]
    speed = np.sqrt(np.hypot(v_axis, v_lat) / kt)
    tilt = np.zeros(p.n_tilts)
    for i in range(p.n_rotors):
        j = int(p.rotor[i, R_TILT])
        if j >= 0:
            tilt[j] = math.atan2(v_lat[i], v_axis[i])
    return speed, tilt


def _accelerations(p: PlantParams, v_axis: np.ndarray, v_lat: np.ndarray) -> np.ndarray:
    speed, tilt = _actuators(p, v_axis, v_lat)
    x = initial_state(p, position=(0.0, 0.0, _ALTITUDE_M), rotor_speed=speed, tilt=tilt)
    throttle = (speed - p.rotor[:, R_OFFSET]) / p.rotor[:, R_SLOPE]
    xdot = f(0.0, x, pack_input(p, throttle, tilt, armed=True), p)
    return np.concatenate([xdot[3:6], xdot[10:13]])


def hover_trim(p: PlantParams) -> PhysicsTrim:
    """The level hover trim of the truth ``p`` (see the module docstring); TrimError if none."""
    af = p.airframe
    n = p.n_rotors
    v_axis, v_lat = np.zeros(n), np.zeros(n)
    free: list[tuple[int, bool]] = []            # (rotor, lateral?) of each unknown
    for i, r in enumerate(af.rotors):
        if r.hover_speed_rad_s is not None:
            v_axis[i] = p.rotor[i, R_KT] * r.hover_speed_rad_s ** 2
            continue
        free.append((i, False))
        if p.rotor[i, R_TILT] >= 0:
            free.append((i, True))
    scale = af.weight_n / n

    def acc(z: np.ndarray) -> np.ndarray:
        va, vl = v_axis.copy(), v_lat.copy()
        for (i, lateral), zi in zip(free, z):
            (vl if lateral else va)[i] = zi
        return _accelerations(p, va, vl)

    # the Jacobian about a point with every axis force positive (the map is not smooth at zero
    # thrust: a negative axis force would be a reversed, not a negative, thrust)
    base = np.array([0.0 if lateral else scale for _, lateral in free])
    step = 0.1 * scale
    jac = np.empty((6, len(free)))
    for k in range(len(free)):
        dz = np.zeros(len(free))
        dz[k] = step
        jac[:, k] = (acc(base + dz) - acc(base - dz)) / (2.0 * step)
    # affine: acc(z) = acc(base) + J (z - base); the minimum-norm z, then two Newton polishes
    z = np.linalg.lstsq(jac, jac @ base - acc(base), rcond=None)[0]
    for _ in range(2):
        z = z + np.linalg.lstsq(jac, -acc(z), rcond=None)[0]
    for (i, lateral), zi in zip(free, z):
        (v_lat if lateral else v_axis)[i] = zi
    v_axis[np.abs(v_axis) < 1e-12 * af.weight_n] = 0.0      # round-off of the solve, not a force
    v_lat[np.abs(v_lat) < 1e-12 * af.weight_n] = 0.0
    residual = float(np.max(np.abs(_accelerations(p, v_axis, v_lat))))
    if residual > 1e-9 * af.gravity_m_s2:
        raise TrimError(f"airframe {af.name!r} cannot hover level: residual acceleration {residual:.3g}")
    down = [af.rotors[i].name for i in range(n) if p.rotor[i, R_TILT] < 0 and v_axis[i] < 0.0]
    if down:
        raise TrimError(f"airframe {af.name!r} cannot hover level: rotor(s) {', '.join(down)} would push downwards")
    speed, tilt = _actuators(p, v_axis, v_lat)
    throttle = (speed - p.rotor[:, R_OFFSET]) / p.rotor[:, R_SLOPE]
    return PhysicsTrim(speed, tilt, throttle, residual)




# -- steady forward flight ------------------------------------------------------------------------

#: the attitude policies of :func:`flight_trim`
ATTITUDES = ("pitch", "level")


@dataclass(frozen=True, eq=False)
class FlightTrim:
    """A steady flight of the truth: straight at ``speed_m_s`` over the ground along ``heading_rad``,
    climbing at ``climb_m_s``, in ``wind_ned_m_s``; the attitude, the actuators, what they cost."""

    speed_m_s: float
    climb_m_s: float
    heading_rad: float
    wind_ned_m_s: np.ndarray
    attitude: str                     #: the policy (:data:`ATTITUDES`)
    roll_rad: float
    pitch_rad: float
    rotor_speed_rad_s: np.ndarray
    tilt_rad: np.ndarray
    throttle_pct: np.ndarray
    thrust_n: np.ndarray              #: Kt Omega^2 per rotor (the thrust model's, before aerodynamics)
    shaft_power_w: float              #: sum Kq Omega^3 (the drag torque times the speed)
    residual: float                   #: max |accelerations| at the trim (m/s^2, rad/s^2)
    saturated: tuple[str, ...]        #: actuators at a limit ("front: full throttle", ...)

    @property
    def velocity_ned(self) -> np.ndarray:
        return _velocity(self.speed_m_s, self.heading_rad, self.climb_m_s)

    def state(self, p: PlantParams, position=(0.0, 0.0, _ALTITUDE_M)) -> np.ndarray:
        """A physics state flying this trim."""
        q = euler_to_quat(self.roll_rad, self.pitch_rad, self.heading_rad)
        return initial_state(p, position=position, quaternion=q, velocity=self.velocity_ned,
                             rotor_speed=self.rotor_speed_rad_s, tilt=self.tilt_rad)

    def as_dict(self, p: PlantParams) -> dict:
        af = p.airframe
        return {"speed_m_s": self.speed_m_s, "climb_m_s": self.climb_m_s, "heading_deg": math.degrees(self.heading_rad),
                "attitude": self.attitude, "roll_deg": math.degrees(self.roll_rad),
                "pitch_deg": math.degrees(self.pitch_rad),
                "rotor_speed_rad_s": {r.name: float(v) for r, v in zip(af.rotors, self.rotor_speed_rad_s)},
                "tilt_deg": {af.rotors[i].name: math.degrees(float(v))
                             for i, v in zip(af.tilting_rotors, self.tilt_rad)},
                "throttle_pct": {r.name: float(v) for r, v in zip(af.rotors, self.throttle_pct)},
                "thrust_n": {r.name: float(v) for r, v in zip(af.rotors, self.thrust_n)},
                "shaft_power_w": self.shaft_power_w, "residual": self.residual, "saturated": list(self.saturated)}


def _velocity(speed: float, heading: float, climb: float) -> np.ndarray:
    return np.array([speed * math.cos(heading), speed * math.sin(heading), -climb])


def _flight_acc(p: PlantParams, roll: float, pitch: float, heading: float, velocity: np.ndarray, wind,
                speed: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """The rigid body's accelerations (world, body rates) flying at ``velocity`` with the attitude
    and the actuators held (throttles from the motor map (1.1), servos at rest at ``tilt``)."""
    x = initial_state(p, position=(0.0, 0.0, _ALTITUDE_M), quaternion=euler_to_quat(roll, pitch, heading),
                      velocity=velocity, rotor_speed=speed, tilt=tilt)
    throttle = (speed - p.rotor[:, R_OFFSET]) / p.rotor[:, R_SLOPE]
    u = pack_input(p, throttle, tilt, armed=True)
    set_wind(p, u, wind)
    xdot = f(0.0, x, u, p)
    return np.concatenate([xdot[3:6], xdot[10:13]])


def _solve(residual, z0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Newton on ``residual(z) = 0`` from ``z0`` with central-difference Jacobians, each step the
    least-squares one (the minimum-norm one when there are more unknowns than equations), clipped
    to [lo, hi]; 30 steps at most."""
    z = np.array(z0, float)
    for _ in range(30):
        r = residual(z)
        if np.max(np.abs(r)) < 1e-12:
            break
        jac = np.empty((r.size, z.size))
        for k in range(z.size):
            h = 1e-6 * max(1.0, abs(z[k]))
            dz = np.zeros(z.size)
            dz[k] = h
            jac[:, k] = (residual(z + dz) - residual(z - dz)) / (2.0 * h)
        z = np.clip(z + np.linalg.lstsq(jac, -r, rcond=None)[0], lo, hi)
    return z


def flight_trim(p: PlantParams, speed_m_s: float, heading_rad: float = 0.0, climb_m_s: float = 0.0,
                wind_ned_m_s=(0.0, 0.0, 0.0), attitude: str = "pitch", start: FlightTrim | None = None) -> FlightTrim:
    """The truth's steady straight flight (zero accelerations at constant velocity, zero body
    rates) at ``speed_m_s`` over the ground along ``heading_rad`` (yaw = heading), climbing at
    ``climb_m_s``, in ``wind_ned_m_s`` (the air's velocity; the airframe's aerodynamics feel the
    airspeed, ``sim.dynamics``). The policies (``attitude``):

    - ``pitch``: the tilts held at the hover trim's; the body's roll and pitch and every rotor's
      speed are the unknowns, as for a conventional multirotor (a square system for four rotors:
      one trim);
    - ``level``: the body level (roll = pitch = 0); each rotor's force along its nominal and its
      tilt axis are the unknowns, as in :func:`hover_trim`, each Newton step the minimum-norm one
      (the allocation's choice): the over-actuated trim that tilts the rotors instead of the body.

    Then the actuator limits: a rotor beyond its full-throttle or below its idle speed, a tilt
    beyond its stops is a TrimError naming the actuator and the value (no steady flight there);
    one at a limit within 1e-6 is listed in ``saturated``. TrimError too when the residual stays
    above 1e-8 of g (no trim, e.g. a side force a level body cannot make). ``start``: a nearby
    trim to start from (a sweep's previous speed)."""
    if attitude not in ATTITUDES:
        raise BadInput(f"attitude policy {attitude!r}: one of {', '.join(ATTITUDES)}")
    for name, v in (("speed", speed_m_s), ("heading", heading_rad), ("climb", climb_m_s)):
        if not math.isfinite(v):
            raise BadInput(f"trim {name} must be finite, got {v!r}")
    wind = np.asarray(wind_ned_m_s, float)
    if wind.shape != (3,) or not np.all(np.isfinite(wind)):
        raise BadInput(f"trim wind must be three finite numbers (NED m/s), got {wind_ned_m_s!r}")
    af = p.airframe
    hover = hover_trim(p)
    vel = _velocity(speed_m_s, heading_rad, climb_m_s)
    if attitude == "pitch":
        roll, pitch, speed, tilt = _pitch_trim(p, hover, vel, heading_rad, wind, start)
    else:
        roll, pitch = 0.0, 0.0
        speed, tilt = _level_trim(p, hover, vel, heading_rad, wind, start)
    tol = 1e-8 * af.gravity_m_s2
    residual = float(np.max(np.abs(_flight_acc(p, roll, pitch, heading_rad, vel, wind, speed, tilt))))
    if residual > tol or not _within(p, speed, tilt):
        # Newton's trim is not one, or not within the actuators' limits: the bounded closest point
        roll, pitch, speed, tilt, residual, bound = _bounded(p, attitude, roll, pitch, speed, tilt, heading_rad, vel,
                                                            wind)
        if residual > tol:
            raise TrimError(f"no steady {attitude} flight of {af.name!r} at {speed_m_s:g} m/s: the closest the "
                            f"actuators come leaves {residual:.3g} m/s^2 (or rad/s^2) unbalanced"
                            + (f", with {', '.join(bound)}" if bound else "")
                            + ("" if attitude == "pitch" else " (the body held level; --attitude pitch lets it pitch)"))
    saturated = _limits(p, speed, tilt, speed_m_s)
    throttle = (speed - p.rotor[:, R_OFFSET]) / p.rotor[:, R_SLOPE]
    kq = np.array([r.drag_coef_n_m_s2 for r in af.rotors])
    return FlightTrim(float(speed_m_s), float(climb_m_s), float(heading_rad), wind, attitude, float(roll),
                      float(pitch), speed, tilt, throttle, p.rotor[:, R_KT] * speed ** 2,
                      float(np.sum(kq * speed ** 3)), residual, saturated)


def _pitch_trim(p, hover, vel, heading, wind, start):
    n = p.n_rotors
    tilt = np.array(hover.tilt_rad)
    z0 = (np.concatenate([[0.0, 0.0], hover.rotor_speed_rad_s]) if start is None or start.attitude != "pitch"
          else np.concatenate([[start.roll_rad, start.pitch_rad], start.rotor_speed_rad_s]))
    lo = np.concatenate([[-1.5, -1.5], np.zeros(n)])
    hi = np.concatenate([[1.5, 1.5], np.full(n, np.inf)])
    z = _solve(lambda z: _flight_acc(p, z[0], z[1], heading, vel, wind, z[2:], tilt), z0, lo, hi)
    return float(z[0]), float(z[1]), z[2:], tilt


def _level_trim(p, hover, vel, heading, wind, start):
    """The level-body trim in ``hover_trim``'s unknowns (each rotor's force along its nominal axis
    and, tilting, its lateral axis; a hover speed pinned in the airframe file is a hover condition,
    free here), by the chord method with the Jacobian of the geometry alone (the plant without its
    aerodynamics, at the hover trim): every step is in the row space of that Jacobian, so the trim
    is the allocation's minimum-norm choice (``v = B^+ w`` for the wrench ``w`` the aerodynamics
    and gravity ask, ``autopilot.allocation``), the steady state its flight reaches."""
    from params.airframe import AeroSpec, RotorAero

    af = p.airframe
    free = []
    for i in range(p.n_rotors):
        free.append((i, False))
        if p.rotor[i, R_TILT] >= 0:
            free.append((i, True))
    kt = p.rotor[:, R_KT]
    bare = pack_params(dataclasses.replace(af, aero=AeroSpec(),
                                           rotors=tuple(dataclasses.replace(r, aero=RotorAero()) for r in af.rotors)))

    def actuators(z):
        va, vl = np.zeros(p.n_rotors), np.zeros(p.n_rotors)
        for (i, lateral), zi in zip(free, z):
            (vl if lateral else va)[i] = zi
        return _actuators(p, va, vl)

    def forces(speed, tilt):
        rt = _rotor_tilts(p, tilt)
        v = kt * speed ** 2
        return np.array([(v * np.sin(rt) if lateral else v * np.cos(rt))[i] for i, lateral in free])

    z_hover = forces(hover.rotor_speed_rad_s, hover.tilt_rad)
    jac = np.empty((6, len(free)))
    for k in range(len(free)):
        h = 1e-4 * af.weight_n
        dz = np.zeros(len(free))
        dz[k] = h
        jac[:, k] = (_flight_acc(bare, 0.0, 0.0, 0.0, np.zeros(3), np.zeros(3), *actuators(z_hover + dz))
                     - _flight_acc(bare, 0.0, 0.0, 0.0, np.zeros(3), np.zeros(3), *actuators(z_hover - dz))) / (2 * h)
    pinv = np.linalg.pinv(jac)
    z = z_hover if start is None or start.attitude != "level" else forces(start.rotor_speed_rad_s, start.tilt_rad)
    for _ in range(200):
        r = _flight_acc(p, 0.0, 0.0, heading, vel, wind, *actuators(z))
        if np.max(np.abs(r)) < 1e-13:
            break
        z = z - pinv @ r
    return actuators(z)


def _within(p: PlantParams, speed: np.ndarray, tilt: np.ndarray) -> bool:
    af = p.airframe
    ok = all(r.motor.speed_min_rad_s * (1 - 1e-6) - 1e-9 <= om <= r.motor.speed_max_rad_s * (1 + 1e-6)
             for r, om in zip(af.rotors, speed))
    return ok and all(af.rotors[i].tilt.min_rad - 1e-9 <= a <= af.rotors[i].tilt.max_rad + 1e-9
                      for i, a in zip(af.tilting_rotors, tilt))


def _bounded(p: PlantParams, attitude: str, roll, pitch, speed, tilt, heading, vel, wind):
    """The actuator-bounded point closest to a trim (scipy's bounded least squares over the
    attitude, the rotor speeds within idle and full throttle and, ``level``, the tilts within their
    stops), from Newton's point: (roll, pitch, speeds, tilts, its residual, the actuators held at a
    bound there)."""
    from scipy.optimize import least_squares

    af = p.airframe
    n = p.n_rotors
    lo_s = np.array([r.motor.speed_min_rad_s for r in af.rotors])
    hi_s = np.array([r.motor.speed_max_rad_s for r in af.rotors])
    lo_t = np.array([af.rotors[i].tilt.min_rad for i in af.tilting_rotors])
    hi_t = np.array([af.rotors[i].tilt.max_rad for i in af.tilting_rotors])
    pitched = attitude == "pitch"
    k = 2 if pitched else 0
    lo = np.concatenate([[-1.5, -1.5] if pitched else [], lo_s, [] if pitched else lo_t])
    hi = np.concatenate([[1.5, 1.5] if pitched else [], hi_s, [] if pitched else hi_t])
    z0 = np.clip(np.concatenate([[roll, pitch] if pitched else [], speed, [] if pitched else tilt]), lo, hi)
    z0 = np.minimum(np.maximum(z0, lo + 1e-9 * (hi - lo)), hi - 1e-9 * (hi - lo))      # strictly inside

    def split(z):
        return ((z[0], z[1]) if pitched else (0.0, 0.0)), z[k:k + n], (np.array(tilt) if pitched else z[k + n:])

    def res(z):
        (r, q), om, a = split(z)
        return _flight_acc(p, r, q, heading, vel, wind, om, a)

    sol = least_squares(res, z0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    (r, q), om, a = split(sol.x)
    bound = [f"{rt.name} at {'full throttle' if om[i] >= hi_s[i] * (1 - 1e-4) else 'idle'}"
             for i, rt in enumerate(af.rotors) if om[i] >= hi_s[i] * (1 - 1e-4) or om[i] <= lo_s[i] + 1e-6]
    if not pitched:
        bound += [f"the tilt of {af.rotors[i].name} at its {math.degrees(a[j]):+.0f} deg stop"
                  for j, i in enumerate(af.tilting_rotors) if a[j] >= hi_t[j] - 1e-6 or a[j] <= lo_t[j] + 1e-6]
    return float(r), float(q), np.array(om), np.array(a), float(np.max(np.abs(res(sol.x)))), bound


def _rotor_tilts(p: PlantParams, tilt: np.ndarray) -> np.ndarray:
    """Each rotor's tilt angle (0 for a fixed rotor) from the servos' ``tilt``."""
    out = np.zeros(p.n_rotors)
    for i in range(p.n_rotors):
        j = int(p.rotor[i, R_TILT])
        if j >= 0:
            out[i] = tilt[j]
    return out


def _limits(p: PlantParams, speed: np.ndarray, tilt: np.ndarray, v: float) -> tuple[str, ...]:
    """The actuators at a limit (within 1e-6); TrimError for one beyond it."""
    af = p.airframe
    at = []
    for r, om in zip(af.rotors, speed):
        top, idle = r.motor.speed_max_rad_s, r.motor.speed_min_rad_s
        if om > top * (1.0 + 1e-6):
            raise TrimError(f"no steady flight of {af.name!r} at {v:g} m/s: rotor {r.name} would need {om:.1f} rad/s, "
                            f"above its {top:.1f} rad/s at full throttle")
        if om < idle * (1.0 - 1e-6) - 1e-9:
            raise TrimError(f"no steady flight of {af.name!r} at {v:g} m/s: rotor {r.name} would need {om:.1f} rad/s, "
                            f"below its {idle:.1f} rad/s at idle")
        if om >= top * (1.0 - 1e-6):
            at.append(f"{r.name}: full throttle")
    for j, i in enumerate(af.tilting_rotors):
        t = af.rotors[i].tilt
        a = float(tilt[j])
        if a > t.max_rad + 1e-9 or a < t.min_rad - 1e-9:
            raise TrimError(f"no steady flight of {af.name!r} at {v:g} m/s: the tilt of {af.rotors[i].name} would be "
                            f"{math.degrees(a):.2f} deg, beyond its stops [{math.degrees(t.min_rad):g}, "
                            f"{math.degrees(t.max_rad):g}] deg")
        if a >= t.max_rad - 1e-6 or a <= t.min_rad + 1e-6:
            at.append(f"{af.rotors[i].name}: tilt at its stop")
    return tuple(at)


def trim_sweep(p, speeds, heading_rad: float, climb: float, wind, attitude: str) -> tuple[list, list]:
    """(the trims, the speeds without one as (speed, why)), each speed started from the last trim."""
    trims, missing, last = [], [], None
    for v in speeds:
        try:
            last = flight_trim(p, v, heading_rad, climb, wind, attitude, start=last)
            trims.append(last)
        except TrimError as exc:
            missing.append((v, str(exc)))
            last = None
    return trims, missing


__all__ = ["ATTITUDES", "FlightTrim", "PhysicsTrim", "TrimError", "flight_trim", "hover_trim", "trim_sweep"]
