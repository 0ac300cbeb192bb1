"""Flying through actuator faults: the allocation over the actuators that still work (thesis
§1.5: "a recovery action in case of failure of one or more actuators").

The flight stack knows a fault when it is announced (a ``--fault`` schedule it is told, or a
MAV_CMD_INJECT_FAILURE it forwarded). :class:`FaultedAllocator` is then the allocation of the
airframe *as it now is* (``CA_FAULT_AWARE`` 1), built from the belief airframe:

- ``motor N loss F``: the rotor's Kt and Kq times (1 - F): the same force columns (1.61), more
  speed per newton (1.67)-(1.68), the motor saturates earlier; F = 1 is ``off``;
- ``motor N off``: the rotor is removed; its columns leave W, whose pseudo-inverse is taken
  over the rest (a tilt-arm keeps 6 virtual inputs for 6 degrees of freedom: no redundancy);
- ``motor N stuck``: the rotor's thrust at its last commanded speed and tilt is a known wrench
  (the request less it is allocated over the rest), its servo holds that tilt;
- ``servo N stuck [A]``: the rotor becomes a fixed rotor tilted at A (its last commanded tilt
  when no angle is given): its thrust direction ``cos A t0 + sin A e`` (1.32)-(1.33) is one
  column, 7 virtual inputs remain for 6 degrees of freedom;
- ``servo N rate`` / ``servo N lag`` / ``motor N slow``: the actuator still works, more slowly:
  its inputs weigh :data:`SLOW_WEIGHT` times more in the weighted pseudo-inverse ``W^+_Q``, so
  the others take the fast part of the demand.

Actuator-level laws (``fl-dynext``) command rotor speeds and tilts themselves: their commands
pass through the healthy airframe's limits, not reconfigured.

What the vehicle can still do (:attr:`FaultedAllocator.authority`): the rank of the remaining W
says which axes are lost, and the remaining airframe's level-hover trim (limits included)
says whether it can hover at all; the flight stack lands when it cannot.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from autopilot.allocation import WRENCH_AXES, Allocation, AllocationError, Allocator, HoverTrim
from autopilot.messages import Setpoint
from params.faults import ActuatorFault

#: the weight factor of a slow actuator's virtual inputs (rate-limited, lagging servo; slow motor)
SLOW_WEIGHT = 3.0


class FaultedAllocator:
    """:class:`~autopilot.allocation.Allocator`'s interface over the actuators that work, on
    the full airframe's actuator vectors (an actuator that is out gets its held value)."""

    def __init__(self, full: Allocator, faults: Sequence[ActuatorFault], speed_rad_s=None, tilt_rad=None):
        self.full = full
        self.airframe = full.airframe
        self.config = full.config
        self.eff = full.eff
        self.matrix = full.matrix
        self.faults = tuple(faults)
        af = full.airframe
        speed = np.array(full.trim.rotor_speed_rad_s if speed_rad_s is None else speed_rad_s, dtype=float)
        tilt = np.array(full.trim.tilt_rad if tilt_rad is None else tilt_rad, dtype=float)
        servo_of = {i: j for j, i in enumerate(af.tilting_rotors)}
        state: dict = {}
        for f in self.faults:                 # in order: a later fault replaces, "ok" clears
            if f.kind == "ok":
                state.pop(f.key, None)
            else:
                state[f.key] = f
        self.active = tuple(state.values())
        rotors, kept, slow, bias = self._reduce(state, speed, tilt, servo_of)
        if not rotors:
            raise AllocationError("every motor is out: nothing to allocate")
        self._kept = np.array(kept, dtype=int)
        self.bias = bias
        reduced = dataclasses.replace(af, rotors=tuple(rotors), name=f"{af.name} ({self.describe_faults()})")
        inner = Allocator(reduced, full.config, strict=False)
        factors = np.ones(inner.matrix.shape[1])
        for k, (vf, lf) in enumerate(slow):
            factors[inner.eff.vertical_index[k]] = vf
            if inner.eff.lateral_index[k] >= 0:
                factors[inner.eff.lateral_index[k]] = lf
        if np.any(factors != 1.0):
            inner = Allocator(reduced, full.config, weights=inner.weights * factors, strict=False)
        self.inner = inner
        self.rank = inner.rank
        # the tilting rotors of the reduced airframe, as servos of the full one
        self._servo_map = np.array([servo_of[kept[k]] for k in reduced.tilting_rotors], dtype=int)
        self._n_r, self._n_t = af.n_rotors, af.n_tilts
        self._held_speed = np.zeros(af.n_rotors)
        for f in self.active:
            if f.unit == "motor" and f.kind == "stuck":
                self._held_speed[f.index] = speed[f.index]
        self._dc = full.servo_dc_gain
        self.trim = self._map_trim(inner.trim)

    def _reduce(self, state: dict, speed: np.ndarray, tilt: np.ndarray, servo_of: dict):
        """The rotors that still work (as the allocation should see them), their indices, their
        (vertical, lateral) weight factors, and the known wrench of the stuck motors; fills
        :attr:`held_tilt` and :attr:`out` (see the module docstring)."""
        rotors, kept, bias = [], [], np.zeros(6)
        slow = []                          # per kept rotor: (vertical factor, lateral factor)
        self.held_tilt = {}                # servo j -> the tilt it holds (rad)
        self.out: list[str] = []           # what is out, for the messages
        for i, r in enumerate(self.airframe.rotors):
            motor = state.get(("motor", i))
            j = servo_of.get(i)
            servo = state.get(("servo", j)) if j is not None else None
            if motor is not None and (motor.kind == "off" or (motor.kind == "loss" and motor.value >= 1.0)):
                self.out.append(f"motor {i + 1}")
                if j is not None:
                    self.held_tilt[j] = float(tilt[j])
                continue
            if motor is not None and motor.kind == "stuck":
                a = float(tilt[j]) if j is not None else 0.0
                d = r.thrust_direction(a)
                f = r.thrust_coef_n_s2 * speed[i] ** 2
                bias += np.concatenate([f * d, np.cross(r.position_m, f * d) + r.spin * r.drag_coef_n_m_s2
                                        * speed[i] ** 2 * d])
                self.out.append(f"motor {i + 1} (stuck at {speed[i]:.0f} rad/s)")
                if j is not None:
                    self.held_tilt[j] = a
                continue
            if motor is not None and motor.kind == "loss":
                k = 1.0 - motor.value
                pinned = None if r.hover_speed_rad_s is None else r.hover_speed_rad_s / np.sqrt(k)   # same thrust
                r = dataclasses.replace(r, thrust_coef_n_s2=r.thrust_coef_n_s2 * k,
                                        drag_coef_n_m_s2=r.drag_coef_n_m_s2 * k, hover_speed_rad_s=pinned)
                self.out.append(f"motor {i + 1} ({100.0 * k:.0f}% effective)")
            vf = SLOW_WEIGHT if motor is not None and motor.kind == "slow" else 1.0
            if vf != 1.0:
                self.out.append(f"motor {i + 1} (slow)")
            lf = vf
            if servo is not None and servo.kind == "stuck":
                a = float(servo.value if servo.value is not None else tilt[j])
                r = dataclasses.replace(r, thrust_axis=r.thrust_direction(a), tilt=None)
                self.held_tilt[j] = a
                self.out.append(f"servo {j + 1} (stuck at {np.degrees(a):.1f} deg)")
            elif servo is not None and servo.kind in ("rate", "lag"):
                lf *= SLOW_WEIGHT
                self.out.append(f"servo {j + 1} (slow)")
            rotors.append(r)
            kept.append(i)
            slow.append((vf, lf))
        return rotors, kept, slow, bias

    # -- what is left ----------------------------------------------------------------------
    def describe_faults(self) -> str:
        return ", ".join(f.describe() for f in self.active) or "no fault"

    @property
    def lost_axes(self) -> tuple[str, ...]:
        """The wrench axes the healthy airframe can produce and the remaining actuators cannot
        (the tandem never has a lateral force: that is not a loss)."""
        lost = self.full.rank - self.rank
        if lost <= 0:
            return ()
        def span(m, rank):
            u = np.linalg.svd(m)[0]
            return u[:, :rank] @ u[:, :rank].T
        vals, vecs = np.linalg.eigh(span(self.full.matrix, self.full.rank) - span(self.inner.matrix, self.rank))
        axes = {int(np.argmax(np.abs(vecs[:, k]))) for k in np.argsort(-vals)[:lost]}
        return tuple(WRENCH_AXES[k] for k in sorted(axes))

    @property
    def can_hover(self) -> bool:
        return self.inner.hover_problem is None and self.rank >= self.full.rank

    @property
    def level_only(self) -> bool:
        """True when a servo is stuck or a motor is out: the remaining actuators fly the body
        level (:func:`level_setpoint`). Measured on the tilt-arm's ``eight`` (``tiltsitl fly eight
        --fault "servo 3 stuck 0deg at 10"``): the law tracking the eight's roll of up to 15 deg
        over seven actuators saturates its tilts and diverges; level, it holds the eight's
        position within 0.045 m. Holding 15 deg of roll in hover takes one x-arm rotor alone
        45 deg of tilt for the lateral force, and the y-arm rotors as much again for the yaw
        moment that force makes."""
        return any(f.kind in ("off", "stuck") or (f.kind == "loss" and f.value >= 1.0) for f in self.active)

    def authority(self) -> str:
        """One line: what is out and what the vehicle can still do."""
        out = ", ".join(self.out) if self.out else "every actuator healthy"
        n = int(self._kept.size + sum(1 for k in self.inner.airframe.tilting_rotors))
        if self.rank < self.full.rank:
            return f"{out}: {n} actuators left, no authority on {', '.join(self.lost_axes)}: landing"
        if self.inner.hover_problem is not None:
            reason = self.inner.hover_problem.split(": ", 1)[-1]
            return f"{out}: {n} actuators left, every axis, but no level hover ({reason}): landing"
        if self.level_only:
            return f"{out}: {n} actuators left, every axis, attitude held level: allocation re-solved"
        return f"{out}: {n} actuators left, every axis: allocation re-solved"

    # -- the Allocator interface -------------------------------------------------------------
    def allocate(self, wrench) -> Allocation:
        w = np.asarray(wrench, dtype=float)
        a = self.inner.allocate(w - self.bias)
        speed = self._held_speed.copy()
        speed[self._kept] = a.rotor_speed_rad_s
        thr = self.full.throttle(speed)
        thr[self._kept] = a.throttle_pct
        tilt = np.zeros(self._n_t)
        for j, v in self.held_tilt.items():
            tilt[j] = v
        tilt[self._servo_map] = a.tilt_rad
        rsat = np.zeros(self._n_r, dtype=bool)
        rsat[self._kept] = a.rotor_saturated
        tsat = np.zeros(self._n_t, dtype=bool)
        tsat[self._servo_map] = a.tilt_saturated
        return Allocation(speed, thr, tilt, tilt / self._dc, a.wrench + self.bias, w.copy(), rsat, tsat)

    def from_actuators(self, rotor_speed_rad_s, tilt_rad) -> Allocation:
        return self.full.from_actuators(rotor_speed_rad_s, tilt_rad)

    def wrench_from_actuators(self, rotor_speed_rad_s, tilt_rad) -> np.ndarray:
        return self.full.wrench_from_actuators(rotor_speed_rad_s, tilt_rad)

    def _map_trim(self, t: HoverTrim) -> HoverTrim:
        speed = self._held_speed.copy()
        speed[self._kept] = t.rotor_speed_rad_s
        tilt = np.zeros(self._n_t)
        for j, v in self.held_tilt.items():
            tilt[j] = v
        tilt[self._servo_map] = t.tilt_rad
        thr = self.full.throttle(speed)
        return HoverTrim(rotor_speed_rad_s=speed, throttle_pct=thr, tilt_rad=tilt, virtual=t.virtual, wrench=t.wrench)


def level_setpoint(sp: Setpoint) -> Setpoint:
    """The setpoint with its attitude levelled: the heading of R_d kept (a rotation about the
    world's down axis only), roll and pitch zero, the yaw rate and acceleration kept (the world
    z components of R_d w_d and R_d wdot_d, which are the body's for a level body); position,
    velocity and the rest as they are."""
    r = np.asarray(sp.rotation, dtype=float)
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    level = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    wz = float((r @ np.asarray(sp.angular_velocity, dtype=float))[2])
    az = float((r @ np.asarray(sp.angular_acceleration, dtype=float))[2])
    return dataclasses.replace(sp, rotation=level, angular_velocity=np.array([0.0, 0.0, wz]),
                               angular_acceleration=np.array([0.0, 0.0, az]), angular_jerk=np.zeros(3))
