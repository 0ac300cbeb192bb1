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

import math
from dataclasses import dataclass

import numpy as np

from params.errors import BadInput
from sim.dynamics import f
from sim.model import R_KT, R_OFFSET, R_SLOPE, R_TILT, PlantParams, initial_state, pack_input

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


__all__ = ["PhysicsTrim", "TrimError", "hover_trim"]
