"""The world: the truth, its actuators and their faults, the wind, the disturbances, the battery
and the sensors behind one pure step, the physics' mirror of ``autopilot.core.FlightCore``.

No sockets, files or clocks: time is the sample index k (t_k = k / ``sample_rate_hz``). The
SITL's physics process (``sim.app``) is its UDP shell; the campaigns' lockstep
(``sim.campaign.flight``) and the in-process flights (``sim.inprocess.harness``) fly the same
object, so the three loops are equal by construction. One sample period:

1. :meth:`World.measure` (at t_k): what the sensors read of the state x_k -- the position source
   every ``position_every`` samples, a GNSS fix when one is due, the IMU every sample (in the
   seeded draws' order: position, GNSS, IMU). The IMU's specific force is the derivative at x_k
   under the input flown over the period that ends at t_k (its commands, external force and
   faults: the left limit at t_k of a zero-order hold), formed in the sensors' compiled call.
2. :meth:`World.fly` (commands for the period from t_k): the wind sample of the period, the
   external force and torque at t_k (the disturbance schedule plus the drag of the air-relative
   velocity at x_k), the faulty actuators' input (``sim.faults``), then the RK4 substeps to
   t_{k+1} (``physics_rate_hz``); the battery's drain over the period is due once the next sample
   is measured (:meth:`World.settle`, so the SITL can run it while the flight stack steps).

Models, one of each (docs/architecture.md §3): the wind is ``sim.wind.Wind`` (a mean plus Dryden gusts; a
campaign's constant wind is its mean with no gust) acting through the quadratic drag
``sim.wind.drag_force_ned``; a calm world (no mean, no gust) has no drag at all (the thesis'
model, and the calm logs bit for bit). A truth with aerodynamics (``[aero]`` in its airframe
file, ``sim.dynamics``) feels the air through them instead: the period's wind goes into the
input, the kernel forms the airspeed, and the world's own drag is not added (no double count).
The disturbance is :class:`StepDisturbance`: a constant
force (world NED) from one time and a constant torque (body FRD) from another (thesis §4.3's
schedule is one; a campaign's ``force_n``/``torque_n_m`` another).

This module imports from the flight stack nothing (the physics' rule); :class:`WorldConfig` is
the typed, validated configuration the SITL's physics process is built from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from autopilot.geodesy import ORIGIN
from params import Airframe, load_airframe
from params.errors import BadInput, InternalError
from params.faults import ActuatorFault, check_faults
from params.flightfile import is_number
from sim.battery import Battery, PowerModel
from sim.dynamics import advance, f, integrate
from sim.faults import PlantFaults
from sim.gnss import Gnss, GnssFix, GnssSpec, check_home
from sim.model import (BASE, SV_HOLD, PlantParams, StateView, initial_state, pack_params, set_commands,
                       set_external, set_wind)
from sim.sensors import NoiseSpec, Sensors
from sim.trim import hover_trim
from sim.wind import DEFAULT_DRAG_COEF_N_S2_M2, Wind, WindSpec, drag_force_ned

POSITION_SOURCES = ("mocap", "gps", "both")
BATTERY_RATE_HZ = 10.0        #: BATTERY_STATUS to the flight stack (PX4's battery_status rate)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


@dataclass(frozen=True, eq=False)
class StepDisturbance:
    """The one disturbance model: ``force_ned`` (N, world) from ``force_from_s`` on and
    ``torque_frd`` (N m, body) from ``torque_from_s`` on; ``disturbance(t)`` gives (force, torque)."""

    force_ned: np.ndarray = field(default_factory=lambda: _ZERO3)
    force_from_s: float = 0.0
    torque_frd: np.ndarray = field(default_factory=lambda: _ZERO3)
    torque_from_s: float = 0.0

    def __post_init__(self):
        for name in ("force_ned", "torque_frd"):
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"disturbance {name} must be 3 finite numbers, got {getattr(self, name)!r}")
            v.flags.writeable = False
            object.__setattr__(self, name, v)
        for name in ("force_from_s", "torque_from_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"disturbance {name} must be finite")

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return (self.force_ned if t >= self.force_from_s else _ZERO3,
                self.torque_frd if t >= self.torque_from_s else _ZERO3)

    @property
    def active(self) -> bool:
        return bool(np.any(self.force_ned) or np.any(self.torque_frd))


#: thesis §4.3: F = [1, 1, 0] N (world) from 30 s, tau = [0, 0.1, 0] N m (body) from 60 s
THESIS_DISTURBANCE = StepDisturbance((1.0, 1.0, 0.0), 30.0, (0.0, 0.1, 0.0), 60.0)
#: the named schedules (``python -m sim --disturbance NAME``, the ``disturbance`` scenario)
DISTURBANCES: dict[str, StepDisturbance] = {"disturbance": THESIS_DISTURBANCE}


class Measurement(NamedTuple):
    """What the sensors read at one sample (``None``: not due at this sample)."""

    k: int
    t_us: int
    position: tuple[np.ndarray, np.ndarray] | None   #: the position source: (position NED m, velocity NED m/s)
    gnss: GnssFix | None                              #: a GNSS fix
    #: the IMU: true specific force [0:3] (body FRD), accelerometer [3:6], gyro [6:9],
    #: magnetometer [9:12], barometric altitude [12] (``sim.sensors.Sensors.measure_plant``)
    imu: np.ndarray | None
    battery: bool                                     #: a battery report is due


def start_state(p: PlantParams, position=(0.0, 0.0, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0), airborne: bool = False):
    """(x0, throttle %, tilt rad, armed): on the ground with the motors stopped, or (``airborne``)
    in the air at the truth's own hover trim (``sim.trim``), holding the trim."""
    q = np.asarray(quaternion, dtype=float)
    if airborne:
        trim = hover_trim(p)
        return trim.state(p, position=position, quaternion=q), trim.throttle_pct, trim.tilt_rad, True
    return initial_state(p, position=position, quaternion=q), np.zeros(p.n_rotors), np.zeros(p.n_tilts), False


class World:
    """One vehicle's world, stepped once per sample (see the module docstring).

    ``p``: the truth's packed parameters; ``x0``: its start state; ``start``: the (throttle %,
    tilt rad, armed) flown until the first :meth:`fly`; ``sample_rate_hz`` a whole divisor of
    ``physics_rate_hz``. Optional models: ``disturbance`` (a :class:`StepDisturbance`), ``wind``
    (a ``sim.wind.Wind``; its drag coefficient ``drag_coef`` N s^2/m^2), ``faults`` (actuator
    faults of the truth from their times on), ``sensors`` (``sim.sensors.Sensors``; None: the
    loop reads the truth), ``position_every`` (samples between two position-source readings; 0:
    none), ``gnss`` (``sim.gnss.Gnss``), ``battery`` (``sim.battery.Battery``; its report every
    ``battery_every`` samples)."""

    def __init__(self, p: PlantParams, x0: np.ndarray, start, sample_rate_hz: float, physics_rate_hz: float = 1000.0,
                 *, disturbance=None, wind: Wind | None = None,
                 drag_coef=DEFAULT_DRAG_COEF_N_S2_M2, faults: Sequence[ActuatorFault] = (),
                 sensors: Sensors | None = None, position_every: int = 0, gnss: Gnss | None = None,
                 battery: Battery | None = None, battery_every: int = 1):
        self.p = p
        self.af = p.airframe
        self.sub = whole_ratio(physics_rate_hz, sample_rate_hz, "physics", "sample")
        self.dt = 1.0 / physics_rate_hz
        self.period_us = int(round(1e6 / sample_rate_hz))
        self.period_s = self.period_us * 1e-6
        self.x = np.array(x0, dtype=float)
        thr, tilt, armed = start
        #: the commands flown from the last :meth:`fly` (throttles % then tilts rad, as given: before any fault)
        self.commands = np.concatenate([np.asarray(thr, float), np.asarray(tilt, float)]).tolist()
        self.u = np.zeros(p.n_input)              #: the input flown over the last period (faults applied)
        set_commands(p, self.u, self.commands, armed)
        self.armed = bool(armed)
        quiet = isinstance(disturbance, StepDisturbance) and not disturbance.active
        self.disturbance = None if quiet else disturbance      #: t -> (force NED, torque FRD), or None
        self.wind = wind
        self.drag_coef = drag_coef
        # a calm world keeps the thesis' drag-free model (and its logs bit for bit); the drag acts
        # once a wind is set, at start or later (set_wind_mean)
        self.wind_on = wind is not None and (bool(np.any(wind.mean)) or wind.spec.gust_sigma_m_s > 0.0)
        self.air: np.ndarray | None = None        #: the wind sample of the last period (None: calm)
        #: the truth has aerodynamics (``Airframe.aero_active``): the wind acts through them, in the
        #: kernel, and the world's own quadratic drag (``drag_coef``) is not added
        self.aero = p.airframe.aero_active
        self.faults = PlantFaults(p, faults)
        self.p_now = p                            #: the plant flown (faults' columns)
        self.sensors = sensors
        self.position_every = int(position_every)
        self.gnss = gnss
        self.battery = battery
        self.battery_every = int(battery_every)
        self._drain_due = False
        self._tilt_rows, self._tilt_lo, self._tilt_hi = _servo_outputs(p)
        self._tilt_terms = _single_terms(self._tilt_rows, self._tilt_lo, self._tilt_hi)
        self._power = None if battery is None else PowerModel(self.af.battery, self.af)
        self._tilt_prev = StateView(p, self.x).tilt.tolist()
        self._no_record = np.empty((0, p.n_state))      #: what :meth:`fly` returns without a record
        self._no_record.flags.writeable = False
        self.k = 0

    # -- time ----------------------------------------------------------------------------------
    @property
    def t_us(self) -> int:
        return self.k * self.period_us

    @property
    def t(self) -> float:
        return self.k * self.period_us * 1e-6

    # -- the step --------------------------------------------------------------------------------
    def measure(self, rng: np.random.Generator | None = None) -> Measurement:
        """The sensors' readings at t_k (see the module docstring). ``rng`` replaces the seeded
        generators for this call only (a warm-up must not consume the seeded draws)."""
        k, x = self.k, self.x
        t = k * self.period_us * 1e-6
        bat = self.battery is not None and k % self.battery_every == 0
        if bat and self._drain_due:
            self.settle()                     # this sample reports the battery
        sensors, gnss = self.sensors, self.gnss
        if rng is not None:
            sensors = None if sensors is None else Sensors(sensors.spec, rng, sensors.g)
            gnss = None if gnss is None else Gnss(gnss.spec, rng, gnss.home)
        pos = fix = imu = None
        if sensors is not None:
            if self.position_every and k % self.position_every == 0:
                pos = sensors.position(x)
            if gnss is not None and gnss.due(t):
                fix = gnss.fix(t, x)
            imu = sensors.measure_plant(x, self.u, self.p_now)
        elif gnss is not None and gnss.due(t):
            fix = gnss.fix(t, x)
        return Measurement(k, k * self.period_us, pos, fix, imu, bat)

    def derivative(self) -> np.ndarray:
        """dx/dt at x_k under the input flown over the last period (the true accelerations)."""
        return f(self.t, self.x, self.u, self.p_now)

    def fly(self, commands, armed: bool, record: bool = False) -> np.ndarray:
        """Fly ``commands`` (the throttles % then the tilt commands rad, one sequence) from t_k to
        t_{k+1}; returns the physics-rate states of the period when ``record`` (else empty)."""
        p, u = self.p, self.u
        # the commands into the input in place (the external part is written below whenever it acts,
        # else it stays zero; a fault rewrites what it changes of the commands, from these, each period)
        set_commands(p, u, commands, armed)
        self.commands = commands
        self.armed = bool(armed)
        t = self.k * self.period_us * 1e-6
        if self.wind_on:
            self.air = self.wind.step()
            if self.aero:
                set_wind(p, u, self.air)          # felt through the airframe's aerodynamics (sim.dynamics)
        if self.disturbance is not None or (self.air is not None and not self.aero):
            set_external(p, u, *self.external(t))
        if self.faults.any:
            self.p_now = self.faults.apply(t, u, self.period_s)
        if record:
            self.x, hist = integrate(self.x, u, self.dt, self.sub, self.p_now, True, True)
        else:
            self.x, hist = advance(self.x, u, self.dt, self.sub, self.p_now), self._no_record
        self._drain_due = self.battery is not None
        self.k += 1
        return hist

    def external(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The external force (world NED) and torque (body FRD) over the period from ``t``: the
        disturbance plus the drag of the air-relative velocity at x_k (the period's wind sample)."""
        force, torque = self.disturbance(t) if self.disturbance is not None else (_ZERO3, _ZERO3)
        if self.air is not None and not self.aero:
            force = force + drag_force_ned(self.x[3:6], self.air, self.drag_coef)
        return force, torque

    def settle(self) -> None:
        """The battery's drain over the last period, at the power the actuators of the new state
        draw (``sim.battery``; the tilt rates from the servo outputs' change over the period); a
        no-op when it is not due."""
        if not self._drain_due:
            return
        self._drain_due = False
        xl = self.x.tolist()
        tilt = self._tilts(xl)
        dt = self.period_s
        rates = [(a - b) / dt for a, b in zip(tilt, self._tilt_prev)]
        self._tilt_prev = tilt
        self.battery.step(dt, self._power(xl[BASE:BASE + self.p.n_rotors], rates))

    def _tilts(self, xl: list[float] | None = None) -> list[float]:
        """The servo outputs of x (``xl``: ``x.tolist()``), clipped to the mechanical limits:
        ``StateView.tilt`` as one product with the output rows, or, when each row has one
        coefficient (a servo's output is one state scaled, as in the seed airframes), as that
        product in floats (the same values: the row's other terms are exact zeros)."""
        if self._tilt_terms is not None:
            if xl is None:
                xl = self.x.tolist()
            return [min(max(c * xl[i], lo), hi) for i, c, lo, hi in self._tilt_terms]
        raw = (self._tilt_rows @ self.x).tolist()
        return [min(max(v, lo), hi) for v, lo, hi in zip(raw, self._tilt_lo, self._tilt_hi)]

    def warm_up(self) -> None:
        """Compile (or load from cache) the physics' kernels on copies (the state is untouched)."""
        f(0.0, self.x.copy(), self.u.copy(), self.p)
        integrate(self.x.copy(), self.u.copy(), self.dt, 1, self.p)

    # -- changes while flying ----------------------------------------------------------------------
    def set_wind_mean(self, axis: int, value: float) -> None:
        """One component of the mean wind (world NED, m/s; ``SIM_WIND_N/E/D``); the drag acts from
        then on. BadInput for a value ``sim.wind`` refuses; InternalError without a wind model (a campaign's
        world has none, and nothing sends it SIM_WIND_*)."""
        if self.wind is None:
            raise InternalError("this world has no wind model")
        mean = self.wind.mean
        mean[axis] = value
        self.wind.set_mean(mean)
        self.wind_on = True

    def inject_fault(self, fault: ActuatorFault) -> None:
        """A fault acting from this sample on, whatever its own time (MAV_CMD_INJECT_FAILURE)."""
        held = self.u.copy()
        set_commands(self.p, held, self.commands, self.armed)      # the commands as received, not as faulted
        self.faults.inject(check_faults([fault], self.af)[0], self.t, held)


def _servo_outputs(p) -> tuple[np.ndarray, list[float], list[float]]:
    """(C, lo, hi): the servo outputs of a state ``x`` are ``clip(C @ x, lo, hi)``, as
    ``sim.model.StateView.tilt`` computes them one servo at a time."""
    rows = np.zeros((p.n_tilts, p.n_state))
    lo, hi = np.zeros(p.n_tilts), np.zeros(p.n_tilts)
    base = p.servo_offset
    for j, s in enumerate(p.servos):
        off, _, lo[j], hi[j] = p.servo_meta[j, :SV_HOLD]
        rows[j, base + int(off):base + int(off) + s.order] = s.c
    return rows, lo.tolist(), hi.tolist()


def _single_terms(rows: np.ndarray, lo: list[float], hi: list[float]) -> list[tuple] | None:
    """(state index, coefficient, lo, hi) of each servo output row with one non-zero
    coefficient, or None when a row has more (``World._tilts`` then takes the product)."""
    terms = []
    for row, a, b in zip(rows, lo, hi):
        nz = np.flatnonzero(row)
        if len(nz) != 1:
            return None
        terms.append((int(nz[0]), float(row[nz[0]]), a, b))
    return terms


def whole_ratio(fast: float, slow: float, fast_name: str, slow_name: str) -> int:
    """``fast / slow`` when it is a whole number >= 1; BadInput naming both rates otherwise."""
    if not (math.isfinite(fast) and math.isfinite(slow) and fast > 0 and slow > 0):
        raise BadInput(f"the {fast_name} and {slow_name} rates must be positive, got {fast!r} and {slow!r}")
    ratio = fast / slow
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9:
        raise BadInput(f"the {fast_name} rate {fast:g} Hz must be a whole multiple of the {slow_name} "
                         f"rate {slow:g} Hz")
    return n


# -- the typed configuration of the SITL's world --------------------------------------------------

@dataclass(frozen=True)
class WorldConfig:
    """The SITL physics' world, validated once (:meth:`check`); ``python -m sim`` builds it from
    its flags or a ``tiltsitl run`` configuration, :meth:`build` makes the :class:`World`."""

    airframe: str = "tiltarm"                   #: the truth airframe, a name or a file
    physics_rate_hz: float = 1000.0
    sensor_rate_hz: float = 250.0               #: IMU samples (the lockstep's exchange rate)
    position_rate_hz: float = 50.0              #: the motion-capture source
    truth_rate_hz: float | None = None          #: ground truth sent (None: the position rate)
    gnss_rate_hz: float = 10.0
    seed: int = 0                               #: the sensors' (and, as child streams, GNSS's and wind's) seed
    noise: str = "default"                      #: "default" (Table 4.1 + IMU) or "off"
    inertia_scale: float = 1.0                  #: the truth's inertia times this (model mismatch)
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    airborne: bool = False
    disturbance: str | None = None              #: a named schedule (:data:`DISTURBANCES`)
    home: tuple[float, float, float] = ORIGIN
    position_source: str = "both"               #: mocap, gps or both
    battery_capacity_ah: float | None = None    #: None: the airframe file's
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gusts: float = 0.0                          #: Dryden sigma, m/s
    faults: tuple[ActuatorFault, ...] = ()

    def check(self) -> "WorldConfig":
        """Self, or BadInput naming the option that is wrong (no process, no file touched)."""
        if self.position_source not in POSITION_SOURCES:
            raise BadInput(f"--position must be one of {', '.join(POSITION_SOURCES)}, got {self.position_source!r}")
        if not (math.isfinite(self.inertia_scale) and 0.2 <= self.inertia_scale <= 5.0):
            raise BadInput(f"--inertia-scale must be in [0.2, 5], got {self.inertia_scale!r}")
        if self.disturbance is not None and self.disturbance not in DISTURBANCES:
            raise BadInput(f"unknown disturbance {self.disturbance!r}: expected one of {', '.join(DISTURBANCES)}")
        if self.noise not in ("default", "off"):
            raise BadInput(f"--noise must be default or off, got {self.noise!r}")
        whole_ratio(self.physics_rate_hz, self.sensor_rate_hz, "physics", "sensor")
        whole_ratio(self.sensor_rate_hz, self.position_rate_hz, "sensor", "position")
        whole_ratio(self.sensor_rate_hz, self.truth_rate, "sensor", "truth")
        whole_ratio(self.sensor_rate_hz, BATTERY_RATE_HZ, "sensor", "battery")
        if self.position_source != "mocap":
            whole_ratio(self.sensor_rate_hz, self.gnss_rate_hz, "sensor", "GNSS")
        check_home(*self.home[:3])
        WindSpec(tuple(float(v) for v in self.wind), float(self.gusts))
        return self

    @property
    def truth_rate(self) -> float:
        return self.position_rate_hz if self.truth_rate_hz is None else self.truth_rate_hz

    # -- as data: a run's config file, --world KEY=VALUE ------------------------------------------
    def to_dict(self) -> dict:
        """The fields as JSON values (tuples as lists, faults as their texts)."""
        out = {}
        for fld in dataclasses.fields(self):
            v = getattr(self, fld.name)
            out[fld.name] = [str(x) for x in v] if fld.name == "faults" else list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, data: dict, where: str = "world") -> "WorldConfig":
        """The configuration of :meth:`to_dict`'s form, checked; BadInput naming ``where`` and the
        key for an unknown key or a bad value."""
        if not isinstance(data, dict):
            raise BadInput(f"{where}: expected a table of the world's options")
        unknown = sorted(set(data) - set(WORLD_OPTIONS))
        if unknown:
            raise BadInput(f"{where}: unknown key(s) {', '.join(unknown)} (the world's: {', '.join(WORLD_OPTIONS)})")
        return cls(**{k: _value(k, v, where) for k, v in data.items()}).check()

    def with_options(self, pairs) -> "WorldConfig":
        """This configuration with ``KEY=VALUE`` texts applied (``--world``: every field of
        :class:`WorldConfig` by name; vectors as ``a,b,c``, ``none`` for an optional one, faults
        as ``;``-separated texts), checked."""
        changes = {}
        for text in pairs:
            key, eq, raw = text.partition("=")
            key = key.strip().replace("-", "_")
            if not eq or key not in WORLD_OPTIONS:
                raise BadInput(f"--world {text!r}: expected KEY=VALUE with KEY one of {', '.join(WORLD_OPTIONS)}")
            changes[key] = _value(key, _parse_text(key, raw.strip()), f"--world {key}")
        return dataclasses.replace(self, **changes).check()

    def truth_airframe(self) -> Airframe:
        af = load_airframe(self.airframe)
        if self.inertia_scale != 1.0:
            af = dataclasses.replace(af, inertia_kg_m2=np.asarray(af.inertia_kg_m2) * self.inertia_scale)
        return af

    def build(self) -> World:
        """The world this configuration describes (its own generators from :attr:`seed`: the
        sensors the seed's stream, the GNSS receiver child 1, the wind child 2: the IMU and
        motion-capture draws are the same with or without them)."""
        self.check()
        af = self.truth_airframe()
        p = pack_params(af)
        x0, thr, tilt, armed = start_state(p, self.start, self.start_quaternion, self.airborne)
        sensors = Sensors(NoiseSpec.named(self.noise), np.random.default_rng(self.seed), af.gravity_m_s2)
        gnss = None
        if self.position_source in ("gps", "both"):
            spec = dataclasses.replace(GnssSpec.named(self.noise), rate_hz=self.gnss_rate_hz)
            gnss = Gnss(spec, np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(1,))),
                        check_home(*self.home[:3]))
        wind = Wind(WindSpec(tuple(float(v) for v in self.wind), float(self.gusts)),
                    np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(2,))), 1.0 / self.sensor_rate_hz)
        mocap = self.position_source in ("mocap", "both")
        return World(p, x0, (thr, tilt, armed), self.sensor_rate_hz, self.physics_rate_hz,
                     disturbance=None if self.disturbance is None else DISTURBANCES[self.disturbance], wind=wind,
                     faults=self.faults, sensors=sensors,
                     position_every=whole_ratio(self.sensor_rate_hz, self.position_rate_hz, "sensor", "position")
                     if mocap else 0, gnss=gnss,
                     battery=Battery(af.battery, capacity_ah=self.battery_capacity_ah),
                     battery_every=whole_ratio(self.sensor_rate_hz, BATTERY_RATE_HZ, "sensor", "battery"))


#: the kind of each :class:`WorldConfig` field (how a config file's or ``--world``'s value is read)
WORLD_OPTIONS: dict[str, str] = {
    "airframe": "str", "physics_rate_hz": "float", "sensor_rate_hz": "float", "position_rate_hz": "float",
    "truth_rate_hz": "float?", "gnss_rate_hz": "float", "seed": "int", "noise": "str", "inertia_scale": "float",
    "start": "vec3", "start_quaternion": "vec4", "airborne": "bool", "disturbance": "str?", "home": "vec3",
    "position_source": "str", "battery_capacity_ah": "float?", "wind": "vec3", "gusts": "float", "faults": "faults",
}


def _parse_text(key: str, raw: str):
    """A ``--world`` text as the JSON value of its kind."""
    kind = WORLD_OPTIONS[key]
    if kind.endswith("?") and raw.lower() == "none":
        return None
    if kind.startswith("vec"):
        return [float(x) if is_number(x) else x for x in raw.split(",")]
    if kind == "faults":
        return [t.strip() for t in raw.split(";") if t.strip()]
    if kind == "bool":
        if raw.lower() not in ("true", "false", "1", "0", "yes", "no"):
            raise BadInput(f"--world {key}: expected true or false, got {raw!r}")
        return raw.lower() in ("true", "1", "yes")
    if kind in ("float", "float?", "int"):
        try:
            return float(raw) if kind != "int" else int(raw)
        except ValueError:
            raise BadInput(f"--world {key}: {raw!r} is not a number") from None
    return raw


def _value(key: str, v, where: str):
    """A JSON value as the field's type; BadInput naming the key."""
    kind = WORLD_OPTIONS[key]
    if v is None and kind.endswith("?"):
        return None
    base = kind.rstrip("?")
    bad = BadInput(f"{where}: {key} must be {_KIND_TEXT[base]}, got {v!r}")
    if base == "str":
        if not isinstance(v, str):
            raise bad
        return v
    if base == "bool":
        if not isinstance(v, bool):
            raise bad
        return v
    if base == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad
        return v
    if base == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad
        return float(v)
    if base.startswith("vec"):
        n = int(base[3:])
        if (not isinstance(v, (list, tuple)) or len(v) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
            raise bad
        return tuple(float(x) for x in v)
    from params.faults import FaultError, parse_fault

    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
        raise bad
    try:
        return tuple(parse_fault(x) for x in v)
    except FaultError as exc:
        raise BadInput(f"{where}: {key}: {exc}") from None


_KIND_TEXT = {"str": "a string", "bool": "true or false", "int": "an integer", "float": "a finite number",
              "vec3": "3 finite numbers", "vec4": "4 finite numbers", "faults": "a list of fault texts"}
