"""The flight pack, fed by the electrical power the actuators draw (pure: no files, sockets, clocks).

Power (W), from the physics' own actuator states:

- rotor ``i`` absorbs the shaft power of its drag torque, ``P_i = Kq_i |Omega_i|^3``: the
  counter-rotating torque ``-Kq Omega_i |Omega_i|`` of thesis (1.51) times the speed. The power
  that spins a rotor up (``I_P Omega dOmega/dt``) and the motor's copper and iron losses beyond a
  constant efficiency are not modelled;
- the pack supplies ``sum_i P_i / eta`` (``eta`` = ``BatterySpec.motor_efficiency``, ESC +
  motor) plus each tilt servo's ``servo_power_w + servo_slope_w_per_rad_s * |tilt rate|`` plus
  the constant ``avionics_power_w`` (:func:`electrical_power_w`).

The pack (:class:`Battery`): ``cells`` LiPo cells in series, the open-circuit voltage of a cell
a typical LiPo resting curve against the state of charge (steep below 10 %, a plateau around
3.7-3.85 V, rising to full; :data:`OCV_SOC` / :data:`OCV_SHAPE`, piecewise linear, strictly
increasing, hence invertible) scaled to ``[cell_empty_v, cell_full_v]``, and one series
resistance ``R``. A load of ``P`` watts draws the current that solves ``P = (V_oc - I R) I``
(the smaller root, the stable operating point); beyond ``V_oc^2 / (4 R)`` no current delivers
``P``: the pack then sits at its maximum-power point ``I = V_oc / (2 R)`` and flags
:attr:`Battery.overloaded`. Charge is Coulomb-counted, explicit Euler on the step's current.
At 0 % the state of charge floors and the pack keeps delivering at the empty voltage minus sag
(:attr:`Battery.depleted` says so; ``consumed_ah`` keeps counting past the capacity): what the
vehicle does about an empty pack is the flight stack's business, not the physics'.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from params.airframe import Airframe, BatterySpec
from params.errors import BadInput

#: public names only the tests use: the pack's curve inverted and integrated, to check the model
#: (docs/architecture.md §4)
DIAGNOSTICS = ("remaining_from_cell_v", "stored_energy_wh")
#: state of charge (fraction of capacity) at the nodes of the open-circuit curve
OCV_SOC: tuple[float, ...] = (0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.0)
#: a typical LiPo cell's resting voltage at those nodes (V), from 3.27 V empty to 4.20 V full
_TYPICAL_CELL_V = (3.27, 3.61, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.95, 4.02, 4.11, 4.20)
#: the same curve normalised to [0, 1]: cell V_oc = cell_empty_v + (cell_full_v - cell_empty_v) * shape
OCV_SHAPE: tuple[float, ...] = tuple((v - _TYPICAL_CELL_V[0]) / (_TYPICAL_CELL_V[-1] - _TYPICAL_CELL_V[0])
                                     for v in _TYPICAL_CELL_V)
#: integral of the shape from 0 to each node (exact for the piecewise-linear curve)
_SHAPE_INTEGRAL = tuple(sum(0.5 * (OCV_SHAPE[k] + OCV_SHAPE[k + 1]) * (OCV_SOC[k + 1] - OCV_SOC[k])
                            for k in range(j)) for j in range(len(OCV_SOC)))


def _shape(soc: float) -> float:
    """The normalised open-circuit curve at ``soc`` in [0, 1] (piecewise linear)."""
    k = min(bisect.bisect_right(OCV_SOC, soc), len(OCV_SOC) - 1) - 1
    k = max(k, 0)
    s0, s1 = OCV_SOC[k], OCV_SOC[k + 1]
    return OCV_SHAPE[k] + (OCV_SHAPE[k + 1] - OCV_SHAPE[k]) * (soc - s0) / (s1 - s0)


def _check_fraction(name: str, x: float) -> float:
    x = float(x)
    if not 0.0 <= x <= 1.0:          # also refuses NaN
        raise ValueError(f"{name} must be a fraction in [0, 1], got {x!r}")
    return x


def cell_open_circuit_v(spec: BatterySpec, remaining: float) -> float:
    """Resting voltage of one cell (V) at the state of charge ``remaining`` in [0, 1]."""
    soc = _check_fraction("remaining", remaining)
    return spec.cell_empty_v + (spec.cell_full_v - spec.cell_empty_v) * _shape(soc)


def remaining_from_cell_v(spec: BatterySpec, cell_v: float) -> float:
    """Inverse of :func:`cell_open_circuit_v`: the state of charge (0..1) at a resting cell
    voltage (V), clamped to 0 below ``cell_empty_v`` and to 1 above ``cell_full_v``."""
    if math.isnan(cell_v):
        raise ValueError("cell_v must be a voltage in V, got nan")
    y = (cell_v - spec.cell_empty_v) / (spec.cell_full_v - spec.cell_empty_v)
    if y <= 0.0:
        return 0.0
    if y >= 1.0:
        return 1.0
    k = bisect.bisect_right(OCV_SHAPE, y) - 1
    y0, y1 = OCV_SHAPE[k], OCV_SHAPE[k + 1]
    return OCV_SOC[k] + (OCV_SOC[k + 1] - OCV_SOC[k]) * (y - y0) / (y1 - y0)


def stored_energy_wh(spec: BatterySpec, remaining: float = 1.0, capacity_ah: float | None = None) -> float:
    """Open-circuit energy (Wh) between 0 % and ``remaining``: ``capacity * integral V_oc dsoc``,
    exact for the piecewise-linear curve. What a load would get from the pack with ``R = 0``."""
    soc = _check_fraction("remaining", remaining)
    cap = spec.capacity_ah if capacity_ah is None else capacity_ah
    k = max(min(bisect.bisect_right(OCV_SOC, soc), len(OCV_SOC) - 1) - 1, 0)
    shape_int = _SHAPE_INTEGRAL[k] + 0.5 * (OCV_SHAPE[k] + _shape(soc)) * (soc - OCV_SOC[k])
    return cap * spec.cells * (spec.cell_empty_v * soc + (spec.cell_full_v - spec.cell_empty_v) * shape_int)


def rotor_shaft_power_w(airframe: Airframe, rotor_speed_rad_s: Sequence[float] | np.ndarray) -> np.ndarray:
    """Aerodynamic (shaft) power of each rotor (W), ``Kq_i |Omega_i|^3``: the drag torque
    magnitude ``Kq Omega^2`` of thesis (1.51) times ``|Omega|``; speeds in rad/s, file order."""
    w = np.asarray(rotor_speed_rad_s, dtype=float)
    if w.shape != (airframe.n_rotors,):
        raise ValueError(f"rotor_speed_rad_s must hold {airframe.n_rotors} speeds (rad/s), got shape {w.shape}")
    kq = np.array([r.drag_coef_n_m_s2 for r in airframe.rotors])
    return kq * np.abs(w) ** 3


def electrical_power_w(spec: BatterySpec, airframe: Airframe, rotor_speed_rad_s: Sequence[float] | np.ndarray,
                       tilt_rate_rad_s: Sequence[float] | np.ndarray) -> float:
    """Power drawn from the pack (W): ``sum_i Kq_i |Omega_i|^3 / eta`` + each tilt servo's
    ``servo_power_w + servo_slope_w_per_rad_s |tilt rate|`` + ``avionics_power_w``
    (:class:`PowerModel`, which the world keeps for its sensor-rate loop).

    ``rotor_speed_rad_s``: one speed per rotor (rad/s, file order); ``tilt_rate_rad_s``: one
    servo output rate per tilting rotor (rad/s, the order of ``airframe.tilting_rotors``).
    """
    return PowerModel(spec, airframe)(rotor_speed_rad_s, tilt_rate_rad_s)


class PowerModel:
    """:func:`electrical_power_w` of one pack and airframe, its constants read once: a call on
    plain floats allocates nothing (the world calls it at the sensor rate)."""

    __slots__ = ("kq", "n_tilts", "eta", "servos_w", "slope", "avionics_w")

    def __init__(self, spec: BatterySpec, airframe: Airframe):
        self.kq = [r.drag_coef_n_m_s2 for r in airframe.rotors]
        self.n_tilts = airframe.n_tilts
        self.eta = spec.motor_efficiency
        self.servos_w = spec.servo_power_w * airframe.n_tilts
        self.slope = spec.servo_slope_w_per_rad_s
        self.avionics_w = spec.avionics_power_w

    def __call__(self, rotor_speed_rad_s, tilt_rate_rad_s) -> float:
        if len(rotor_speed_rad_s) != len(self.kq):
            raise ValueError(f"rotor_speed_rad_s must hold {len(self.kq)} speeds (rad/s), got {len(rotor_speed_rad_s)}")
        if len(tilt_rate_rad_s) != self.n_tilts:
            raise ValueError(f"tilt_rate_rad_s must hold {self.n_tilts} rates (rad/s), got {len(tilt_rate_rad_s)}")
        shaft = 0.0
        for kq, w in zip(self.kq, rotor_speed_rad_s):
            a = abs(float(w))
            shaft += kq * a * a * a
        slew = 0.0
        for rate in tilt_rate_rad_s:
            slew += abs(float(rate))
        total = shaft / self.eta + self.servos_w + self.slope * slew + self.avionics_w
        if not math.isfinite(total):
            raise ValueError(f"electrical power is not finite ({total!r} W): a rotor speed or tilt rate is NaN/inf")
        return total


class Battery:
    """A LiPo pack under a power load: open-circuit curve, series resistance, Coulomb counting.

    ``Battery(spec)`` starts full; ``capacity_ah`` overrides the spec's capacity (a test drains
    ``Battery(spec, capacity_ah=0.01)`` in seconds) and ``remaining`` (0..1) the start charge.
    Call :meth:`step` once per physics step with the power the load draws over it; read the
    rest from the properties. Before any step the pack is at rest (no current, terminal =
    open-circuit voltage).
    """

    __slots__ = ("spec", "_cap_as", "_soc", "_v_empty", "_v_span", "_r", "_current", "_voltage", "_power",
                 "_consumed_as", "_energy_j", "_overloaded")

    def __init__(self, spec: BatterySpec, *, capacity_ah: float | None = None, remaining: float = 1.0):
        if not isinstance(spec, BatterySpec):
            raise TypeError(f"spec must be a params.airframe.BatterySpec, got {type(spec).__name__}")
        cap = spec.capacity_ah if capacity_ah is None else float(capacity_ah)
        if not (math.isfinite(cap) and cap > 0.0):
            raise BadInput(f"capacity_ah must be a finite capacity > 0 Ah, got {capacity_ah!r}")
        self.spec = spec
        self._cap_as = cap * 3600.0
        self._soc = _check_fraction("remaining", remaining)
        self._v_empty = spec.cells * spec.cell_empty_v
        self._v_span = spec.cells * (spec.cell_full_v - spec.cell_empty_v)
        self._r = spec.internal_resistance_ohm
        self._current = 0.0
        self._power = 0.0
        self._voltage = self.open_circuit_voltage_v
        self._consumed_as = 0.0
        self._energy_j = 0.0
        self._overloaded = False

    def step(self, dt_s: float, power_w: float) -> None:
        """Deliver ``power_w`` (W, >= 0) for ``dt_s`` (s, >= 0). The current and the terminal
        voltage are those at the start-of-step charge; then the charge drops by ``I dt``.
        NaN/inf or negative arguments raise ``ValueError`` and change nothing."""
        if not 0.0 <= dt_s < math.inf:
            raise ValueError(f"dt_s must be a finite time step >= 0 s, got {dt_s!r}")
        if not 0.0 <= power_w < math.inf:
            raise ValueError(f"power_w must be a finite power >= 0 W (no regeneration modelled), got {power_w!r}")
        v_oc = self._v_empty + self._v_span * _shape(self._soc)
        r = self._r
        disc = v_oc * v_oc - 4.0 * r * power_w
        if disc >= 0.0:
            current = 2.0 * power_w / (v_oc + math.sqrt(disc))      # the smaller root, no cancellation
            self._overloaded = False
        else:
            current = v_oc / (2.0 * r)                                # maximum-power point
            self._overloaded = True
        voltage = v_oc - current * r
        self._current = current
        self._voltage = voltage
        self._power = voltage * current
        charge = current * dt_s
        self._consumed_as += charge
        self._energy_j += voltage * charge
        self._soc = max(0.0, self._soc - charge / self._cap_as)

    @property
    def capacity_ah(self) -> float:
        """Capacity of this pack (Ah): the spec's unless overridden."""
        return self._cap_as / 3600.0

    @property
    def open_circuit_voltage_v(self) -> float:
        """Pack resting voltage at the present charge (V)."""
        return self._v_empty + self._v_span * _shape(self._soc)

    @property
    def voltage_v(self) -> float:
        """Terminal voltage under the last step's load, ``V_oc - I R`` (V)."""
        return self._voltage

    @property
    def current_a(self) -> float:
        """Current of the last step (A)."""
        return self._current

    @property
    def power_w(self) -> float:
        """Power delivered in the last step (W): the demand, or ``V_oc^2 / (4 R)`` if overloaded."""
        return self._power

    @property
    def max_power_w(self) -> float:
        """Most the pack can deliver at the present charge, ``V_oc^2 / (4 R)`` (W; inf if R = 0)."""
        v_oc = self.open_circuit_voltage_v
        return math.inf if self._r == 0.0 else v_oc * v_oc / (4.0 * self._r)

    @property
    def overloaded(self) -> bool:
        """The last step asked for more than :attr:`max_power_w` (it got the maximum)."""
        return self._overloaded

    @property
    def consumed_ah(self) -> float:
        """Charge drawn since construction (Ah); keeps counting past an empty pack."""
        return self._consumed_as / 3600.0

    @property
    def consumed_mah(self) -> float:
        """Charge drawn since construction (mAh)."""
        return self._consumed_as / 3.6

    @property
    def remaining(self) -> float:
        """State of charge, fraction of the capacity in [0, 1]."""
        return self._soc

    @property
    def depleted(self) -> bool:
        """The charge is at 0 % (the pack still delivers, at the empty voltage minus sag)."""
        return self._soc == 0.0

    @property
    def energy_wh_used(self) -> float:
        """Energy delivered at the terminals since construction, ``integral V I dt`` (Wh)."""
        return self._energy_j / 3600.0
