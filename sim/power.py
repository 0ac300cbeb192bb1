"""Power and endurance of an airframe, hovering and cruising: the model's shaft power beside
momentum theory, and what the airframe's pack gives for them (pure: no files, sockets, clocks).

**The model's power** is the physics' own: each rotor absorbs ``Kq Omega^3`` (its drag torque of
thesis (1.51) times its speed, ``sim.battery.rotor_shaft_power_w``) at the trim of
``sim.trim`` (hover, or the steady flight at a speed).

**Momentum theory** (Glauert's forward-flight form, e.g. Leishman, *Principles of Helicopter
Aerodynamics*, 2006, §2.14): a disc of area ``A = pi r^2`` (the rotor's ``aero.radius_m``) giving
thrust T in air of density rho (:data:`RHO`) induces ``v_i = T / (2 rho A sqrt(V_p^2 + (V_a +
v_i)^2))``, with V_a the air's speed *into* the disc along its axis (the local airspeed's
component along the thrust axis t: climbing, or a disc tilted into the flight) and V_p the
in-plane one; the ideal power is ``T (V_a + v_i)`` (induced plus climb plus the disc's share of
the drag). In hover, ``P_ideal = T^1.5 / sqrt(2 rho A)``; the rotor's **figure of merit** is the
one its coefficients imply: ``FM = P_ideal / (Kq Omega^3) = Kt^1.5 / (Kq sqrt(2 rho A))``,
independent of the speed. The momentum estimate of a rotor's power at any flight is then
``T (V_a + v_i) / FM``: equal to the model's ``Kq Omega^3`` at hover by construction, and falling
with speed as the induced velocity does, which the model (thrust ``Kt Omega^2`` whatever the
airspeed) cannot show.

**Electrical power and endurance** (``sim.battery``): the shaft power over the ESC-motor
efficiency plus the servos (holding) and the avionics; the endurance is the time the airframe's
pack (:class:`sim.battery.Battery`: its open-circuit curve and series resistance) delivers that
power from full to empty, stepped at :data:`ENDURANCE_STEP_S`; the range is the speed times it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from params import Airframe
from params.errors import BadInput
from sim.battery import Battery

RHO = 1.225                   #: air density, kg/m^3 (ISA sea level)
ENDURANCE_STEP_S = 1.0        #: s, the discharge step of :func:`endurance_s`


def figure_of_merit(kt: float, kq: float, radius_m: float, rho: float = RHO) -> float:
    """``Kt^1.5 / (Kq sqrt(2 rho pi r^2))``: the figure of merit Kt and Kq imply (module docstring)."""
    if radius_m <= 0.0:
        raise BadInput("a rotor needs aero.radius_m (its propeller radius) for momentum theory")
    return kt ** 1.5 / (kq * math.sqrt(2.0 * rho * math.pi * radius_m ** 2))


def induced_velocity(thrust_n: float, area_m2: float, v_axial: float, v_inplane: float, rho: float = RHO) -> float:
    """Glauert's ``v_i`` (m/s) for a disc of ``area_m2`` giving ``thrust_n`` with the air coming
    through it at ``v_axial`` (m/s, into the disc, >= 0: hover, climb, a disc tilted into the
    flight) and past it at ``v_inplane``: Newton's iteration on the momentum equation."""
    if thrust_n <= 0.0:
        return 0.0
    if v_axial < 0.0:
        raise BadInput(f"momentum theory here is for air going into the disc (got {v_axial:.3g} m/s out of it: "
                       "a descent, where the vortex ring state breaks the formula)")
    k = thrust_n / (2.0 * rho * area_m2)
    v = math.sqrt(k)                          # the hover value: a start above the root
    for _ in range(60):
        s = math.sqrt(v_inplane ** 2 + (v_axial + v) ** 2)
        g = v * s - k
        dg = s + v * (v_axial + v) / s
        step = g / dg
        v -= step
        if abs(step) < 1e-13 * max(1.0, v):
            break
    return v


@dataclass(frozen=True)
class FlightPower:
    """The power of one flight condition (hover or a steady speed)."""

    speed_m_s: float
    model_shaft_w: float              #: sum Kq Omega^3
    ideal_w: float                    #: sum T (V_a + v_i): momentum theory with FM = 1
    momentum_shaft_w: float           #: sum T (V_a + v_i) / FM_i
    electrical_model_w: float         #: the pack's load with the model's shaft power
    electrical_momentum_w: float      #: with the momentum estimate
    endurance_model_s: float
    endurance_momentum_s: float

    @property
    def range_momentum_m(self) -> float:
        return self.speed_m_s * self.endurance_momentum_s

    @property
    def range_model_m(self) -> float:
        return self.speed_m_s * self.endurance_model_s

    def as_dict(self) -> dict:
        return {"speed_m_s": self.speed_m_s, "model_shaft_w": self.model_shaft_w, "ideal_w": self.ideal_w,
                "momentum_shaft_w": self.momentum_shaft_w, "electrical_model_w": self.electrical_model_w,
                "electrical_momentum_w": self.electrical_momentum_w, "endurance_model_min": self.endurance_model_s / 60,
                "endurance_momentum_min": self.endurance_momentum_s / 60,
                "range_model_km": self.range_model_m / 1e3, "range_momentum_km": self.range_momentum_m / 1e3}


def endurance_s(af: Airframe, electrical_w: float) -> float:
    """Seconds the airframe's pack delivers ``electrical_w`` from full to empty (module docstring)."""
    if not (math.isfinite(electrical_w) and electrical_w > 0.0):
        raise BadInput(f"the load must be a finite power > 0 W, got {electrical_w!r}")
    pack = Battery(af.battery)
    if electrical_w > pack.max_power_w:
        return 0.0                                             # beyond the pack's maximum power: no flight
    t = 0.0
    while not pack.depleted and t < 1e6:
        pack.step(ENDURANCE_STEP_S, electrical_w)
        t += ENDURANCE_STEP_S
    return t


def flight_power(af: Airframe, trim, rho: float = RHO) -> FlightPower:
    """The power of ``trim`` (a ``sim.trim.PhysicsTrim`` or ``FlightTrim``) of airframe ``af``:
    the model's, the momentum estimate's (each rotor's local airspeed from the trim's velocity,
    wind and attitude), their electrical loads and endurances (module docstring)."""
    from autopilot.rotation import euler_to_rot

    speeds = np.asarray(trim.rotor_speed_rad_s, float)
    kt = np.array([r.thrust_coef_n_s2 for r in af.rotors])
    kq = np.array([r.drag_coef_n_m_s2 for r in af.rotors])
    thrust = kt * speeds ** 2
    model = float(np.sum(kq * speeds ** 3))
    velocity = getattr(trim, "velocity_ned", np.zeros(3))
    wind = getattr(trim, "wind_ned_m_s", np.zeros(3))
    rot = euler_to_rot(getattr(trim, "roll_rad", 0.0), getattr(trim, "pitch_rad", 0.0),
                       getattr(trim, "heading_rad", 0.0))
    air_body = rot.T @ (np.asarray(velocity, float) - np.asarray(wind, float))
    tilts = np.zeros(af.n_rotors)
    for j, i in enumerate(af.tilting_rotors):
        tilts[i] = trim.tilt_rad[j]
    ideal = momentum = 0.0
    for r, t_n, om, kt_i, kq_i, a in zip(af.rotors, thrust, speeds, kt, kq, tilts):
        fm = figure_of_merit(kt_i, kq_i, r.aero.radius_m, rho)
        axis = r.thrust_direction(a)
        v_axial = float(air_body @ axis)               # the rotor moving along its thrust axis: air into the disc
        v_inplane = float(np.linalg.norm(air_body - v_axial * axis))
        v_i = induced_velocity(t_n, math.pi * r.aero.radius_m ** 2, max(v_axial, 0.0), v_inplane, rho)
        p = t_n * (max(v_axial, 0.0) + v_i)
        ideal += p
        momentum += p / fm
    spec = af.battery
    fixed = spec.servo_power_w * af.n_tilts + spec.avionics_power_w
    e_model = model / spec.motor_efficiency + fixed
    e_momentum = momentum / spec.motor_efficiency + fixed
    speed = float(getattr(trim, "speed_m_s", 0.0))
    return FlightPower(speed, model, ideal, momentum, e_model, e_momentum, endurance_s(af, e_model),
                       endurance_s(af, e_momentum))


__all__ = ["ENDURANCE_STEP_S", "FlightPower", "RHO", "endurance_s", "figure_of_merit", "flight_power",
           "induced_velocity"]
