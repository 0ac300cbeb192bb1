"""Truth-model parameters packed for the physics kernels, the state layout and a typed view.

The physics state is one float64 array whose size comes from the airframe::

    [0:3]    position, world NED (m)
    [3:6]    velocity, world NED (m/s)
    [6:10]   attitude quaternion (w, x, y, z), body FRD -> world NED, unit norm
    [10:13]  angular velocity, body FRD (rad/s)
    [13:13+R]            rotor speeds Omega_i (rad/s, >= 0), motor lag states of (1.2)
    [13+R:13+R+sum n_j]  servo states, n_j per tilt servo (controllable canonical form of (1.3))

The input vector ``u`` is::

    [0:R]        throttle commands (%), clamped in the motor model
    [R:R+T]      tilt commands (rad), clamped to the servo limits
    [R+T]        armed flag (1.0 armed, 0.0 disarmed: motors spin down to 0)
    [R+T+1:+3]   external force, world NED (N)
    [R+T+4:+3]   external torque, body FRD (N*m)
    [R+T+7:+3]   wind, world NED (m/s): the air's velocity, felt through the aerodynamic terms
                 of an airframe that has them (``Airframe.aero_active``; ``sim.dynamics``)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from autopilot.rotation import quat_to_rot
from params import Airframe
from params.errors import BadInput

# columns of PlantParams.rotor
R_POS, R_AXIS, R_LAT = 0, 3, 6
R_KT, R_KQ, R_SPIN, R_IPROP, R_SLOPE, R_OFFSET, R_TAU, R_THR_MIN, R_THR_MAX, R_TILT = range(9, 19)
# the actuator-fault columns (``sim.faults``): effectiveness (thrust and drag torque times it,
# 1 = healthy) and the motor's failure (R_OK, R_OFF: commanded to 0 rad/s, R_STUCK: speed held)
R_EFF, R_FAIL = 19, 20
# the aerodynamic columns (``params.airframe.RotorAero``: RotorPy's k_d, k_z, k_h, k_flap) and
# the propeller radius (ground effect)
R_KD, R_KZ, R_KH, R_KFLAP, R_RADIUS = 21, 22, 23, 24, 25
ROTOR_COLS = 26
R_OK, R_OFF, R_STUCK = 0.0, 1.0, 2.0
# entries of PlantParams.scalars
S_MASS, S_G, S_GYRO, S_NR, S_NT, S_DAMP, S_REACT, S_SERVO_OFF = 0, 1, 2, 3, 4, 5, 8, 9
# aerodynamics: any term on (1.0), the parasitic drag per body axis (3), ground effect on (1.0)
S_AERO, S_CD, S_GE = 10, 11, 14
N_SCALARS = 15
# columns of PlantParams.servo_meta; SV_HOLD (1: the servo is frozen where it is) and SV_RATE
# (the output's slew limit, rad/s; inf when healthy) are the actuator-fault columns (``sim.faults``)
SV_OFF, SV_N, SV_MIN, SV_MAX, SV_HOLD, SV_RATE = 0, 1, 2, 3, 4, 5
SERVO_COLS = 6

BASE = 13  # position, velocity, quaternion, angular velocity


@dataclass(frozen=True, eq=False)
class ServoStateSpace:
    """State-space realisation (A, B, C) of one servo transfer function (1.3), D = 0."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    @property
    def order(self) -> int:
        return self.a.shape[0]

    def steady_state(self, output: float) -> np.ndarray:
        """State at rest with output ``output`` (reference = output / DC gain)."""
        x_per_ref = -np.linalg.solve(self.a, self.b)
        return x_per_ref * (output / float(self.c @ x_per_ref))


def servo_state_space(numerator, denominator) -> ServoStateSpace:
    """Controllable canonical realisation of the servo's num/den (1.3), strictly proper: the
    companion form scipy's ``tf2ss`` gives (A's first row -a_1..-a_n of the monic denominator,
    ones below the diagonal, B = e_1, C = the monic numerator's coefficients), written out in
    numpy: importing ``scipy.signal`` is a large part of a physics process' start-up (``BENCHMARKS.md``;
    tests/test_physics.py checks it against ``tf2ss``). ValueError for a numerator of the
    denominator's degree or higher, a zero leading coefficient or a non-finite one."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(numerator, float)), "f")
    den = np.atleast_1d(np.asarray(denominator, float))
    if den.ndim != 1 or num.ndim != 1 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError("servo transfer function: numerator and denominator must be finite 1-D coefficients")
    if den.size < 2 or den[0] == 0.0:
        raise ValueError("servo transfer function: the denominator needs degree 1 or more and a non-zero leading "
                         "coefficient")
    n = den.size - 1
    if num.size > n:
        raise ValueError("servo transfer function must be strictly proper")
    a = np.zeros((n, n))
    a[0] = -den[1:] / den[0]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    c = np.zeros(n)
    if num.size:
        c[n - num.size:] = num / den[0]
    return ServoStateSpace(a=a, b=b, c=c)


@dataclass(frozen=True, eq=False)
class PlantParams:
    """The ``p`` of ``xdot = f(t, x, u, p)``: an airframe packed into arrays for the kernels."""

    airframe: Airframe
    scalars: np.ndarray
    rotor: np.ndarray
    inertia: np.ndarray
    inertia_inv: np.ndarray
    servo_a: np.ndarray
    servo_b: np.ndarray
    servo_c: np.ndarray
    servo_meta: np.ndarray
    servos: tuple[ServoStateSpace, ...]
    n_state: int
    n_input: int

    @functools.cached_property
    def blob(self) -> np.ndarray:
        """The eight kernel arrays (scalars, rotor, inertia, its inverse, servo A, B, C, meta) in
        one read-only float64 array, the per-sample kernels' one argument (``sim.dynamics.unpack``
        gives the views back): unboxing an array argument costs 0.1-0.2 us a call. The header is
        the shapes, three entries per array (unused dimensions 1), then the data in that order.
        Built once per parameter set (a fault's set is a new one, ``sim.faults``)."""
        arrays = (self.scalars, self.rotor, self.inertia, self.inertia_inv, self.servo_a, self.servo_b,
                  self.servo_c, self.servo_meta)
        head = [float(d) for a in arrays for d in (a.shape + (1, 1))[:3]]
        out = np.concatenate([np.array(head)] + [np.ascontiguousarray(a, dtype=np.float64).ravel() for a in arrays])
        out.flags.writeable = False
        return out

    @property
    def n_rotors(self) -> int:
        return self.airframe.n_rotors

    @property
    def n_tilts(self) -> int:
        return self.airframe.n_tilts

    @property
    def rotor_offset(self) -> int:
        return BASE

    @property
    def servo_offset(self) -> int:
        return BASE + self.n_rotors


def pack_params(airframe: Airframe, gyroscopic: bool | None = None,
                rotor_reaction: bool | None = None) -> PlantParams:
    """Pack an airframe (the *truth*) for the physics; the flags override the file's ones."""
    n_r, n_t = airframe.n_rotors, airframe.n_tilts
    rot = np.zeros((n_r, ROTOR_COLS))
    tilt_index = {i: j for j, i in enumerate(airframe.tilting_rotors)}
    for i, r in enumerate(airframe.rotors):
        rot[i, R_POS:R_POS + 3] = r.position_m
        rot[i, R_AXIS:R_AXIS + 3] = r.thrust_axis
        if r.tilt is not None:
            rot[i, R_LAT:R_LAT + 3] = r.lateral_axis
        rot[i, R_KT] = r.thrust_coef_n_s2
        rot[i, R_KQ] = r.drag_coef_n_m_s2
        rot[i, R_SPIN] = r.spin
        rot[i, R_IPROP] = r.prop_inertia_kg_m2
        rot[i, R_SLOPE] = r.motor.map_slope_rad_s_per_pct
        rot[i, R_OFFSET] = r.motor.map_offset_rad_s
        rot[i, R_TAU] = r.motor.time_constant_s
        rot[i, R_THR_MIN] = r.motor.throttle_min_pct
        rot[i, R_THR_MAX] = r.motor.throttle_max_pct
        rot[i, R_TILT] = tilt_index.get(i, -1)
        rot[i, R_EFF] = 1.0
        rot[i, R_FAIL] = R_OK
        a = r.aero
        rot[i, R_KD:R_RADIUS + 1] = (a.rotor_drag_kg_rad, a.induced_inflow_kg_rad, a.translational_lift_kg_m,
                                     a.flapping_kg_m_rad, a.radius_m)
    servos = tuple(servo_state_space(airframe.rotors[i].tilt.servo.numerator,
                                     airframe.rotors[i].tilt.servo.denominator)
                   for i in airframe.tilting_rotors)
    n_max = max((s.order for s in servos), default=1)
    sa = np.zeros((max(n_t, 1), n_max, n_max))
    sb = np.zeros((max(n_t, 1), n_max))
    sc = np.zeros((max(n_t, 1), n_max))
    meta = np.zeros((max(n_t, 1), SERVO_COLS))
    meta[:, SV_RATE] = np.inf
    off = 0
    for j, (i, s) in enumerate(zip(airframe.tilting_rotors, servos)):
        n = s.order
        sa[j, :n, :n] = s.a
        sb[j, :n] = s.b
        sc[j, :n] = s.c
        meta[j, :SV_HOLD] = (off, n, airframe.rotors[i].tilt.min_rad, airframe.rotors[i].tilt.max_rad)
        off += n
    gyro = airframe.gyroscopic if gyroscopic is None else gyroscopic
    react = airframe.rotor_reaction if rotor_reaction is None else rotor_reaction
    scal = np.zeros(N_SCALARS)
    scal[S_MASS] = airframe.mass_kg
    scal[S_G] = airframe.gravity_m_s2
    scal[S_GYRO] = 1.0 if gyro else 0.0
    scal[S_NR] = n_r
    scal[S_NT] = n_t
    scal[S_DAMP:S_DAMP + 3] = airframe.rate_damping_n_m_s
    scal[S_REACT] = 1.0 if react else 0.0
    scal[S_SERVO_OFF] = BASE + n_r
    scal[S_AERO] = 1.0 if airframe.aero_active else 0.0
    scal[S_CD:S_CD + 3] = airframe.aero.parasitic_drag_n_s2_m2
    scal[S_GE] = 1.0 if airframe.aero.ground_effect else 0.0
    inertia = np.array(airframe.inertia_kg_m2)
    return PlantParams(airframe=airframe, scalars=scal, rotor=rot, inertia=inertia,
                       inertia_inv=np.linalg.inv(inertia), servo_a=sa, servo_b=sb, servo_c=sc,
                       servo_meta=meta, servos=servos, n_state=BASE + n_r + off,
                       n_input=n_r + n_t + 10)


def pack_input(p: PlantParams, throttle_pct, tilt_cmd_rad=(), armed: bool = True,
               force_ned=(0.0, 0.0, 0.0), torque_frd=(0.0, 0.0, 0.0), out: np.ndarray | None = None) -> np.ndarray:
    """Build the input vector ``u`` (layout in the module docstring); into ``out`` (every entry
    written) when given, a loop's own buffer."""
    n_r, n_t = p.n_rotors, p.n_tilts
    u = np.zeros(p.n_input) if out is None else out
    u[:n_r] = throttle_pct
    u[n_r:n_r + n_t] = tilt_cmd_rad
    u[n_r + n_t] = 1.0 if armed else 0.0
    set_external(p, u, force_ned, torque_frd)
    return u


def set_commands(p: PlantParams, u: np.ndarray, commands, armed: bool) -> None:
    """Write ``u``'s commands in place: ``commands`` the throttles (%) then the tilt commands
    (rad) as one sequence (what ``pack_input`` writes first), and the armed flag."""
    n = p.n_rotors + p.n_tilts
    u[:n] = commands
    u[n] = 1.0 if armed else 0.0


def set_wind(p: PlantParams, u: np.ndarray, wind_ned) -> None:
    """Write ``u``'s wind (world NED, m/s: the air's velocity over the ground) in place."""
    n = p.n_rotors + p.n_tilts
    u[n + 7:n + 10] = wind_ned


def set_external(p: PlantParams, u: np.ndarray, force_ned, torque_frd) -> None:
    """Write ``u``'s external force (world NED, N) and torque (body FRD, N*m) in place."""
    n = p.n_rotors + p.n_tilts
    u[n + 1:n + 4] = force_ned
    u[n + 4:n + 7] = torque_frd


class StateView:
    """Typed, read-only-by-convention view over one physics state array."""

    def __init__(self, p: PlantParams, x: np.ndarray):
        self.p = p
        self.x = x

    @property
    def position(self) -> np.ndarray:
        """World NED position (m)."""
        return self.x[0:3]

    @property
    def velocity(self) -> np.ndarray:
        """World NED velocity (m/s)."""
        return self.x[3:6]

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude (w, x, y, z), body FRD -> world NED."""
        return self.x[6:10]

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix body FRD -> world NED."""
        return quat_to_rot(self.x[6:10])

    @property
    def angular_velocity(self) -> np.ndarray:
        """Body FRD angular velocity (rad/s)."""
        return self.x[10:13]

    @property
    def rotor_speed(self) -> np.ndarray:
        """Rotor speeds Omega_i (rad/s)."""
        return self.x[BASE:BASE + self.p.n_rotors]

    @property
    def tilt(self) -> np.ndarray:
        """Tilt angles alpha_j (rad): servo outputs clamped to the mechanical limits."""
        out = np.empty(self.p.n_tilts)
        base = self.p.servo_offset
        for j, s in enumerate(self.p.servos):
            off, n, lo, hi = self.p.servo_meta[j, :SV_HOLD]
            y = float(s.c @ self.x[base + int(off):base + int(off) + s.order])
            out[j] = min(max(y, lo), hi)
        return out


def tilts(p: PlantParams, xs: np.ndarray) -> np.ndarray:
    """The tilt angles (rad) of many states ``xs`` (M, n_state) at once, (M, n_tilts):
    :attr:`StateView.tilt` row by row."""
    xs = np.asarray(xs, dtype=float).reshape(-1, p.n_state)
    out = np.empty((len(xs), p.n_tilts))
    base = p.servo_offset
    for j, s in enumerate(p.servos):
        off, n, lo, hi = p.servo_meta[j, :SV_HOLD]
        y = xs[:, base + int(off):base + int(off) + s.order] @ s.c
        out[:, j] = np.minimum(np.maximum(y, lo), hi)
    return out


def initial_state(p: PlantParams, position=(0.0, 0.0, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0),
                  velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0),
                  rotor_speed=None, tilt=None) -> np.ndarray:
    """A state array; servos at rest at ``tilt`` (default 0), rotors at ``rotor_speed`` (default 0).

    Raises BadInput for a position below the ground (z > 0 in NED) or a non-unit quaternion.
    """
    x = np.zeros(p.n_state)
    pos = np.asarray(position, float)
    if pos[2] > 0.0:
        raise BadInput(f"initial position z = {pos[2]:g} m is below the ground (NED: z <= 0)")
    q = np.asarray(quaternion, float)
    if abs(np.linalg.norm(q) - 1.0) > 1e-9:
        raise BadInput(f"initial quaternion must have unit norm, got norm {np.linalg.norm(q):.12g}")
    x[0:3] = pos
    x[3:6] = velocity
    x[6:10] = q
    x[10:13] = angular_velocity
    if rotor_speed is not None:
        x[BASE:BASE + p.n_rotors] = rotor_speed
    tilts = np.zeros(p.n_tilts) if tilt is None else np.asarray(tilt, float)
    base = p.servo_offset
    for j, s in enumerate(p.servos):
        off = int(p.servo_meta[j, SV_OFF])
        x[base + off:base + off + s.order] = s.steady_state(float(tilts[j]))
    return x
