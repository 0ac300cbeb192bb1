"""Reference trajectories: pure functions of simulation time returning a full :class:`Setpoint`.

A trajectory is a position part and an attitude part:

- position: :class:`QuinticPath` (rest-to-rest quintic segments between waypoints, continuous
  acceleration; take-off and landing are such segments) or :class:`Lemniscate` (thesis (2.40)
  with a smoothly ramped phase rate);
- attitude: :class:`AttitudeSegments` (quintic rotations about a body axis, so e.g. "-180 deg
  about z_b" of the thesis' §2.2.3 is exactly that) or :class:`EulerAttitude` (Z-Y-X Euler angles
  given as jets, e.g. a yaw along the lemniscate's tangent plus a roll sinusoid).

Each returns position, velocity, acceleration, jerk and snap, and attitude, body rate, angular
acceleration and angular jerk, all analytic (closed forms or :mod:`autopilot.jet`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Sequence

import numpy as np

from autopilot import jet as J
from autopilot.messages import Setpoint
from autopilot.rotation import euler_to_rot, rot_to_quat, rotvec_to_rot
from params.errors import BadInput

# -- scalar profiles --------------------------------------------------------------------------


def quintic_profile(t: float, t0: float, t1: float) -> tuple[float, float, float, float, float]:
    """(s, s', s'', s''', s'''') in time of the rest-to-rest quintic on [t0, t1]."""
    if not t1 > t0:
        raise ValueError(f"quintic segment needs t1 > t0, got [{t0}, {t1}]")
    if t <= t0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0, 0.0, 0.0, 0.0
    d = t1 - t0
    x = (t - t0) / d
    return (x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x),
            30.0 * x * x * (1.0 - x) ** 2 / d,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / d ** 2,
            60.0 * (1.0 - 6.0 * x + 6.0 * x * x) / d ** 3,
            (-360.0 + 720.0 * x) / d ** 4)


def quintic_integral(t: float, t0: float, t1: float) -> float:
    """Integral of the quintic blend from t0 to t (it is t - t0 - (t1 - t0)/2 after t1)."""
    if t <= t0:
        return 0.0
    d = t1 - t0
    if t >= t1:
        return t - t1 + 0.5 * d
    x = (t - t0) / d
    return d * x ** 4 * (2.5 - 3.0 * x + x * x)


def ramped_integral(t: float, rate: float, t_start: float, ramp: float, cruise: float) -> list[float]:
    """A rate ramped from 0 to ``rate`` over ``ramp`` s from ``t_start`` (quintic), held for
    ``cruise`` s and ramped back to 0 over ``ramp`` s: [its integral from t_start, the rate and its
    first three derivatives] at ``t`` (the phase of a lemniscate or a circle, a leg's distance)."""
    t1 = t_start + ramp + cruise
    up = quintic_profile(t, t_start, t_start + ramp)
    down = quintic_profile(t, t1, t1 + ramp)
    value = rate * (quintic_integral(t, t_start, t_start + ramp) - quintic_integral(t, t1, t1 + ramp))
    return [value] + [rate * (a - b) for a, b in zip(up, down)][:4]


# -- position ---------------------------------------------------------------------------------

PositionSample = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class QuinticPath:
    """Rest-to-rest quintic segments: ``waypoints`` = [(t, (n, e, d)), ...], times increasing.

    Before the first time the vehicle holds the first point, after the last the last point.
    """

    waypoints: tuple[tuple[float, tuple[float, float, float]], ...]

    def __post_init__(self):
        times = [w[0] for w in self.waypoints]
        if len(times) < 1 or any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"waypoint times must be strictly increasing, got {times}")

    def __call__(self, t: float) -> PositionSample:
        wps = self.waypoints
        k = 0
        while k + 1 < len(wps) and t >= wps[k + 1][0]:
            k += 1
        p0 = np.asarray(wps[k][1], float)
        if k + 1 == len(wps):
            z = np.zeros(3)
            return p0, z, z, z, z
        p1 = np.asarray(wps[k + 1][1], float)
        prof = quintic_profile(t, wps[k][0], wps[k + 1][0])
        d = p1 - p0
        return p0 + prof[0] * d, prof[1] * d, prof[2] * d, prof[3] * d, prof[4] * d


@dataclass(frozen=True)
class Leg:
    """A straight leg: from ``start`` (NED) along ``heading`` (rad from north) at ``speed`` (m/s),
    the speed ramped in over ``ramp`` s from ``t_start`` (quintic) and out over ``ramp`` s after
    ``cruise`` s at full speed; then the vehicle holds where it stopped. Forward flight at a
    constant speed for the trims of ``sim.trim.flight_trim`` to be flown."""

    speed: float = 8.0
    cruise: float = 20.0
    ramp: float = 4.0
    heading: float = 0.0
    start: tuple[float, float, float] = (0.0, 0.0, -2.5)
    t_start: float = 0.0

    @property
    def t_end(self) -> float:
        return self.t_start + 2.0 * self.ramp + self.cruise

    def __call__(self, t: float) -> PositionSample:
        dist, *rate = ramped_integral(t, self.speed, self.t_start, self.ramp, self.cruise)
        u = np.array([math.cos(self.heading), math.sin(self.heading), 0.0])
        return (np.asarray(self.start, float) + dist * u, rate[0] * u, rate[1] * u, rate[2] * u, rate[3] * u)


class _RampedPhase:
    """The phase of a closed path flown ``laps`` times at the phase rate ``omega``, ramped in over
    ``ramp`` s from ``t_start`` and out over the last ``ramp`` s (the lemniscate's, the circle's)."""

    @property
    def cruise_time(self) -> float:
        """Seconds at full phase rate, between the two ramps."""
        return (self.laps * 2.0 * math.pi - self.omega * self.ramp) / self.omega

    @property
    def t_end(self) -> float:
        return self.t_start + 2.0 * self.ramp + self.cruise_time

    def phase(self, t: float) -> J.Jet:
        """phi(t) as a jet: the integral of omega * (ramp up - ramp down)."""
        if self.cruise_time < 0.0:
            raise ValueError("laps too short for the ramps")
        value, *rate = ramped_integral(t, self.omega, self.t_start, self.ramp, self.cruise_time)
        return J.Jet.from_derivatives([self.phase0 + value] + rate[:J.ORDER - 1])


@dataclass(frozen=True)
class Circle(_RampedPhase):
    """A circle of ``radius`` (m) about ``centre`` (north, east) at ``height``, flown at ``speed``
    (m/s), the phase (from north towards east) growing: clockwise seen from above, starting at
    phase ``phase0``: the phase rate ramped in over ``ramp`` s from
    ``t_start`` (quintic) and out over ``ramp`` s after ``laps`` turns' worth less the ramps; then
    the vehicle holds. A steady turn: a constant centripetal acceleration ``speed^2 / radius``."""

    radius: float = 16.0
    speed: float = 8.0
    laps: float = 1.0
    ramp: float = 4.0
    t_start: float = 0.0
    height: float = -2.5
    centre: tuple[float, float] = (0.0, 0.0)
    phase0: float = math.pi

    @property
    def omega(self) -> float:
        return self.speed / self.radius

    def tangent_yaw(self, t: float) -> J.Jet:
        """The heading along the path: the phase plus 90 deg."""
        return self.phase(t) + 0.5 * math.pi

    def __call__(self, t: float) -> PositionSample:
        s, c = J.sincos(self.phase(t))
        n, e = self.radius * c + self.centre[0], self.radius * s + self.centre[1]
        dn, de = n.derivatives(), e.derivatives()
        out = [np.array([dn[k], de[k], 0.0]) for k in range(J.ORDER)]
        out[0][2] = self.height
        return tuple(out)


@dataclass(frozen=True)
class Lemniscate(_RampedPhase):
    """Lemniscate of Bernoulli, thesis (2.40), with phase phi(t) and a smooth start and stop.

    ``p = [sin(2 phi) / (3 - cos(2 phi)), 2 cos(phi) / (3 - cos(2 phi)), height]`` (+ centre).
    The phase rate ramps from 0 to ``omega`` over ``ramp`` seconds from ``t_start`` (quintic),
    runs until the phase has advanced by ``laps * 2 pi`` and ramps back to 0 symmetrically; the
    vehicle then holds. ``phase0 = pi/2`` starts at the crossing point (0, 0).
    """

    omega: float = 0.5
    laps: float = 3.0
    ramp: float = 5.0
    t_start: float = 0.0
    height: float = -2.5
    phase0: float = math.pi / 2
    centre: tuple[float, float] = (0.0, 0.0)

    def _position(self, trig) -> tuple[J.Jet, J.Jet]:
        s1, c1, s2, c2 = trig
        den = 3.0 - c2
        return s2 / den + self.centre[0], 2.0 * c1 / den + self.centre[1]

    def tangent_yaw(self, t: float) -> J.Jet:
        """Yaw along the path tangent dp/dphi (defined at zero speed, unlike (2.41)-(2.42))."""
        s1, c1, s2, c2 = _trig_at(self, t)
        tx = 6.0 * c2 - 2.0                              # numerators of dx/dphi, dy/dphi
        ty = -2.0 * s1 * (3.0 - c2) - 4.0 * c1 * s2
        return J.atan2(ty, tx, branch=0.0)

    def __call__(self, t: float) -> PositionSample:
        n, e = self._position(_trig_at(self, t))
        dn, de = n.derivatives(), e.derivatives()
        out = [np.array([dn[k], de[k], 0.0]) for k in range(J.ORDER)]
        out[0][2] = self.height
        return tuple(out)


def _phase_trig(lem: Lemniscate, phi: J.Jet) -> tuple[J.Jet, J.Jet, J.Jet, J.Jet]:
    s1, c1 = J.sincos(phi)
    s2, c2 = J.sincos(2.0 * phi)
    return s1, c1, s2, c2


@functools.lru_cache(maxsize=8)
def _trig_at(lem: Lemniscate, t: float) -> tuple[J.Jet, J.Jet, J.Jet, J.Jet]:
    """sin/cos of phi(t) and 2 phi(t), shared by the position and the tangent yaw of one
    reference sample (the jets are never mutated, so sharing them is safe)."""
    return _phase_trig(lem, lem.phase(t))


# -- attitude ---------------------------------------------------------------------------------

AttitudeSample = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _axis_angle(r: np.ndarray) -> tuple[np.ndarray, float]:
    """Axis and angle (in [0, pi]) of a rotation matrix; refuses angles within 1e-6 of pi."""
    q = rot_to_quat(r)
    s = np.linalg.norm(q[1:])
    angle = 2.0 * math.atan2(s, q[0])
    if angle < 1e-12:
        return np.array([0.0, 0.0, 1.0]), 0.0
    if abs(angle - math.pi) < 1e-6:
        raise ValueError("a rotation of 180 deg has no unique axis: give the segment as (axis, angle)")
    return q[1:] / s, angle


@dataclass(frozen=True)
class AttitudeSegments:
    """Quintic rotations about body axes: R(t) = R_k exp(s(t) angle hat(axis)) on [t0, t1].

    ``segments`` = [(t0, t1, spec), ...] with ``spec`` either ("body", axis, angle_rad), a
    rotation about a body axis, or ("to", R_target), the shortest rotation to an attitude.
    The body rate is ``s' angle axis``, its derivatives ``s'' angle axis`` and ``s''' angle axis``.
    """

    start: np.ndarray
    segments: tuple = ()

    @cached_property
    def _plan(self):
        """The segments resolved once: (t0, t1, R at t0, body axis, angle) and the final R."""
        r = np.asarray(self.start, float)
        plan = []
        last = -math.inf
        for t0, t1, spec in self.segments:
            if not (t1 > t0 >= last):
                raise ValueError(f"attitude segments must be ordered and non-overlapping, got [{t0}, {t1}]")
            if spec[0] == "body":
                axis = np.asarray(spec[1], float)
                axis = axis / np.linalg.norm(axis)
                angle = float(spec[2])
            elif spec[0] == "to":
                axis, angle = _axis_angle(r.T @ np.asarray(spec[1], float))
            else:
                raise ValueError(f"unknown attitude segment kind {spec[0]!r}")
            plan.append((t0, t1, r, axis, angle))
            r = r @ rotvec_to_rot(angle * axis)
            last = t1
        return plan, r

    def __call__(self, t: float) -> AttitudeSample:
        plan, r_end = self._plan
        z = np.zeros(3)
        r_prev = np.asarray(self.start, float)
        for t0, t1, r0, axis, angle in plan:
            if t < t0:
                return r0, z, z, z
            if t < t1:
                s = quintic_profile(t, t0, t1)
                return (r0 @ rotvec_to_rot(s[0] * angle * axis), s[1] * angle * axis, s[2] * angle * axis,
                        s[3] * angle * axis)
            r_prev = r0 @ rotvec_to_rot(angle * axis)
        return r_prev if plan else r_end, z, z, z


@dataclass(frozen=True)
class EulerAttitude:
    """Attitude from Z-Y-X Euler-angle jets (roll, pitch, yaw) = ``angles(t)``.

    Body rate by the thesis' (1.26), ``w = G(phi, theta) [phi', theta', psi']``, evaluated on
    jets, so its first and second derivatives come exactly.
    """

    angles: Callable[[float], tuple[J.Jet, J.Jet, J.Jet]]

    def __call__(self, t: float) -> AttitudeSample:
        phi, theta, psi = self.angles(t)
        sp, cp = J.sincos(phi)
        st, ct = J.sincos(theta)
        dphi, dth, dpsi = phi.diff(), theta.diff(), psi.diff()
        w = (dphi - st * dpsi, cp * dth + sp * ct * dpsi, -sp * dth + cp * ct * dpsi)
        r = euler_to_rot(phi.value, theta.value, psi.value)
        ws = [np.array([c.derivative(k) for c in w]) for k in range(3)]
        return r, ws[0], ws[1], ws[2]


def constant_attitude(r: np.ndarray) -> Callable[[float], AttitudeSample]:
    z = np.zeros(3)
    r = np.asarray(r, float)
    return lambda t: (r, z, z, z)


# -- composition ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """Position part + attitude part (+ when the motors may spin) -> :class:`Setpoint`."""

    position: Callable[[float], PositionSample]
    attitude: Callable[[float], AttitudeSample]
    armed: Callable[[float], bool] = lambda t: True

    def __call__(self, t: float) -> Setpoint:
        p, v, a, j, s = self.position(t)
        r, w, wd, wdd = self.attitude(t)
        return Setpoint(t=t, position=p, rotation=r, velocity=v, acceleration=a, jerk=j, snap=s,
                        angular_velocity=w, angular_acceleration=wd, angular_jerk=wdd,
                        armed=bool(self.armed(t)))


def hold(position: Sequence[float], rotation: np.ndarray | None = None) -> Trajectory:
    """Hold a pose."""
    return Trajectory(QuinticPath(((0.0, tuple(position)),)),
                      constant_attitude(np.eye(3) if rotation is None else rotation))


@dataclass(frozen=True)
class TakeoffHoldLand:
    """Take off from ``start`` to ``hover`` over [0, t_up], hold, land back over [t_down, t_land].

    ``armed`` is True until ``t_land + disarm_delay``: the vehicle disarms on the ground.
    """

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hover: tuple[float, float, float] = (0.0, 0.0, -2.5)
    t_up: float = 8.0
    t_down: float = 30.0
    t_land: float = 38.0
    disarm_delay: float = 1.0

    def __call__(self, t: float) -> Setpoint:
        path = QuinticPath(((0.0, self.start), (self.t_up, self.hover), (self.t_down, self.hover),
                            (self.t_land, self.start)))
        return Trajectory(path, constant_attitude(np.eye(3)),
                          lambda tt: tt < self.t_land + self.disarm_delay)(t)


class SampledTrajectory:
    """A trajectory known in advance, evaluated once on the flight's time grid.

    ``times_us`` are the integer microseconds at which the flight stack will ask (its control
    ticks); each sample is computed by ``trajectory(t_us * 1e-6)`` exactly as a live call would,
    so a call at one of those times returns the very same values (bit for bit), from the table.
    Any other time is computed live. This takes the reference evaluation (the `eight`'s jets)
    off the SITL's lockstep hot path and pays it once at start-up instead.
    The cached samples are shared: callers must not mutate them (Setpoint is frozen).
    """

    def __init__(self, trajectory: Callable[[float], Setpoint], times_us):
        self.trajectory = trajectory
        self._table = {int(k): trajectory(int(k) * 1e-6) for k in times_us}

    def __call__(self, t: float) -> Setpoint:
        sp = self._table.get(int(round(t * 1e6)))
        if sp is not None and sp.t == t:
            return sp
        return self.trajectory(t)


class RowTrajectory:
    """A flight file's rows (t, n, e, d[, yaw[, roll, pitch]]) (s, m NED, rad; ``params.flightfile``)
    as a trajectory: the position linear between rows with the segment's velocity as feed-forward;
    the Z-Y-X Euler angles linear too (yaw unwrapped), with the matching body rates. Times start at
    tau = 0 (the first row's t); after the last row it holds the last pose."""

    def __init__(self, rows: np.ndarray):
        rows = np.asarray(rows, float)
        if rows.ndim != 2 or rows.shape[0] < 2 or rows.shape[1] not in (4, 5, 7):
            raise BadInput("a flight needs >= 2 rows of t,n,e,d[,yaw[,roll,pitch]]")
        if not np.all(np.isfinite(rows)):
            raise BadInput("a flight holds NaN or infinite values")
        t = rows[:, 0] - rows[0, 0]
        if np.any(np.diff(t) <= 0):
            raise BadInput("a flight's times must be strictly increasing")
        self.t = t
        self.p = rows[:, 1:4]
        self.has_att = rows.shape[1] >= 5
        self.eul = np.zeros((len(t), 3))
        if self.has_att:
            self.eul[:, 2] = np.unwrap(rows[:, 4])
        if rows.shape[1] == 7:
            self.eul[:, 0], self.eul[:, 1] = rows[:, 5], rows[:, 6]
        self.duration = float(t[-1])

    def sample(self, tau: float):
        """(position, velocity, rotation or None, body rates or None) at ``tau``: no attitude
        without a yaw column."""
        t = self.t
        k = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2))
        dt = t[k + 1] - t[k]
        s = min(1.0, max(0.0, (tau - t[k]) / dt))
        moving = tau < t[-1]
        vel = (self.p[k + 1] - self.p[k]) / dt if moving else np.zeros(3)
        pos = self.p[k] + s * (self.p[k + 1] - self.p[k])
        if not self.has_att:
            return pos, vel, None, None
        rate = (self.eul[k + 1] - self.eul[k]) / dt if moving else np.zeros(3)
        roll, pitch, yaw = self.eul[k] + s * (self.eul[k + 1] - self.eul[k])
        dr, dp, dy = rate
        # Z-Y-X Euler rates -> body rates
        w = np.array([dr - dy * math.sin(pitch),
                      dp * math.cos(roll) + dy * math.cos(pitch) * math.sin(roll),
                      -dp * math.sin(roll) + dy * math.cos(pitch) * math.cos(roll)])
        return pos, vel, euler_to_rot(roll, pitch, yaw), w

    def __call__(self, t: float) -> Setpoint:
        pos, vel, rot, w = self.sample(t)
        return Setpoint(t=t, position=pos, rotation=np.eye(3) if rot is None else rot, velocity=vel,
                        angular_velocity=np.zeros(3) if w is None else w)
