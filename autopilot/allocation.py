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

Strategies (:class:`AllocationConfig`, the ``CA_*`` parameters; the thesis' future work, its
Conclusions and §1.5):

- the pseudo-inverse of (1.65)-(1.66), ``v = W^+ w``: the minimum-norm virtual inputs
  (``CA_METHOD`` 0, weights 1);
- the weighted pseudo-inverse ``W^+_Q = Q^(-1/2) (W Q^(-1/2))^+``, the v of least ``v^T Q v``
  that gives w (for a full-row-rank W, ``Q^-1 W^T (W Q^-1 W^T)^-1``): ``CA_W_LAT`` weighs the
  lateral inputs (tilt) against the vertical ones (rotor speed), ``CA_W_ENERGY`` weighs each
  rotor by its shaft power per newton at hover (``P/f = sigma Omega``, from P = Kq Omega^3 and
  f = Kt Omega^2);
- sequential desaturation with axis priorities (``CA_METHOD`` 1, after PX4's
  ``ControlAllocationSequentialDesaturation``): when the request saturates an actuator, the
  lateral force is cut back toward the trim's first, then the thrust, and the moments last, each
  by the least that makes the request feasible (bisection), so that the moments are met exactly
  while thrust alone saturates;
- a secondary objective in the two redundant degrees (``CA_NULL``), ``v = W^+_Q w + N z`` with
  ``N = I - W^+_Q W`` (so W N = 0: the wrench does not change), z from a few descent steps on
  H(v): minimum total rotor power ``sum Kq_i (f_i/Kt_i)^(3/2)`` (1), or the tilts farthest from
  their limits ``sum ((alpha_j - mid_j) / half_j)^2`` (2), in the spirit of the null-space
  energy term (2.24)-(2.29) of the dynamic-extension law.

Pure maths: no I/O, no clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numba as nb
import numpy as np

from autopilot.rotation import JIT
from params import Airframe
from params.errors import BadInput

WRENCH_AXES = ("Fx", "Fy", "Fz", "L", "M", "N")
_RCOND = 1e-10   # relative singular-value cut-off for the effectiveness' rank and pinv


class AllocationError(BadInput):
    """The airframe or the request cannot be allocated (the message says why)."""


#: CA_METHOD's values
METHODS = {0: "pseudo-inverse", 1: "sequential desaturation"}
#: CA_NULL's values
NULL_OBJECTIVES = {0: "none", 1: "minimum rotor power", 2: "tilts away from their limits"}
#: descent steps of the null-space objective per allocation (each with its own line search)
NULL_STEPS = 8
#: bisection steps of the sequential desaturation per axis group (resolution 2^-14)
DESAT_STEPS = 14


@dataclass(frozen=True)
class AllocationConfig:
    """How the allocation solves (the ``CA_*`` parameters; see the module docstring)."""

    method: int = 0                 #: CA_METHOD: 0 pseudo-inverse, 1 sequential desaturation
    lateral_weight: float = 1.0     #: CA_W_LAT: weight of the lateral (tilt) inputs, vertical ones 1
    energy_weight: int = 0          #: CA_W_ENERGY: 1 weighs each rotor by its power per newton
    null_objective: int = 0         #: CA_NULL: 0 none, 1 minimum rotor power, 2 tilts from limits
    fault_aware: int = 1            #: CA_FAULT_AWARE: 1 re-solves over the actuators that work

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise AllocationError(f"CA_METHOD must be one of {', '.join(f'{k} ({v})' for k, v in METHODS.items())}, "
                                  f"got {self.method!r}")
        if self.null_objective not in NULL_OBJECTIVES:
            known = ", ".join(f"{k} ({v})" for k, v in NULL_OBJECTIVES.items())
            raise AllocationError(f"CA_NULL must be one of {known}, got {self.null_objective!r}")
        if not (math.isfinite(self.lateral_weight) and 1e-3 <= self.lateral_weight <= 1e3):
            raise AllocationError(f"CA_W_LAT must be in [0.001, 1000], got {self.lateral_weight!r}")
        if self.energy_weight not in (0, 1) or self.fault_aware not in (0, 1):
            raise AllocationError("CA_W_ENERGY and CA_FAULT_AWARE are 0 or 1")


def weighted_pinv(e: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``W^+_Q = Q^(-1/2) (W Q^(-1/2))^+`` for Q = diag(weights) > 0: the solution of least
    ``v^T Q v`` among those of least ``|W v - w|`` (the plain pinv, thesis (1.19), for Q = I)."""
    q = np.asarray(weights, dtype=float)
    if q.shape != (e.shape[1],) or not np.all(np.isfinite(q)) or np.any(q <= 0.0):
        raise AllocationError(f"allocation weights must be {e.shape[1]} positive numbers, got {q!r}")
    s = 1.0 / np.sqrt(q)
    return s[:, None] * np.linalg.pinv(e * s[None, :], rcond=_RCOND)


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
        # on arrays of a few flags, Python's any of a list is a quarter of numpy's reduction
        return any(self.rotor_saturated.tolist()) or any(self.tilt_saturated.tolist())


class AllocationStrategy(Protocol):
    """What the flight core needs of an allocation: :class:`Allocator`, or
    ``autopilot.faults.FaultedAllocator`` over the actuators that work."""

    rank: int                   #: rank of the effectiveness (6: fully actuated)
    trim: "HoverTrim"           #: the hover trim
    #: True when the actuators left fly the body level only (``autopilot.faults.level_setpoint``)
    level_only: bool

    def allocate(self, wrench: np.ndarray) -> "Allocation": ...

    def from_actuators(self, rotor_speed_rad_s: np.ndarray, tilt_rad: np.ndarray) -> "Allocation": ...

    def wrench_from_actuators(self, rotor_speed_rad_s: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray: ...


class Allocator:
    """Saturation-aware allocation for one airframe; the pseudo-inverse is computed once.

    ``allocate`` solves ``virtual = v0 + pinv(E) (w - E v0)`` around the hover trim v0 (the
    minimum-norm *change* from trim; for an airframe without pinned hover speeds v0 = pinv(E) w0
    and this is the plain pinv of (1.65)), then per rotor: the tilt ``atan2`` (1.69) clamped to
    the servo limits, the thrust as the projection of the requested force on the clamped
    direction (never negative), the speed sqrt(f/Kt) (1.67)-(1.68) clamped to the motor's armed
    range, and the achieved wrench from those clamped values.
    """

    level_only = False           #: every actuator works: any attitude the wrench allows

    def __init__(self, airframe: Airframe, config: AllocationConfig | None = None, weights=None,
                 strict: bool = True):
        self.airframe = airframe
        #: why the airframe cannot hover level (``strict=False`` only), or None
        self.hover_problem: str | None = None
        #: by default the airframe file's ``[allocation]`` choice (``params.airframe``)
        self.config = AllocationConfig(**airframe.allocation) if config is None else config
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
        self._n_r, self._n_t = len(rotors), len(self._tilting)
        self._tilt_lo = np.array([rotors[i].tilt.min_rad for i in self._tilting])
        self._tilt_hi = np.array([rotors[i].tilt.max_rad for i in self._tilting])
        self._vi = np.ascontiguousarray(self.eff.vertical_index)
        self._li = np.ascontiguousarray(self.eff.lateral_index[self._tilting])
        self._tilt_idx = np.ascontiguousarray(np.vstack([self._tilting, self._li]).astype(np.int64))
        self._rotor_f = np.ascontiguousarray(np.vstack([self._kt, self._speed_lo, self._speed_hi,
                                                        self._slope, self._offset]))
        self._servo_dc = np.array([rotors[i].tilt.servo.dc_gain for i in self._tilting])
        self.trim = self._hover_trim(check=strict)
        self._v0 = self.trim.virtual
        self._w0 = self.trim.wrench
        self._tilt_f = np.ascontiguousarray(
            np.vstack([self._tilt_lo, self._tilt_hi, self.trim.tilt_rad, self._servo_dc]).reshape(4, -1))
        self.weights = self._virtual_weights(weights)
        #: the solve of every allocation: ``pinv`` (1.66), or ``W^+_Q`` with :attr:`weights`
        self.solver = self.pinv if np.all(self.weights == 1.0) else weighted_pinv(e, self.weights)
        self.solver.flags.writeable = False
        k = e.shape[1]
        self._null_kind = int(self.config.null_objective)
        #: the null-space projector N = I - W^+_Q W (W N = 0), used with CA_NULL
        self.null_projector = np.ascontiguousarray(np.eye(k) - self.solver @ e)
        self._null_p = self.null_projector if self._null_kind else np.zeros((1, 1))
        self._null_c = np.array([r.drag_coef_n_m_s2 / r.thrust_coef_n_s2 ** 1.5 for r in rotors])
        self._packed: tuple[np.ndarray, np.ndarray] | None = None      #: :meth:`_pack`, at the first solve

    def _virtual_weights(self, weights) -> np.ndarray:
        """The weights of the virtual inputs: given, or from the config (CA_W_LAT on the lateral
        inputs; CA_W_ENERGY: each rotor's inputs times its hover power per newton, sigma Omega,
        normalised to a mean of 1 over the rotors)."""
        k = self.matrix.shape[1]
        if weights is not None:
            q = np.array(weights, dtype=float)
            if q.shape != (k,) or not np.all(np.isfinite(q)) or np.any(q <= 0.0):
                raise AllocationError(f"allocation weights must be {k} positive numbers (one per virtual "
                                      f"input: {', '.join(self.eff.inputs)}), got {weights!r}")
            return q
        q = np.ones(k)
        c = self.config
        if c.energy_weight:
            per = np.array([r.torque_ratio_m for r in self.airframe.rotors]) * self.trim.rotor_speed_rad_s
            per = per / per.mean()
            q[self._vi] = per
            q[self._li] = per[self._tilting]
        if c.lateral_weight != 1.0:
            q[self._li] = q[self._li] * c.lateral_weight
        return q

    # -- trim ----------------------------------------------------------------------------
    def _hover_trim(self, check: bool = True) -> HoverTrim:
        """Level hover: wrench (0, 0, -m g, 0, 0, 0); rotors with ``hover_speed_rad_s`` pinned.

        A pinned rotor hovers at that speed and at zero tilt. The free virtual inputs are the
        least-squares (minimum-norm) solution. Errors (:class:`AllocationError`): a wrench
        residual above 1e-9 of the weight, a rotor that would have to push downwards, a speed
        outside the motor's range or a tilt outside the servo's limits, i.e. an airframe that
        cannot hover level. For the tandem, pinning w_eq2 = w_eq4 = 110^2 gives w_eq1 = w_eq3
        from the thrust balance. ``check=False`` (``strict=False``: an airframe with an actuator
        out, which may not hover level) records the first problem in :attr:`hover_problem`
        instead and returns the least-squares trim with its speeds and tilts clamped to their
        ranges.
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
        problems = []
        if residual > 1e-9 * af.weight_n:
            problems.append(f"airframe {af.name!r} cannot hover level: wrench residual "
                            f"{residual:.3g} N with the pinned hover speeds")
        speed, tilt, f = self._virtual_to_actuators(v)
        names = [r.name for r in af.rotors]
        vert = v[self._vi]
        fixed = np.setdiff1d(np.arange(af.n_rotors), self._tilting)
        down = [names[i] for i in fixed if vert[i] < -1e-12 * af.weight_n]
        if down:
            problems.append(f"airframe {af.name!r} cannot hover level: rotor(s) {', '.join(down)} "
                            f"would have to push downwards")
        if np.any(speed < self._speed_lo - 1e-9) or np.any(speed > self._speed_hi + 1e-9):
            problems.append(f"airframe {af.name!r}: hover rotor speeds {np.round(speed, 2)} rad/s "
                            f"are outside the motors' range")
        if np.any(tilt < self._tilt_lo - 1e-12) or np.any(tilt > self._tilt_hi + 1e-12):
            problems.append(f"airframe {af.name!r}: hover tilts {np.round(np.degrees(tilt), 3)} deg "
                            f"are outside the servo limits")
        if not problems:
            # the kernel's Python function: a one-off check, and the first call of a numba kernel
            # in a process is a large part of its start-up (BENCHMARKS.md); the launcher's
            # argument check builds an Allocator and needs no kernel
            achieved = wrench_and_jacobian.py_func(self._u(speed, tilt), self.matrix, self._vi, self._tilt_idx[0],
                                                   self._li, self._kt)[0]
            residual = float(np.linalg.norm(achieved - w0))
            if residual > 1e-9 * af.weight_n:
                problems.append(f"airframe {af.name!r} cannot hover level: the actuators miss the "
                                f"hover wrench by {residual:.3g}")
        if problems:
            if check:
                raise AllocationError(problems[0])
            self.hover_problem = problems[0]
            speed = np.clip(speed, self._speed_lo, self._speed_hi)
            tilt = np.clip(tilt, self._tilt_lo, self._tilt_hi)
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
        """Mixer (1.65)-(1.69) with saturation; ``wrench`` = (Fx, Fy, Fz, L, M, N) body FRD,
        solved as :attr:`config` says (see the module docstring)."""
        w = wrench if type(wrench) is np.ndarray and wrench.dtype == np.float64 else np.asarray(wrench, dtype=float)
        if w.shape != (6,):
            raise AllocationError(f"wrench request must be 6 finite numbers (Fx Fy Fz L M N), got {w!r}")
        r = self._solve(w)
        if r[0] == 0:
            raise AllocationError(f"wrench request must be 6 finite numbers (Fx Fy Fz L M N), got {w!r}")
        if self.config.method == 1 and r[0] == 2:
            r = self._desaturate(w, r)
            r[1][-6:] = w                 # the request as asked, not as desaturated
        _, out, flags = r
        n_r, n_t = self._n_r, self._n_t
        return Allocation(out[:n_r], out[n_r:2 * n_r], out[2 * n_r:2 * n_r + n_t],
                          out[2 * n_r + n_t:2 * n_r + 2 * n_t], out[2 * n_r + 2 * n_t:2 * n_r + 2 * n_t + 6],
                          out[2 * n_r + 2 * n_t + 6:], flags[:n_r], flags[n_r:])

    def _solve(self, w: np.ndarray):
        """(0 for a non-finite request, 1 allocated, 2 allocated with an actuator saturated; the
        outputs, the saturation flags) of the compiled :func:`_allocate`, into new buffers."""
        out = np.empty(2 * self._n_r + 2 * self._n_t + 12)
        flags = np.empty(self._n_r + self._n_t, dtype=np.bool_)
        if self._packed is None:
            self._packed = self._pack()
        fb, ib = self._packed
        return _allocate(w, fb, ib, self._null_kind, out, flags), out, flags

    def _pack(self) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's constant arrays in one float and one integer array (:func:`_allocate`
        unpacks them: an array argument costs its unboxing on every call)."""
        n_k = self._v0.shape[0]
        fb = np.concatenate([self._v0, self._w0, self.solver.ravel(), self.matrix.ravel(), self._rotor_f.ravel(),
                             self._tilt_f.ravel(), self._null_p.ravel(), self._null_c])
        ib = np.concatenate([[n_k, self._n_r, self._n_t, *self._null_p.shape], self._vi,
                             self._tilt_idx.ravel()]).astype(np.int64)
        fb.flags.writeable = False
        ib.flags.writeable = False
        return fb, ib

    def _desaturate(self, w: np.ndarray, r):
        """Sequential desaturation (CA_METHOD 1): the lateral force, then the thrust, then the
        moments are moved toward the trim's, each by the least fraction (bisection, to 2^-14)
        that leaves no actuator saturated; the higher-priority axes are kept as requested."""
        w0 = self._w0
        groups = ((0, 1), (2,), (3, 4, 5))
        target = w.copy()
        for g, axes in enumerate(groups):
            def at(lam, target=target, axes=axes):
                c = target.copy()
                for a in axes:
                    c[a] = w0[a] + lam * (target[a] - w0[a])
                return c
            low = self._solve(at(0.0))
            if g < len(groups) - 1 and low[0] == 2:
                target = at(0.0)              # this group at the trim's is not enough: the next too
                continue
            lo, hi, best = 0.0, 1.0, low
            for _ in range(DESAT_STEPS):
                mid = 0.5 * (lo + hi)
                cand = self._solve(at(mid))
                if cand[0] == 2:
                    hi = mid
                else:
                    lo, best = mid, cand
            return best
        return r

    def throttle(self, rotor_speed_rad_s) -> np.ndarray:
        """The throttle (%) of rotor speeds (rad/s) on the motors' map (1.2), unclamped."""
        return (np.asarray(rotor_speed_rad_s, dtype=float) - self._offset) / self._slope

    @property
    def servo_dc_gain(self) -> np.ndarray:
        """The tilt servos' DC gains (1.3): ``servo_command_rad = tilt_rad / servo_dc_gain``."""
        return self._servo_dc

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


@nb.njit(**JIT, nogil=True)
def _null_cost(v, kind, vi, tilt_idx, kt, null_c, tilt_f):
    """H(v) of the null-space objective ``kind`` (1: rotor power, 2: tilts from their limits)."""
    h = 0.0
    if kind == 1:
        lat = np.zeros(vi.shape[0])
        for j in range(tilt_idx.shape[1]):
            lat[tilt_idx[0, j]] = v[tilt_idx[1, j]]
        for i in range(vi.shape[0]):
            f = np.hypot(v[vi[i]], lat[i])
            h += null_c[i] * f * np.sqrt(f)          # Kq (f/Kt)^(3/2): P = Kq Omega^3
    else:
        for j in range(tilt_idx.shape[1]):
            a = np.arctan2(v[tilt_idx[1, j]], v[vi[tilt_idx[0, j]]])
            mid = 0.5 * (tilt_f[0, j] + tilt_f[1, j])
            half = 0.5 * (tilt_f[1, j] - tilt_f[0, j])
            h += ((a - mid) / half) ** 2
    return h


@nb.njit(**JIT, nogil=True)
def _null_descent(v, null_p, kind, vi, tilt_idx, kt, null_c, tilt_f):
    """v moved inside the null space (v + N z) by NULL_STEPS projected-gradient steps on H, each
    with a backtracking (Armijo) line search; the wrench W v does not change (W N = 0)."""
    k = v.shape[0]
    g = np.empty(k)
    for _ in range(NULL_STEPS):
        h0 = _null_cost(v, kind, vi, tilt_idx, kt, null_c, tilt_f)
        scale = 0.0
        for m in range(k):
            scale += v[m] * v[m]
        scale = np.sqrt(scale)
        eps = 1e-6 * scale + 1e-9
        for m in range(k):                          # central differences: H is smooth here
            old = v[m]
            v[m] = old + eps
            hp = _null_cost(v, kind, vi, tilt_idx, kt, null_c, tilt_f)
            v[m] = old - eps
            hm = _null_cost(v, kind, vi, tilt_idx, kt, null_c, tilt_f)
            v[m] = old
            g[m] = (hp - hm) / (2.0 * eps)
        d = -(null_p @ g)
        dn = np.sqrt(np.sum(d * d))
        if not dn > 0.0 or not np.isfinite(dn):
            break
        slope = np.sum(g * d)
        if slope >= 0.0:
            break
        step = 0.1 * scale / dn                     # at most a tenth of |v| per step
        moved = False
        for _ in range(30):
            cand = v + step * d
            if _null_cost(cand, kind, vi, tilt_idx, kt, null_c, tilt_f) <= h0 + 1e-4 * step * slope:
                v[:] = cand
                moved = True
                break
            step *= 0.5
        if not moved:
            break
    return v


@nb.njit(**JIT, nogil=True)
def _allocate(w, fb, ib, null_kind, out, flags):
    """:func:`_allocate_arrays` on the arrays of ``Allocator._pack`` (their views)."""
    n_k, n_r, n_t, q0, q1 = ib[0], ib[1], ib[2], ib[3], ib[4]
    vi = ib[5:5 + n_r]
    tilt_idx = ib[5 + n_r:5 + n_r + 2 * n_t].reshape((2, n_t))
    o = 0
    v0 = fb[o:o + n_k]
    o += n_k
    w0 = fb[o:o + 6]
    o += 6
    pinv = fb[o:o + 6 * n_k].reshape((n_k, 6))
    o += 6 * n_k
    e = fb[o:o + 6 * n_k].reshape((6, n_k))
    o += 6 * n_k
    rotor_f = fb[o:o + 5 * n_r].reshape((5, n_r))
    o += 5 * n_r
    tilt_f = fb[o:o + 4 * n_t].reshape((4, n_t))
    o += 4 * n_t
    null_p = fb[o:o + q0 * q1].reshape((q0, q1))
    o += q0 * q1
    null_c = fb[o:o + n_r]
    return _allocate_arrays(w, v0, w0, pinv, e, vi, tilt_idx, rotor_f, tilt_f, null_p, null_kind, null_c, out, flags)


@nb.njit(**JIT, nogil=True)
def _allocate_arrays(w, v0, w0, pinv, e, vi, tilt_idx, rotor_f, tilt_f, null_p, null_kind, null_c, out, flags):
    """Compiled core of :meth:`Allocator.allocate`: writes the rotor speeds, throttles, tilts,
    servo commands, the wrench achieved and the request (``out``, in that order) and the rotors'
    then the tilts' saturation (``flags``); returns 0 for a non-finite request (nothing written),
    1 when allocated, 2 when allocated with an actuator saturated. (Into the caller's buffers: a
    returned array costs its boxing.)

    ``pinv`` is the solve (the pinv of (1.66) or W^+_Q); ``null_kind`` > 0 moves the solution in
    the null space ``null_p`` (the CA_NULL objective, ``null_c`` the rotors' Kq / Kt^(3/2)).

    ``tilt_idx`` rows: tilting rotor index, its lateral column. ``rotor_f`` rows: Kt, speed
    min, speed max, map slope, map offset. ``tilt_f`` rows: tilt min, tilt max, trim tilt, servo DC gain.

    A tilting rotor whose requested force has no positive component along any reachable
    direction (e.g. a downward request, whose atan2 is near +-180 deg and would flip sign with
    round-off) keeps its trim tilt and idles: it never slams between its limits.
    """
    for m in range(6):
        if not np.isfinite(w[m]):
            return 0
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
    if null_kind != 0:
        v = _null_descent(v, null_p, null_kind, vi, tilt_idx, kt, null_c, tilt_f)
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
    sat = 1
    for i in range(n_r):
        out[i] = speed[i]
        out[n_r + i] = thr[i]
        flags[i] = rsat[i]
        if rsat[i]:
            sat = 2
    for j in range(n_t):
        out[2 * n_r + j] = tilt[j]
        out[2 * n_r + n_t + j] = tilt[j] / tilt_f[3, j]
        flags[n_r + j] = tsat[j]
        if tsat[j]:
            sat = 2
    o = 2 * n_r + 2 * n_t
    for m in range(6):
        acc = 0.0
        for k in range(n_k):
            acc += e[m, k] * va[k]
        out[o + m] = acc
        out[o + 6 + m] = w[m]
    return sat


@nb.njit(**JIT)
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
