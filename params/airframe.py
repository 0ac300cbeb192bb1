"""Airframes as data: the TOML schema, its validating loader and the frozen dataclasses.

An airframe is a rigid body plus a list of *rotor groups* (motor + propeller, thesis §1.1.1),
each with a position in body FRD, a nominal thrust axis, a spin direction, thrust and drag
coefficients, a motor model and, optionally, a tilt axis with limits and a servo model. Nothing
here knows how many rotors there are or that thrust is "along z": the effectiveness matrices
are computed from this geometry elsewhere (``autopilot.allocation``), and the physics
(``sim.dynamics``) reads the same fields.

Units are carried by the key names (``mass_kg``, ``position_m``, ``min_deg`` ...). The loader
knows the unit of every key; a key it does not know is an error (with a hint when only the unit
suffix differs), as are a missing key, a wrong type, NaN/inf and an out-of-range value. Every
message names the file, the key and the allowed range. Angles are written in degrees in the
files (people write airframe files) and are held in radians in the dataclasses.

Conventions (docs/architecture.md §5):

- body frame FRD, world NED, SI units;
- ``thrust_axis`` is the unit direction of the thrust force at zero tilt (``[0, 0, -1]`` for a
  rotor pushing the vehicle up);
- ``spin = "cw"`` means the propeller turns clockwise seen from above, i.e. its angular velocity
  is along ``-thrust_axis`` (along +z_P of the thesis' propeller frame, spin sign s = +1);
  ``"ccw"`` is s = -1. The drag reaction torque on the body is then ``s * Kq * Omega**2 *
  thrust_axis`` (thesis (1.51), paper Gamma_D).
- a tilt rotates the thrust axis about ``tilt.axis`` (right hand, perpendicular to the thrust
  axis) by the servo angle alpha: ``t(alpha) = cos(alpha) t0 + sin(alpha) (axis x t0)``,
  thesis (1.32)-(1.33), paper (2).

An optional ``[battery]`` table describes the flight pack and the electrical loads that are not
in the rotor model (:class:`BatterySpec`); without it the loader uses ``BatterySpec()``'s defaults.
Warning thresholds (low / critical / emergency) are flight-stack parameters, not airframe data.

Optional aerodynamics (``sim.dynamics``; every coefficient 0 when absent, so an airframe without
them flies the thesis' and the paper's model bit for bit): a top-level ``[aero]`` table with
``parasitic_drag_n_s2_m2`` (the body's quadratic drag per body FRD axis, RotorPy's ``c_Dx, c_Dy,
c_Dz``) and ``ground_effect`` (true: Cheeseman-Bennett, needs each rotor's ``radius_m``), and a
``[rotors.aero]`` table under a rotor with ``rotor_drag_kg_rad`` (RotorPy ``k_d``, the in-plane
H-force per rad/s and m/s of local airspeed), ``induced_inflow_kg_rad`` (``k_z``, the thrust lost per
rad/s and m/s of axial airspeed), ``translational_lift_kg_m`` (``k_h``, the thrust gained per (m/s)^2
of in-plane airspeed), ``flapping_kg_m_rad`` (``k_flap``, the flapping moment per rad/s and m/s of
in-plane airspeed) and ``radius_m``; every key optional (:class:`RotorAero`, :class:`AeroSpec`).

An optional ``[allocation]`` table chooses the airframe's allocation strategy
(``autopilot.allocation``; the defaults of its ``CA_*`` parameters, which a ground station may
still change): ``method`` (``"pseudo-inverse"`` or ``"desaturation"``), ``lateral_weight`` (the
lateral inputs' weight, 0.001-1000), ``energy_weight`` (true: each rotor weighed by its power per
newton), ``null_objective`` (``"none"``, ``"power"`` or ``"tilt-limits"``). Every key is optional.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from params.errors import BadInput
from params.tables import TomlTable

AIRFRAME_DIR = Path(__file__).resolve().parent / "airframes"


class AirframeError(BadInput):
    """A bad airframe file: the message names the file, the key and the allowed range."""


# --------------------------------------------------------------------------------------------
# Dataclasses
# --------------------------------------------------------------------------------------------


def _frozen_array(values: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class MotorModel:
    """ESC + brushless motor: static throttle map (1.1) then a unit-DC-gain first-order lag.

    Thesis (1.1): ``Omega_ss = map_slope * Th% + map_offset`` (m_hat = 6.031, q_hat = 80.49),
    followed by the lag of (1.2) with time constant tau = 55 ms. The mu_hat = 5.2 of (1.2) is
    *not* used as the DC gain: read as the map's slope it would leave hover thrust at 79 % of
    the weight (docs/architecture.md §5); the lag therefore has unit DC gain on the static map. Throttle
    saturates to [throttle_min_pct, throttle_max_pct]; a disarmed motor's target speed is 0.
    """

    name: str
    map_slope_rad_s_per_pct: float
    map_offset_rad_s: float
    time_constant_s: float
    throttle_min_pct: float
    throttle_max_pct: float

    @property
    def speed_min_rad_s(self) -> float:
        """Steady speed at the lowest throttle while armed (rad/s)."""
        return self.speed_from_throttle(self.throttle_min_pct)

    @property
    def speed_max_rad_s(self) -> float:
        """Steady speed at full throttle (rad/s)."""
        return self.speed_from_throttle(self.throttle_max_pct)

    def speed_from_throttle(self, throttle_pct: Any) -> Any:
        """Static map (1.1), throttle in % (not clamped)."""
        return self.map_slope_rad_s_per_pct * throttle_pct + self.map_offset_rad_s

@dataclass(frozen=True, eq=False)
class ServoModel:
    """Tilt servo with internal position loop, identified as the transfer function (1.3).

    ``phi/phi_ref = numerator(s) / denominator(s)``, coefficients in descending powers of s;
    for the thesis' HS-485HB: b0 / (b1 s^3 + b2 s^2 + b3 s + b4), Table 1.1.
    """

    name: str
    numerator: tuple[float, ...]
    denominator: tuple[float, ...]

    @property
    def order(self) -> int:
        return len(self.denominator) - 1

    @property
    def dc_gain(self) -> float:
        return self.numerator[-1] / self.denominator[-1]

    def poles(self) -> np.ndarray:
        return np.roots(self.denominator)


@dataclass(frozen=True, eq=False)
class TiltSpec:
    """A tilt servo: rotation axis (body FRD, unit, perpendicular to the thrust axis), limits."""

    axis: np.ndarray
    min_rad: float
    max_rad: float
    servo: ServoModel


@dataclass(frozen=True)
class RotorAero:
    """A rotor's aerodynamic coefficients beyond thrust and drag torque, RotorPy's names and units
    (``rotorpy/vehicles/multirotor.py``, ``compute_body_wrench``): all 0, none (module docstring)."""

    rotor_drag_kg_rad: float = 0.0            #: k_d: H-force = -k_d Omega v_inplane (N per rad/s per m/s)
    induced_inflow_kg_rad: float = 0.0        #: k_z: axial force = -k_z Omega v_axial
    translational_lift_kg_m: float = 0.0      #: k_h: extra thrust = k_h |v_inplane|^2 (N per (m/s)^2)
    flapping_kg_m_rad: float = 0.0            #: k_flap: moment = -k_flap Omega (v x t) (N m per rad/s per m/s)
    radius_m: float = 0.0                     #: the propeller's radius (ground effect)

    @property
    def active(self) -> bool:
        return any((self.rotor_drag_kg_rad, self.induced_inflow_kg_rad, self.translational_lift_kg_m,
                    self.flapping_kg_m_rad))


@dataclass(frozen=True, eq=False)
class AeroSpec:
    """The body's aerodynamics: quadratic parasitic drag per body axis (RotorPy's ``c_D``), and
    whether the rotors feel the ground (module docstring)."""

    parasitic_drag_n_s2_m2: np.ndarray = field(default_factory=lambda: _frozen_array((0.0, 0.0, 0.0), (3,)))
    ground_effect: bool = False


@dataclass(frozen=True, eq=False)
class RotorGroup:
    """One propeller group (motor + propeller), optionally on a tilting arm."""

    name: str
    position_m: np.ndarray
    thrust_axis: np.ndarray
    spin: int
    thrust_coef_n_s2: float
    drag_coef_n_m_s2: float
    prop_inertia_kg_m2: float
    motor: MotorModel
    tilt: TiltSpec | None = None
    hover_speed_rad_s: float | None = None
    aero: RotorAero = RotorAero()

    @property
    def lateral_axis(self) -> np.ndarray | None:
        """Direction the thrust gains for a small positive tilt: ``tilt.axis x thrust_axis``."""
        if self.tilt is None:
            return None
        return np.cross(self.tilt.axis, self.thrust_axis)

    @property
    def torque_ratio_m(self) -> float:
        """sigma = Kq / Kt (1.62), in metres."""
        return self.drag_coef_n_m_s2 / self.thrust_coef_n_s2

    def thrust_direction(self, tilt_rad: float = 0.0) -> np.ndarray:
        """Unit thrust direction in body FRD at tilt angle alpha, thesis (1.32)-(1.33)."""
        if self.tilt is None:
            return np.array(self.thrust_axis)
        return math.cos(tilt_rad) * self.thrust_axis + math.sin(tilt_rad) * self.lateral_axis


#: The ``[battery]`` keys: (unit, lo, hi, lo_open, hi_open). One table for the loader and for
#: :class:`BatterySpec` built in code, so the file and the constructor accept the same values.
BATTERY_RANGES: dict[str, tuple[str, float, float, bool, bool]] = {
    "cells": ("cells in series", 1, 24, False, False),
    "capacity_ah": ("Ah", 0.0, 1000.0, True, False),
    "cell_full_v": ("V", 0.0, 5.0, True, False),
    "cell_empty_v": ("V", 0.0, 5.0, True, False),
    "internal_resistance_ohm": ("ohm", 0.0, 10.0, False, False),
    "motor_efficiency": ("", 0.0, 1.0, True, False),
    "servo_power_w": ("W", 0.0, 1000.0, False, False),
    "servo_slope_w_per_rad_s": ("W per rad/s", 0.0, 1000.0, False, False),
    "avionics_power_w": ("W", 0.0, 10000.0, False, False),
}


def _fmt_battery_range(key: str) -> str:
    unit, lo, hi, lo_open, hi_open = BATTERY_RANGES[key]
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class BatterySpec:
    """The flight pack and the loads outside the rotor model, SI units (``sim.battery`` uses it).

    - ``cells``: LiPo cells in series; ``capacity_ah``: rated capacity (Ah, 3.0 = 3000 mAh);
    - ``cell_full_v`` / ``cell_empty_v``: resting (open-circuit) cell voltage at 100 % and at 0 %
      of the capacity (V); the curve between them is ``sim.battery``'s;
    - ``internal_resistance_ohm``: the whole pack's series resistance, wiring included (ohm);
    - ``motor_efficiency``: electrical -> shaft, ESC and motor together (0 < eta <= 1);
    - each tilt servo draws ``servo_power_w + servo_slope_w_per_rad_s * |tilt rate|`` (W): a
      constant holding power plus a term in the slew rate (W per rad/s);
    - ``avionics_power_w``: flight controller, receiver, radios, constant (W).

    The defaults are the tilt-arm's *assumed* pack (the thesis gives no capacity): 3S, read from
    the thesis' motor description (710 Kv on "a 3 cells LiPo battery with 11.1 rated Volts"),
    3000 mAh, 30 mOhm, eta = 0.75; HS-485HB-class servos, 3 W of avionics. Out-of-range values
    raise :class:`AirframeError` naming the field and its range.
    """

    cells: int = 3
    capacity_ah: float = 3.0
    cell_full_v: float = 4.2
    cell_empty_v: float = 3.3
    internal_resistance_ohm: float = 0.03
    motor_efficiency: float = 0.75
    servo_power_w: float = 0.5
    servo_slope_w_per_rad_s: float = 0.2
    avionics_power_w: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.cells, bool) or not isinstance(self.cells, (int, np.integer)):
            raise AirframeError(f"BatterySpec: cells must be an integer in {_fmt_battery_range('cells')}, "
                             f"got {self.cells!r}")
        for key, (_, lo, hi, lo_open, hi_open) in BATTERY_RANGES.items():
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
                raise AirframeError(f"BatterySpec: {key} must be a number in {_fmt_battery_range(key)}, got {x!r}")
            if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
                raise AirframeError(f"BatterySpec: {key} out of range: {x!r} not in {_fmt_battery_range(key)}")
        if self.cell_empty_v >= self.cell_full_v:
            raise AirframeError(f"BatterySpec: cell_empty_v must be below cell_full_v = {self.cell_full_v:g} V, "
                             f"got {self.cell_empty_v:g} V")

@dataclass(frozen=True, eq=False)
class Airframe:
    """A multirotor: rigid body (mass, inertia, rate damping) and its rotor groups."""

    name: str
    description: str
    source: str
    mass_kg: float
    inertia_kg_m2: np.ndarray
    rate_damping_n_m_s: np.ndarray
    gravity_m_s2: float
    gyroscopic: bool
    rotor_reaction: bool
    rotors: tuple[RotorGroup, ...]
    motors: dict[str, MotorModel] = field(default_factory=dict)
    servos: dict[str, ServoModel] = field(default_factory=dict)
    battery: BatterySpec | None = None
    #: the ``[allocation]`` table: AllocationConfig field -> value (none: the defaults)
    allocation: dict[str, float] = field(default_factory=dict)
    #: the ``[aero]`` table (none: no parasitic drag, no ground effect)
    aero: AeroSpec = field(default_factory=AeroSpec)

    @property
    def aero_active(self) -> bool:
        """Whether any aerodynamic term beyond thrust and drag torque acts (``sim.dynamics``): then
        the wind acts through them, not through the world's own drag."""
        return (bool(np.any(self.aero.parasitic_drag_n_s2_m2)) or self.aero.ground_effect
                or any(r.aero.active for r in self.rotors))

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @functools.cached_property
    def tilting_rotors(self) -> tuple[int, ...]:
        """Indices of the rotors that have a tilt servo, in file order (computed once: the
        rotors of a frozen airframe do not change)."""
        return tuple(i for i, r in enumerate(self.rotors) if r.tilt is not None)

    @functools.cached_property
    def n_tilts(self) -> int:
        return len(self.tilting_rotors)

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2


# --------------------------------------------------------------------------------------------
# Loader
# --------------------------------------------------------------------------------------------

UNIT_TOL = 1e-6   # how far from unit norm / perpendicular a written axis may be


def _unit_vector(t: TomlTable, key: str) -> np.ndarray:
    """A unit 3-vector: norm 1 within UNIT_TOL (so 0.70710678 can be written), then normalised."""
    v = t.vector(key, 3, "", -1.0, 1.0)
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > UNIT_TOL:
        raise t.err(key, f"must be a unit vector (norm 1 within {UNIT_TOL:g}), got norm {norm:.12g}")
    return v / norm


def _load_motor(name: str, data: Any, file: str) -> MotorModel:
    t = TomlTable(data, f"motors.{name}", file, AirframeError)
    motor = MotorModel(
        name=name,
        map_slope_rad_s_per_pct=t.number("map_slope_rad_s_per_pct", "rad/s per %", 0.0, 1e3, lo_open=True),
        map_offset_rad_s=t.number("map_offset_rad_s", "rad/s", 0.0, 1e4),
        time_constant_s=t.number("time_constant_s", "s", 0.0, 10.0, lo_open=True),
        throttle_min_pct=t.number("throttle_min_pct", "%", 0.0, 100.0, hi_open=True),
        throttle_max_pct=t.number("throttle_max_pct", "%", 0.0, 100.0, lo_open=True),
    )
    if motor.throttle_max_pct <= motor.throttle_min_pct:
        raise t.err("throttle_max_pct", f"must exceed throttle_min_pct = {motor.throttle_min_pct:g} %, "
                                         f"got {motor.throttle_max_pct:g} %")
    t.done()
    return motor


def _load_servo(name: str, data: Any, file: str) -> ServoModel:
    t = TomlTable(data, f"servos.{name}", file, AirframeError)
    num = t.coeffs("numerator", "coefficients of s^k, descending")
    den = t.coeffs("denominator", "coefficients of s^k, descending")
    t.done()
    num = tuple(np.trim_zeros(np.array(num), "f")) or (0.0,)
    if den[0] == 0.0:
        raise t.err("denominator", "leading coefficient must be non-zero")
    if len(num) >= len(den):
        raise t.err("numerator", f"the transfer function must be strictly proper: numerator degree "
                                  f"{len(num) - 1} must be below the denominator degree {len(den) - 1}")
    servo = ServoModel(name=name, numerator=num, denominator=den)
    if np.any(servo.poles().real >= 0.0):
        raise t.err("denominator", f"servo must be stable (all poles with real part < 0), poles {servo.poles()}")
    if not 0.5 <= servo.dc_gain <= 2.0:
        raise t.err("numerator", f"DC gain numerator[-1]/denominator[-1] must be in [0.5, 2], got {servo.dc_gain:g}")
    return servo


def _load_tilt(data: Any, where: str, file: str, thrust_axis: np.ndarray,
               servos: dict[str, ServoModel]) -> TiltSpec:
    t = TomlTable(data, where, file, AirframeError)
    axis = _unit_vector(t, "axis")
    dot = float(axis @ thrust_axis)
    if abs(dot) > UNIT_TOL:
        raise t.err("axis", f"must be perpendicular to the rotor's thrust_axis (|dot| <= {UNIT_TOL:g}, "
                             f"got {dot:.3g}): the vertical/lateral force decomposition of (1.61) needs it")
    axis = axis - dot * thrust_axis              # remove the written round-off exactly
    axis /= np.linalg.norm(axis)
    # the limits must contain 0 (the rotor's nominal, hover-capable direction)
    lo = t.number("min_deg", "deg", -90.0, 0.0)
    hi = t.number("max_deg", "deg", 0.0, 90.0)
    if hi <= lo:
        raise t.err("max_deg", f"must exceed min_deg = {lo:g} deg")
    servo_name = t.string("servo")
    if servo_name not in servos:
        raise t.err("servo", f"unknown servo {servo_name!r}; defined: {', '.join(sorted(servos)) or 'none'}")
    t.done()
    return TiltSpec(axis=_frozen_array(axis, (3,)), min_rad=math.radians(lo), max_rad=math.radians(hi),
                    servo=servos[servo_name])


def _load_rotor(i: int, data: Any, file: str, motors: dict[str, MotorModel],
                servos: dict[str, ServoModel]) -> RotorGroup:
    where = f"rotors[{i}]"
    t = TomlTable(data, where, file, AirframeError)
    name = t.string("name")
    if not name.strip():
        raise t.err("name", "must be a non-empty name")
    position = t.vector("position_m", 3, "m", -20.0, 20.0)
    thrust_axis = _unit_vector(t, "thrust_axis")
    spin = t.string("spin", ("cw", "ccw"))
    kt = t.number("thrust_coef_n_s2", "N/(rad/s)^2", 0.0, 1.0, lo_open=True)
    kq = t.number("drag_coef_n_m_s2", "N*m/(rad/s)^2", 0.0, 1.0)
    prop_inertia = t.number("prop_inertia_kg_m2", "kg*m^2", 0.0, 1.0)
    motor_name = t.string("motor")
    if motor_name not in motors:
        raise t.err("motor", f"unknown motor {motor_name!r}; defined: {', '.join(sorted(motors)) or 'none'}")
    motor = motors[motor_name]
    hover = t.number("hover_speed_rad_s", "rad/s", motor.speed_min_rad_s, motor.speed_max_rad_s,
                     required=False)
    tilt_data = t.table("tilt", required=False)
    tilt = None if tilt_data is None else _load_tilt(tilt_data, f"{where}.tilt", file, thrust_axis, servos)
    aero_data = t.table("aero", required=False)
    aero = RotorAero() if aero_data is None else _load_rotor_aero(aero_data, f"{where}.aero", file)
    t.done()
    return RotorGroup(name=name, position_m=_frozen_array(position, (3,)),
                      thrust_axis=_frozen_array(thrust_axis, (3,)), spin=+1 if spin == "cw" else -1,
                      thrust_coef_n_s2=kt, drag_coef_n_m_s2=kq, prop_inertia_kg_m2=prop_inertia,
                      motor=motor, tilt=tilt, hover_speed_rad_s=hover, aero=aero)


#: ``[rotors.aero]`` keys: (unit, the largest value); each optional, 0 when absent
ROTOR_AERO_KEYS = {"rotor_drag_kg_rad": ("kg/rad", 1.0), "induced_inflow_kg_rad": ("kg/rad", 1.0),
                   "translational_lift_kg_m": ("kg/m", 10.0), "flapping_kg_m_rad": ("kg*m/rad", 1.0),
                   "radius_m": ("m", 5.0)}


def _load_rotor_aero(data: Any, where: str, file: str) -> RotorAero:
    """A rotor's ``aero`` table: each coefficient optional (0), non-negative except the flapping
    one (its sign is RotorPy's convention: ``sim.dynamics``)."""
    t = TomlTable(data, where, file, AirframeError)
    values = {}
    for key, (unit, hi) in ROTOR_AERO_KEYS.items():
        lo = -hi if key == "flapping_kg_m_rad" else 0.0
        v = t.number(key, unit, lo, hi, required=False)
        values[key] = 0.0 if v is None else v
    t.done()
    return RotorAero(**values)


def _load_aero(data: Any, file: str, rotors) -> AeroSpec:
    """The ``[aero]`` table: parasitic drag per body axis (N s^2/m^2, optional), ground effect
    (optional, false; true needs every rotor's ``aero.radius_m``)."""
    t = TomlTable(data, "aero", file, AirframeError)
    drag = (t.vector("parasitic_drag_n_s2_m2", 3, "N*s^2/m^2", 0.0, 100.0) if t.has("parasitic_drag_n_s2_m2")
            else np.zeros(3))
    ground = t.boolean("ground_effect") if t.has("ground_effect") else False
    if ground:
        missing = [r.name for r in rotors if r.aero.radius_m <= 0.0]
        if missing:
            raise t.err("ground_effect", f"needs each rotor's aero.radius_m (the propeller radius): missing "
                                         f"for {', '.join(missing)}")
    t.done()
    return AeroSpec(parasitic_drag_n_s2_m2=_frozen_array(drag, (3,)), ground_effect=ground)


#: unit suffixes of the ``[battery]`` keys and their likely mistakes, longest first (for the hint
#: "did you mean 'capacity_ah'?" when a file writes ``capacity_mah``)
_BATTERY_SUFFIXES = ("_mw_per_rad_s", "_w_per_rad_s", "_mohm", "_ohm", "_mah", "_ah", "_wh", "_mv", "_kw", "_mw",
                     "_pct", "_v", "_w")


def _battery_stem(key: str) -> str:
    for suffix in _BATTERY_SUFFIXES:
        if key.endswith(suffix):
            return key[: -len(suffix)]
    return key


def _load_battery(data: Any, file: str) -> BatterySpec:
    """The ``[battery]`` table: every key of :data:`BATTERY_RANGES` required, nothing else."""
    t = TomlTable(data, "battery", file, AirframeError)
    for key in t.data:      # a unit mistake first: ``capacity_mah`` instead of ``capacity_ah`` is not "missing"
        known = next((k for k in BATTERY_RANGES if k != key and _battery_stem(k) == _battery_stem(key)), None)
        if key not in BATTERY_RANGES and known is not None:
            raise t.err(key, f"unknown key (did you mean '{known}'? units are fixed by the key name); "
                             f"allowed here: {', '.join(sorted(BATTERY_RANGES))}")
    cells = t._get("cells", True, f"an integer in {_fmt_battery_range('cells')}")
    _, lo, hi, _, _ = BATTERY_RANGES["cells"]
    if isinstance(cells, bool) or not isinstance(cells, int) or not lo <= cells <= hi:
        raise t.err("cells", f"must be an integer in {_fmt_battery_range('cells')}, got {cells!r}")
    values = {key: t.number(key, unit, lo, hi, lo_open, hi_open)
              for key, (unit, lo, hi, lo_open, hi_open) in BATTERY_RANGES.items() if key != "cells"}
    if values["cell_empty_v"] >= values["cell_full_v"]:
        raise t.err("cell_empty_v", f"must be below cell_full_v = {values['cell_full_v']:g} V, "
                                     f"got {values['cell_empty_v']:g} V")
    t.done()
    return BatterySpec(cells=cells, **values)


#: the ``[allocation]`` table's words for the strategies (``autopilot.allocation``'s numbers)
ALLOCATION_METHODS = {"pseudo-inverse": 0, "desaturation": 1}
NULL_OBJECTIVES = {"none": 0, "power": 1, "tilt-limits": 2}


def _load_allocation(data: Any, file: str) -> dict[str, float]:
    """The ``[allocation]`` table (every key optional) as AllocationConfig fields."""
    t = TomlTable(data, "allocation", file, AirframeError)
    out: dict[str, float] = {}
    method = t.string("method", tuple(ALLOCATION_METHODS), required=False)
    if method is not None:
        out["method"] = ALLOCATION_METHODS[method]
    weight = t.number("lateral_weight", "", 1e-3, 1e3, required=False)
    if weight is not None:
        out["lateral_weight"] = weight
    if "energy_weight" in t.data:
        out["energy_weight"] = int(t.boolean("energy_weight"))
    null = t.string("null_objective", tuple(NULL_OBJECTIVES), required=False)
    if null is not None:
        out["null_objective"] = NULL_OBJECTIVES[null]
    t.done()
    return out


def parse_airframe(data: dict[str, Any], file: str) -> Airframe:
    """Validate a parsed TOML document and build the :class:`Airframe` (no I/O)."""
    top = TomlTable(data, "", file, AirframeError)
    name = top.string("name")
    description = top.string("description")
    body = TomlTable(top.table("body"), "body", file, AirframeError)
    mass = body.number("mass_kg", "kg", 0.0, 1000.0, lo_open=True)
    inertia = body.matrix3("inertia_kg_m2", "kg*m^2", -100.0, 100.0)
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
        raise body.err("inertia_kg_m2", "must be symmetric")
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] < 1e-8:
        raise body.err("inertia_kg_m2", f"must be positive definite with principal moments >= 1e-8 "
                                         f"kg*m^2, eigenvalues {eig}")
    # No triangle-inequality check: the thesis' Table 1.3 (0.0074, 0.0074, 0.05) violates it
    # (I_xx + I_yy < I_zz, physically impossible for a rigid body) and is the seed's data.
    damping = body.vector("rate_damping_n_m_s", 3, "N*m*s", -100.0, 0.0)
    gravity = body.number("gravity_m_s2", "m/s^2", 0.0, 30.0, lo_open=True)
    gyroscopic = body.boolean("gyroscopic")
    rotor_reaction = body.boolean("rotor_reaction")
    body.done()

    motors_t = TomlTable(top.table("motors"), "motors", file, AirframeError)
    motors = {k: _load_motor(k, motors_t._get(k), file) for k in list(motors_t.data)}
    servos_t = TomlTable(top.table("servos", required=False) or {}, "servos", file, AirframeError)
    servos = {k: _load_servo(k, servos_t._get(k), file) for k in list(servos_t.data)}

    rotors_data = top._get("rotors", True, "an array of tables [[rotors]]")
    if not isinstance(rotors_data, list) or not rotors_data:
        raise top.err("rotors", "must be a non-empty array of tables ([[rotors]])")
    rotors = tuple(_load_rotor(i, d, file, motors, servos) for i, d in enumerate(rotors_data))
    names = [r.name for r in rotors]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise top.err("rotors", f"rotor names must be unique, repeated: {', '.join(dupes)}")
    battery_data = top.table("battery", required=False)
    battery = BatterySpec() if battery_data is None else _load_battery(battery_data, file)
    alloc_data = top.table("allocation", required=False)
    allocation = {} if alloc_data is None else _load_allocation(alloc_data, file)
    aero_data = top.table("aero", required=False)
    aero = AeroSpec() if aero_data is None else _load_aero(aero_data, file, rotors)
    top.done()
    for kind, defined, used in (("motors", motors, {r.motor.name for r in rotors}),
                                ("servos", servos, {r.tilt.servo.name for r in rotors if r.tilt})):
        unused = sorted(set(defined) - used)
        if unused:
            raise AirframeError(f"{file}: key '{kind}.{unused[0]}': defined but used by no rotor "
                                f"(remove it or reference it)")
    return Airframe(name=name, description=description, source=file, mass_kg=mass,
                    inertia_kg_m2=_frozen_array(inertia, (3, 3)),
                    rate_damping_n_m_s=_frozen_array(damping, (3,)), gravity_m_s2=gravity,
                    gyroscopic=gyroscopic, rotor_reaction=rotor_reaction, rotors=rotors, motors=motors, servos=servos,
                    battery=battery, allocation=allocation, aero=aero)


def list_airframes() -> list[str]:
    """Names of the airframes shipped in ``params/airframes``."""
    return sorted(p.stem for p in AIRFRAME_DIR.glob("*.toml"))


def load_airframe(name_or_path: str | Path) -> Airframe:
    """Load a shipped airframe by name (``"tiltarm"``) or any airframe file by path.

    Raises :class:`AirframeError` for an unknown name, an unreadable or malformed file, and for
    every schema violation (the message names the file and the key).
    """
    text = str(name_or_path)
    if text.lower().endswith(".toml") or "/" in text or "\\" in text:
        path = Path(text)
    else:
        path = AIRFRAME_DIR / f"{text}.toml"
        if not path.is_file():
            raise AirframeError(f"unknown airframe {text!r}; known airframes: {', '.join(list_airframes())}")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise AirframeError(f"{path}: cannot read airframe file: {exc.strerror}") from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise AirframeError(f"{path}: not a valid TOML file: {exc}") from exc
    return parse_airframe(data, str(path))
