"""Control allocation: effectiveness from geometry, hover trim, saturation-aware mixing.

The flight stack's mixer. Everything is computed from the (belief) airframe's geometry; no
matrix is typed in. Tilting rotors use the vertical/lateral force decomposition of thesis
(1.61): a rotor of thrust f at tilt alpha produces ``f cos(alpha)`` along its nominal thrust
axis t0 and ``f sin(alpha)`` along ``e = tilt_axis x t0``, both constant directions, so the map
from the *virtual inputs* (those components) to the body wrench is a constant matrix E and its
pseudo-inverse is computed once (thesis §1.6, last paragraph). Thrust and tilt come back with
``hypot``/``atan2`` (1.67)-(1.69).

Wrench rows: ``Fx Fy Fz L M N`` in body FRD (N, N*m), about the centre of mass.
Virtual inputs: the vertical component of every rotor in rotor order, then the lateral
component of every tilting rotor in rotor order (the f_u of (1.64)).

Pure maths: no I/O, no clocks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from params import Airframe

WRENCH_AXES = ("Fx", "Fy", "Fz", "L", "M", "N")
_RCOND = 1e-10   # relative singular-value cut-off for the effectiveness' rank and pinv


class AllocationError(ValueError):
    """The airframe or the request cannot be allocated (the message says why)."""


@dataclass(frozen=True, eq=False)
class Effectiveness:
    """Constant control-effectiveness matrix of an airframe, thesis (1.61)/(1.64).

    ``matrix`` is 6xK: wrench = matrix @ virtual, rows Fx Fy Fz L M N (body FRD, SI).
    ``vertical_index[i]`` / ``lateral_index[i]`` are the columns of rotor i (-1: no lateral).
    """

    matrix: np.ndarray
    inputs: tuple[str, ...]
    vertical_index: np.ndarray
    lateral_index: np.ndarray


def force_column(position: np.ndarray, direction: np.ndarray, spin: int, sigma: float) -> np.ndarray:
    """Wrench of a unit thrust along ``direction`` from a rotor at ``position``.

    Force ``d``; moment ``p x d`` (the thrust moment of (1.47)) plus the drag reaction
    ``s * sigma * d`` (thesis (1.51) with sigma = Kq/Kt of (1.62): the body feels
    ``-Kq Omega^2`` about the spin vector ``-s * t``).
    """
    return np.concatenate([direction, np.cross(position, direction) + spin * sigma * direction])


def effectiveness(airframe: Airframe) -> Effectiveness:
    """Effectiveness matrix from geometry: thesis W of (1.61) (and (1.53)-(1.58)), paper F, tau (11)."""
    cols: list[np.ndarray] = []
    names: list[str] = []
    vertical = np.empty(airframe.n_rotors, dtype=int)
    lateral = np.full(airframe.n_rotors, -1, dtype=int)
    for i, r in enumerate(airframe.rotors):
        vertical[i] = len(cols)
        cols.append(force_column(r.position_m, r.thrust_axis, r.spin, r.torque_ratio_m))
        names.append(f"{r.name}.vertical")
    for i, r in enumerate(airframe.rotors):
        if r.tilt is not None:
            lateral[i] = len(cols)
            cols.append(force_column(r.position_m, r.lateral_axis, r.spin, r.torque_ratio_m))
            names.append(f"{r.name}.lateral")
    matrix = np.array(cols).T
    matrix.flags.writeable = False
    return Effectiveness(matrix=matrix, inputs=tuple(names), vertical_index=vertical,
                         lateral_index=lateral)


@dataclass(frozen=True, eq=False)
class HoverTrim:
    """Level hover with zero velocity: the actuator values and the virtual inputs that hold it."""

    rotor_speed_rad_s: np.ndarray
    throttle_pct: np.ndarray
    tilt_rad: np.ndarray
    virtual: np.ndarray
    wrench: np.ndarray


class Allocation(NamedTuple):
    """Actuator setpoints for a wrench request and the wrench they actually produce.

    ``wrench`` differs from ``requested`` when a rotor speed or a tilt hit its limit (or the
    request has a component the airframe cannot produce, e.g. the tandem's lateral force);
    controllers see saturation through it and through the per-actuator flags. Clamping is per
    actuator, with no redistribution between axes: a clamped tilt or speed can produce moments
    that were not requested, and ``wrench`` shows them.

    ``tilt_rad`` is the tilt angle wanted; ``servo_command_rad`` the reference to send to the
    servo for it, ``tilt_rad / dc_gain`` of the (belief) servo model (1.3) (DC gain 1.0043 for
    the thesis' HS-485HB), as a calibrated servo output would.

    A named tuple: one is built per control tick, and a frozen dataclass of eight fields costs
    four times as much. Never compare two: the fields are arrays.
    """

    rotor_speed_rad_s: np.ndarray
    throttle_pct: np.ndarray
    tilt_rad: np.ndarray
    servo_command_rad: np.ndarray
    wrench: np.ndarray
    requested: np.ndarray
    rotor_saturated: np.ndarray
    tilt_saturated: np.ndarray

    @property
    def saturated(self) -> bool:
        return bool(self.rotor_saturated.any() or self.tilt_saturated.any())


class Allocator:
    """Saturation-aware allocation for one airframe; the pseudo-inverse is computed once.

    ``allocate`` solves ``virtual = v0 + pinv(E) (w - E v0)`` around the hover trim v0 (the
    minimum-norm *change* from trim; for an airframe without pinned hover speeds v0 = pinv(E) w0
    and this is the plain pinv of (1.65)), then per rotor: the tilt ``atan2`` (1.69) clamped to
    the servo limits, the thrust as the projection of the requested force on the clamped
    direction (never negative), the speed sqrt(f/Kt) (1.67)-(1.68) clamped to the motor's armed
    range, and the achieved wrench from those clamped values.
    """

    def __init__(self, airframe: Airframe):
        self.airframe = airframe
        self.eff = effectiveness(airframe)
        e = self.eff.matrix
        self.matrix = np.ascontiguousarray(e)          # read-only, shared with ``eff``
        sv = np.linalg.svd(e, compute_uv=False)
        self.rank = int(np.sum(sv > _RCOND * sv[0]))     # one tolerance for rank and pinv
        self.condition = float(sv[0] / sv[self.rank - 1])
        self.pinv = np.ascontiguousarray(np.linalg.pinv(e, rcond=_RCOND))   # once per airframe
        self.pinv.flags.writeable = False
        rotors = airframe.rotors
        self._kt = np.array([r.thrust_coef_n_s2 for r in rotors])
        self._speed_lo = np.array([r.motor.speed_min_rad_s for r in rotors])
        self._speed_hi = np.array([r.motor.speed_max_rad_s for r in rotors])
        self._slope = np.array([r.motor.map_slope_rad_s_per_pct for r in rotors])
        self._offset = np.array([r.motor.map_offset_rad_s for r in rotors])
        self._tilting = np.array(airframe.tilting_rotors, dtype=int)
        self._tilt_lo = np.array([rotors[i].tilt.min_rad for i in self._tilting])
        self._tilt_hi = np.array([rotors[i].tilt.max_rad for i in self._tilting])
        self._vi = np.ascontiguousarray(self.eff.vertical_index)
        self._li = np.ascontiguousarray(self.eff.lateral_index[self._tilting])
        self._tilt_idx = np.ascontiguousarray(np.vstack([self._tilting, self._li]).astype(np.int64))
        self._rotor_f = np.ascontiguousarray(np.vstack([self._kt, self._speed_lo, self._speed_hi,
                                                        self._slope, self._offset]))
        self._servo_dc = np.array([rotors[i].tilt.servo.dc_gain for i in self._tilting])
        self.trim = self._hover_trim()
        self._v0 = self.trim.virtual
        self._w0 = self.trim.wrench
        self._tilt_f = np.ascontiguousarray(
            np.vstack([self._tilt_lo, self._tilt_hi, self.trim.tilt_rad]).reshape(3, -1))

    # -- trim ----------------------------------------------------------------------------
    def _hover_trim(self) -> HoverTrim:
        """Level hover: wrench (0, 0, -m g, 0, 0, 0); rotors with ``hover_speed_rad_s`` pinned.

        A pinned rotor hovers at that speed and at zero tilt. The free virtual inputs are the
        least-squares (minimum-norm) solution. Errors (:class:`AllocationError`): a wrench
        residual above 1e-9 of the weight, a rotor that would have to push downwards, a speed
        outside the motor's range or a tilt outside the servo's limits, i.e. an airframe that
        cannot hover level. For the tandem, pinning w_eq2 = w_eq4 = 110^2 gives w_eq1 = w_eq3
        from the thrust balance.
        """
        af = self.airframe
        e = self.matrix
        w0 = np.array([0.0, 0.0, -af.weight_n, 0.0, 0.0, 0.0])
        v = np.zeros(e.shape[1])
        pinned = [i for i, r in enumerate(af.rotors) if r.hover_speed_rad_s is not None]
        fixed_cols = list(self._vi[pinned])
        for i in pinned:
            v[self._vi[i]] = self._kt[i] * af.rotors[i].hover_speed_rad_s ** 2
            if af.rotors[i].tilt is not None:
                fixed_cols.append(self.eff.lateral_index[i])      # pinned rotors hover untilted
        free = np.setdiff1d(np.arange(e.shape[1]), fixed_cols)
        rhs = w0 - e @ v
        v[free] = np.linalg.lstsq(e[:, free], rhs, rcond=None)[0]
        v[np.abs(v) < 1e-12 * af.weight_n] = 0.0          # round-off of the solve, not a force
        residual = float(np.linalg.norm(e @ v - w0))
        if residual > 1e-9 * af.weight_n:
            raise AllocationError(f"airframe {af.name!r} cannot hover level: wrench residual "
                                  f"{residual:.3g} N with the pinned hover speeds")
        speed, tilt, f = self._virtual_to_actuators(v)
        names = [r.name for r in af.rotors]
        vert = v[self._vi]
        fixed = np.setdiff1d(np.arange(af.n_rotors), self._tilting)
        down = [names[i] for i in fixed if vert[i] < -1e-12 * af.weight_n]
        if down:
            raise AllocationError(f"airframe {af.name!r} cannot hover level: rotor(s) {', '.join(down)} "
                                  f"would have to push downwards")
        if np.any(speed < self._speed_lo - 1e-9) or np.any(speed > self._speed_hi + 1e-9):
            raise AllocationError(f"airframe {af.name!r}: hover rotor speeds {np.round(speed, 2)} rad/s "
                                  f"are outside the motors' range")
        if np.any(tilt < self._tilt_lo - 1e-12) or np.any(tilt > self._tilt_hi + 1e-12):
            raise AllocationError(f"airframe {af.name!r}: hover tilts {np.round(np.degrees(tilt), 3)} deg "
                                  f"are outside the servo limits")
        residual = float(np.linalg.norm(self.wrench_from_actuators(speed, tilt) - w0))
        if residual > 1e-9 * af.weight_n:
            raise AllocationError(f"airframe {af.name!r} cannot hover level: the actuators miss the "
                                  f"hover wrench by {residual:.3g}")
        for arr in (speed, tilt, v, w0):
            arr.flags.writeable = False
        thr = (speed - self._offset) / self._slope
        thr.flags.writeable = False
        return HoverTrim(rotor_speed_rad_s=speed, throttle_pct=thr, tilt_rad=tilt, virtual=v, wrench=w0)

    def _virtual_to_actuators(self, v: np.ndarray):
        """Unclamped (1.67)-(1.69): speeds, tilts and thrusts from virtual inputs."""
        vert = v[self._vi]
        lat = np.zeros_like(vert)
        lat[self._tilting] = v[self._li]
        f = np.hypot(vert, lat)
        tilt = np.arctan2(lat[self._tilting], vert[self._tilting])
        return np.sqrt(f / self._kt), tilt, f

    # -- allocation ----------------------------------------------------------------------
    def allocate(self, wrench: np.ndarray) -> Allocation:
        """Mixer (1.65)-(1.69) with saturation; ``wrench`` = (Fx, Fy, Fz, L, M, N) body FRD."""
        w = wrench if type(wrench) is np.ndarray and wrench.dtype == np.float64 else np.asarray(wrench, dtype=float)
        if w.shape != (6,):
            raise AllocationError(f"wrench request must be 6 finite numbers (Fx Fy Fz L M N), got {w!r}")
        ok, speed, thr, tilt, ach, rsat, tsat = _allocate(
            w, self._v0, self._w0, self.pinv, self.matrix, self._vi, self._tilt_idx, self._rotor_f,
            self._tilt_f)
        if not ok:
            raise AllocationError(f"wrench request must be 6 finite numbers (Fx Fy Fz L M N), got {w!r}")
        return Allocation(speed, thr, tilt, tilt / self._servo_dc, ach, w.copy(), rsat, tsat)

    def from_actuators(self, rotor_speed_rad_s: np.ndarray, tilt_rad: np.ndarray) -> Allocation:
        """An actuator-level command (e.g. of fl-dynext) through the same limits and outputs.

        Speeds are clamped to the motors' armed range and tilts to the servo limits; the
        returned ``requested`` is the wrench of the command as given, ``wrench`` that of the
        clamped values.
        """
        om = np.asarray(rotor_speed_rad_s, dtype=float)
        al = np.asarray(tilt_rad, dtype=float)
        if om.shape != self._kt.shape or al.shape != self._tilt_lo.shape or not (
                np.all(np.isfinite(om)) and np.all(np.isfinite(al))):
            raise AllocationError(f"actuator command must be {len(self._kt)} finite speeds and "
                                  f"{len(self._tilt_lo)} finite tilts")
        speed = np.clip(om, self._speed_lo, self._speed_hi)
        tilt = np.clip(al, self._tilt_lo, self._tilt_hi)
        return Allocation(rotor_speed_rad_s=speed, throttle_pct=(speed - self._offset) / self._slope,
                          tilt_rad=tilt, servo_command_rad=tilt / self._servo_dc,
                          wrench=self.wrench_from_actuators(speed, tilt),
                          requested=self.wrench_from_actuators(om, al),
                          rotor_saturated=speed != om, tilt_saturated=tilt != al)

    def _u(self, rotor_speed_rad_s, tilt_rad) -> np.ndarray:
        om = np.asarray(rotor_speed_rad_s, dtype=float)
        return np.concatenate([om * om, np.asarray(tilt_rad, dtype=float)])

    def wrench_from_actuators(self, rotor_speed_rad_s: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray:
        """Forward model: the body wrench of given rotor speeds and tilts, (1.53)-(1.58)."""
        return wrench_and_jacobian(self._u(rotor_speed_rad_s, tilt_rad), self.matrix, self._vi,
                                   self._tilt_idx[0], self._li, self._kt)[0]

    # -- linearization about trim ----------------------------------------------------------
    def input_jacobian(self, rotor_speed_rad_s: np.ndarray | None = None,
                       tilt_rad: np.ndarray | None = None) -> np.ndarray:
        """d(wrench)/d(Omega_1^2..Omega_R^2, alpha_tilt...) at an operating point (trim by default).

        6 x (R + T); with rows (L, M, N, Fz) at the tandem's hover it is the paper's B1 of
        (17)/(21) written in FRD (pitch, yaw and z rows change sign from the paper's z-up).
        """
        om = self.trim.rotor_speed_rad_s if rotor_speed_rad_s is None else rotor_speed_rad_s
        al = self.trim.tilt_rad if tilt_rad is None else tilt_rad
        return wrench_and_jacobian(self._u(om, al), self.matrix, self._vi, self._tilt_idx[0],
                                   self._li, self._kt)[1]


@nb.njit(cache=True, nogil=True)
def _allocate(w, v0, w0, pinv, e, vi, tilt_idx, rotor_f, tilt_f):
    """Compiled core of :meth:`Allocator.allocate`; returns ok=False for a non-finite request.

    ``tilt_idx`` rows: tilting rotor index, its lateral column. ``rotor_f`` rows: Kt, speed
    min, speed max, map slope, map offset. ``tilt_f`` rows: tilt min, tilt max, trim tilt.

    A tilting rotor whose requested force has no positive component along any reachable
    direction (e.g. a downward request, whose atan2 is near +-180 deg and would flip sign with
    round-off) keeps its trim tilt and idles: it never slams between its limits.
    """
    for m in range(6):
        if not np.isfinite(w[m]):
            return False, v0[:0], v0[:0], v0[:0], v0[:0], vi[:0] > 0, vi[:0] > 0
    tilting = tilt_idx[0]
    li = tilt_idx[1]
    kt = rotor_f[0]
    slo = rotor_f[1]
    shi = rotor_f[2]
    slope = rotor_f[3]
    offset = rotor_f[4]
    tlo = tilt_f[0]
    thi = tilt_f[1]
    ttrim = tilt_f[2]
    n_k = v0.shape[0]
    n_r = vi.shape[0]
    n_t = tilting.shape[0]
    v = np.empty(n_k)
    for k in range(n_k):
        acc = v0[k]
        for m in range(6):
            acc += pinv[k, m] * (w[m] - w0[m])
        v[k] = acc
    f = np.empty(n_r)
    for i in range(n_r):
        f[i] = v[vi[i]]
    tilt = np.empty(n_t)
    tsat = np.zeros(n_t, dtype=np.bool_)
    cs = np.empty(n_t)
    sn = np.empty(n_t)
    for j in range(n_t):
        i = tilting[j]
        vert = v[vi[i]]
        lat = v[li[j]]
        req = np.arctan2(lat, vert)
        a = min(max(req, tlo[j]), thi[j])
        proj = vert * np.cos(a) + lat * np.sin(a)     # projection on the clamped direction
        if proj <= 0.0:
            a = ttrim[j]
            proj = 0.0
        tsat[j] = a != req
        tilt[j] = a
        cs[j] = np.cos(a)
        sn[j] = np.sin(a)
        f[i] = proj
    speed = np.empty(n_r)
    thr = np.empty(n_r)
    rsat = np.zeros(n_r, dtype=np.bool_)
    va = np.zeros(n_k)
    for i in range(n_r):
        req = np.sqrt(max(f[i], 0.0) / kt[i])
        om = min(max(req, slo[i]), shi[i])
        rsat[i] = om != req
        speed[i] = om
        thr[i] = (om - offset[i]) / slope[i]
        f[i] = kt[i] * om * om
        va[vi[i]] = f[i]
    for j in range(n_t):
        i = tilting[j]
        va[vi[i]] = f[i] * cs[j]
        va[li[j]] = f[i] * sn[j]
    ach = np.zeros(6)
    for m in range(6):
        acc = 0.0
        for k in range(n_k):
            acc += e[m, k] * va[k]
        ach[m] = acc
    return True, speed, thr, tilt, ach, rsat, tsat


@nb.njit(cache=True)
def wrench_and_jacobian(u, e, vi, tilt_rotor, li, kt):
    """Body wrench of u = (Omega_1^2..Omega_R^2, alpha_1..alpha_T), (1.53)-(1.58) in general
    form (the vertical/lateral decomposition of (1.61)), and d wrench / d u (at the tandem's
    hover, rows L M N Fz, the paper's B1 of (17))."""
    n_r = vi.shape[0]
    n_t = tilt_rotor.shape[0]
    wrench = np.zeros(6)
    jac = np.zeros((6, n_r + n_t))
    for i in range(n_r):
        f = kt[i] * u[i]
        for k in range(6):
            wrench[k] += e[k, vi[i]] * f
            jac[k, i] = kt[i] * e[k, vi[i]]
    for j in range(n_t):
        i = tilt_rotor[j]
        f = kt[i] * u[i]
        ca = np.cos(u[n_r + j])
        sa = np.sin(u[n_r + j])
        for k in range(6):
            ev = e[k, vi[i]]
            el = e[k, li[j]]
            wrench[k] += f * (ev * ca + el * sa) - ev * f        # replace the untilted column
            jac[k, i] = kt[i] * (ev * ca + el * sa)
            jac[k, n_r + j] = f * (-ev * sa + el * ca)
    return wrench, jac


def input_decoupling_matrix(b1: np.ndarray) -> np.ndarray:
    """Rotor mixing matrix T_u = B1^T (B1 B1^T)^-1 of the paper (§4.4), so that B1 T_u = I.

    ``b1`` must have full row rank (an error names the rank otherwise). For full row rank the
    Moore-Penrose pseudo-inverse *is* B1^T (B1 B1^T)^-1 (thesis (1.19)); it is computed by SVD
    because forming B1 B1^T squares the condition number (about 1.5e8 for the tandem's B1).
    """
    b1 = np.asarray(b1, dtype=float)
    rank = np.linalg.matrix_rank(b1)
    if rank < b1.shape[0]:
        raise AllocationError(f"B1 ({b1.shape[0]}x{b1.shape[1]}) has rank {rank}: no right inverse")
    return np.linalg.pinv(b1)


def hover_wrench_at_attitude(airframe: Airframe, rotation_body_to_ned: np.ndarray) -> np.ndarray:
    """Body wrench holding a hover at attitude R: F = -m g R^T e3, zero moment, from (1.43)."""
    f = -airframe.weight_n * np.asarray(rotation_body_to_ned)[2, :]
    return np.concatenate([f, np.zeros(3)])
