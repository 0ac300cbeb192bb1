"""The flight core: estimator, commander (flight modes), controller, allocation and parameters
behind one pure step.

:class:`FlightCore` has no sockets, files or clocks: time is the ``t_us`` of the sample it is
given (simulation time). The SITL's flight-control process (``autopilot.app``) wraps it in a
UDP loop; the in-process harness and batch campaigns call the same pieces directly. Its
ground-station side (``autopilot.mavlink.gcs_link``) talks to it through the narrow surface
listed in :class:`autopilot.mavlink.gcs_link.VehicleCore`: the commander's command methods,
the current estimate, setpoint and outputs, and :meth:`FlightCore.set_parameter`.

The controller -> allocation dispatch exists once (:func:`allocate`): a wrench law's
``WrenchSetpoint`` goes through the pseudo-inverse allocation, an actuator-level law's speeds
and tilts through ``from_actuators``. Each control tick hands the controller the
:class:`~autopilot.allocation.Allocation` of the previous tick (``allocation_feedback``), so
laws with integral action stop integrating while the allocation saturates (conditional
integration, no wind-up).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from autopilot.allocation import Allocation, AllocationError, AllocationStrategy, Allocator
from autopilot.control.registry import LawError, LawFailure, LawFault, LawInfo, hover_fallback, law_fault, load_law
from autopilot.estimator import Estimator, EstimatorConfig, ImuSample, PositionSample, RejectedSample
from autopilot.faults import FaultedAllocator, level_setpoint
from autopilot.messages import ActuatorSetpoint, Setpoint, VehicleState, WrenchSetpoint
from autopilot.modes import TRAITS, Commander, CommanderConfig, Mode, Severity
from autopilot.navigation import GlobalPosition
from autopilot.parameters import Parameters
from autopilot.references import build_reference
from autopilot.trajectory import SampledTrajectory, hold
from params import Airframe
from params.faults import ActuatorFault, check_faults
from params.errors import BadInput
from params.parameters import UnknownParameterName


#: the estimator's position-source noise flying on GNSS alone (``sim.gnss``'s receiver: ~0.41 m
#: horizontal in all, Doppler velocity 0.05 m/s; the height from the barometer, 0.05 m white,
#: told 0.1 m, see ``autopilot.navigation``); the receiver's slow bias is not white, so the filter
#: is told the whole error's standard deviation
GPS_FUSION = {"position_std": (0.41, 0.41, 0.1), "velocity_std": (0.05, 0.05, 0.05)}


def allocate(allocator: AllocationStrategy, command) -> Allocation:
    """The one controller -> allocation dispatch: a ``WrenchSetpoint`` through the allocation's
    pseudo-inverse, an ``ActuatorSetpoint`` (rotor speeds and tilts, ``fl-dynext``) through
    ``from_actuators``. AllocationError for a non-finite request or another type."""
    if isinstance(command, WrenchSetpoint):
        try:
            vector = command.vector
        except ValueError:
            raise AllocationError(f"a wrench request is a 3-vector force and a 3-vector torque, got "
                                  f"{command.force!r} and {command.torque!r}") from None
        return allocator.allocate(vector)
    if isinstance(command, ActuatorSetpoint):
        return allocator.from_actuators(command.rotor_speed_rad_s, command.tilt_rad)
    raise AllocationError(f"a law's update returns a WrenchSetpoint or an ActuatorSetpoint, not "
                          f"{type(command).__name__}")


@functools.lru_cache(maxsize=16)
def scenario_table(scenario: str, period_us: int) -> SampledTrajectory:
    """A scenario's reference sampled on the control grid of ``period_us`` over its duration:
    known in advance, computed once per process (a campaign's flights share it; the samples
    are frozen Setpoints, see :class:`~autopilot.trajectory.SampledTrajectory`)."""
    ref = build_reference(scenario)
    n = int(ref.duration * 1e6) // period_us + 1
    return SampledTrajectory(ref.trajectory, (k * period_us for k in range(n)))


#: m: a landed, disarmed vehicle this far from home (horizontally, or vertically) has been moved, and
#: home follows it (PX4's hasMovedFromCurrentHomeLocation: twice the position's eph/epv, ~0.5 m for
#: its GNSS: 1 m here, above the estimate's noise)
HOME_MOVED_M = 1.0


def _moved_from(home, position) -> bool:
    dn, de, dd = float(position[0] - home[0]), float(position[1] - home[1]), float(position[2] - home[2])
    return dn * dn + de * de > HOME_MOVED_M * HOME_MOVED_M or abs(dd) > HOME_MOVED_M

class ActuatorOutputs(NamedTuple):
    """What the core commands after a sample (held between control ticks)."""

    throttle_pct: np.ndarray        #: % per rotor
    servo_cmd_rad: np.ndarray       #: rad per tilt servo
    armed: bool
    rotor_speed_rad_s: np.ndarray   #: the commanded rotor speeds (telemetry)


#: the flight log's columns (one row per control tick), see :meth:`FlightCore.log_arrays`
LOG_COLUMNS = ("t", "mode", "position", "velocity", "quaternion", "truth_position", "truth_quaternion",
               "setpoint_position", "setpoint_rotation", "throttle_pct", "tilt_cmd_rad", "armed")


class FlightCore:
    """The flight stack of one vehicle, stepped once per sensor sample."""

    def __init__(self, airframe: Airframe, controller: str | LawInfo, rate_hz: float = 250.0,
                 scenario: str | None = None, feedback: str = "estimator", config: CommanderConfig | None = None,
                 log: bool = False, parameters: dict | None = None, position_source: str = "both", gps_origin=None,
                 on_law_fault: str = "fallback"):
        """``airframe``: the *belief* airframe; ``controller``: a law spec (a registered name,
        ``FILE.py:Class``, ``package.module:Class``; ``autopilot.control.registry``) or a loaded
        law; ``scenario``: a reference flight flown from the
        first sample (armed at once), or None to wait for commands; ``parameters``: values
        (by name) applied over the defaults, e.g. a parameter file's; ``log``: keep a row per
        control tick (:meth:`log_arrays`); ``position_source``: ``mocap``, ``gps`` or ``both``
        (``autopilot.navigation``: what the estimator fuses, and whether a global position exists);
        ``gps_origin``: the local frame's geodetic origin (lat, lon deg, alt m), or None to place
        it at the first good fix; ``on_law_fault``: what a law that raises or returns what cannot
        be flown does (:meth:`_law_failed`): ``fallback`` (the SITL, as PX4: a built-in hover law
        flies and the vehicle lands) or ``raise`` (``LawFailure``: a campaign's or an in-process
        flight ends as failed)."""
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise BadInput(f"--rate must be positive, got {rate_hz!r}")
        if feedback not in ("estimator", "truth"):
            raise ValueError(f"feedback must be 'estimator' or 'truth', got {feedback!r}")
        if on_law_fault not in ("fallback", "raise"):
            raise ValueError(f"on_law_fault must be 'fallback' or 'raise', got {on_law_fault!r}")
        self.airframe_file = airframe
        self.law = controller if isinstance(controller, LawInfo) else load_law(controller)
        self.controller_name = self.law.name
        self.rate_hz = float(rate_hz)
        self.on_law_fault = on_law_fault
        self.law_faults: list[LawFault] = []     #: the law's faults in flight (at most one: then the fallback)
        self.fallback: LawInfo | None = None     #: the hover law flying after a fault
        self.ref = build_reference(scenario) if scenario is not None else None
        opts = self.ref.options_for(self.law.name) if self.ref is not None else {}
        self.scenario_options = dict(opts)
        self.params = Parameters(self.law.parameters, airframe)
        for name, spec in [(s.name, s) for s in self.params.specs if s.kind == "controller"]:
            if spec.field in opts and spec.index is None:
                self.params.set(name, opts[spec.field])      # the scenario's option is the value flown
        for name, v in (parameters or {}).items():
            if name not in self.params:
                raise UnknownParameterName(f"unknown parameter {name!r}")
            self.params.set(name, v)
        self.af = self.params.belief_airframe(airframe)
        self.faults: list[ActuatorFault] = []     #: the actuator faults announced, in order
        self.fault_schedule: list[ActuatorFault] = []   #: told in advance, not yet due (``schedule_faults``)
        self.injected: list[ActuatorFault] = []   #: injected, not yet forwarded to the physics (the shell's)
        #: the GNSS receiver failed (MAV_CMD_INJECT_FAILURE GPS OFF, as PX4's simulated GPS): its fixes are dropped
        self.gps_failed = False
        self.last_allocation: Allocation | None = None
        self._build_allocator()
        self.ctrl = self._make_law()
        if self.law.capabilities.airborne_start and not (self.ref is not None and self.ref.airborne):
            raise LawError(f"controller {self.law.name!r} needs an airborne start (a scenario that starts "
                           "in the air)")
        self.feedback = feedback
        self.period_us = int(round(1e6 / rate_hz))
        self.g = self.af.gravity_m_s2
        # 0.1 s of IMU averaged for the initial attitude (the vehicle is at rest at start-up); a
        # calibrated accelerometer: its residual bias prior 0.01 m/s^2 and a slow walk, so that a
        # hover (where a horizontal bias and a tilt look alike) blames the tilt, not the bias
        self.nav = GlobalPosition(position_source, gps_origin)
        gps_noise = {} if position_source != "gps" else GPS_FUSION
        self.estimator = Estimator(EstimatorConfig(init_samples=max(1, int(round(0.1 * rate_hz))),
                                                   accel_bias_walk=1e-4, init_accel_bias_std=0.01, **gps_noise),
                                   gravity=self.g)
        table = None if scenario is None else scenario_table(scenario, self.period_us)
        self.commander = Commander(config if config is not None else self.params.commander_config(), self.ref,
                                   table)
        self._init_outputs()
        self.log = [] if log else None
        self.log_every = 1                   #: keep every k-th control tick in the log
        self.sim_changes = False             #: a ``sim.*`` parameter changed since the shell last forwarded them
        #: profiling only (``tiltsitl bench sitl --profile``): an object whose ``mark(stage)`` the
        #: step calls after the estimator, the modes, the controller and the allocation (the
        #: shell's ``autopilot.mavlink.shell.StageClock``); the core itself reads no clock
        self.clock = None
        self._warm_up()

    def _init_outputs(self) -> None:
        n_r, n_t = self.af.n_rotors, self.af.n_tilts
        self.idle_speed = np.array([r.motor.speed_min_rad_s for r in self.af.rotors])   # at 0 % throttle
        self.outputs = ActuatorOutputs(np.zeros(n_r), np.zeros(n_t), False, np.zeros(n_r))
        if self.ref is not None and self.ref.airborne:
            # an airborne start: hold the belief's hover trim while the estimator initializes
            trim = self.alloc.trim
            self.outputs = ActuatorOutputs(trim.throttle_pct, trim.tilt_rad, True, np.zeros(n_r))
        self.state: VehicleState | None = None
        self.truth: VehicleState | None = None
        self.battery = None                  #: the last ``autopilot.mavlink.hil.BatteryFrame`` (None: no battery)
        self.last_setpoint: Setpoint | None = None
        self.last_allocation: Allocation | None = None
        self.t_us = -1
        self.next_control_us = 0
        self.ticks = 0
        self.rejected_samples = 0
        self._arming_seen = 0

    def _make_law(self):
        """The flying law, built from the belief airframe, its allocation, the loop's rate, its
        parameters' values and the scenario's options."""
        return self.law.make(self.af, self.alloc, self.rate_hz,
                             **{**self.params.controller_options(), **self.scenario_options})

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel before a link exists: a first sample must
        not wait on the compiler. A law that fails here fails before the flight (LawError)."""
        state = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),
                             quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))
        sp = self.ref.trajectory(0.0) if self.ref is not None else hold((0, 0, 0))(0.0)
        try:
            allocate(self.alloc, self.ctrl.update(state, sp))
        except Exception as exc:            # noqa: BLE001 - a user's law: reported with its line, one error
            fault = law_fault(self.law, 0.0, exc)
            raise LawError(f"controller {fault.law!r} fails before the flight: {fault.reason} "
                           f"({fault.where})") from None
        self.alloc.wrench_from_actuators(self.alloc.trim.rotor_speed_rad_s, self.alloc.trim.tilt_rad)
        est = Estimator(gravity=self.g)
        imu = ImuSample(0.0, np.array([0.0, 0.0, -self.g]), np.zeros(3), np.array([0.2, 0.0, 0.4]))
        est.update(imu, PositionSample(0.0, np.zeros(3), np.zeros(3)))
        est.update(ImuSample(0.004, imu.accel, imu.gyro, imu.mag), PositionSample(0.004, np.zeros(3), np.zeros(3)))
        est.state()
        self.ctrl.reset()

    # -- the step -----------------------------------------------------------------------------
    @property
    def needs_truth(self) -> bool:
        """Whether :meth:`step` uses the ground truth (flown on, or logged): decoding it costs."""
        return self.feedback == "truth" or self.log is not None

    def step(self, t_us: int, imu: ImuSample | None, position: PositionSample | None = None,
             truth: VehicleState | None = None, gps=None, battery=None,
             baro_alt_m: float | None = None) -> ActuatorOutputs:
        """Fuse one sensor sample (and the position-source sample of the same time, if any; the
        GNSS fix ``gps``, an ``autopilot.mavlink.hil.GpsFrame``, and the battery's
        ``BatteryFrame``, if they came with it; ``baro_alt_m`` the barometer's altitude);
        at the control rate run the modes, the controller and the allocation. Returns the
        outputs to apply until the next sample. BadInput when flying on the truth without it.
        Flying on the truth, ``imu`` may be None (a campaign's thesis-style flight: the estimator,
        unused then, is not run)."""
        pos = None if position is None else (position.position, position.velocity, position.t)
        if imu is None:
            return self._step(t_us, None, None, None, baro_alt_m, pos, truth, gps, battery)
        return self._step(t_us, imu.accel, imu.gyro, imu.mag, baro_alt_m, pos, truth, gps, battery)

    def step_arrays(self, t_us: int, accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray, baro_alt_m: float,
                    position: np.ndarray | None = None, velocity: np.ndarray | None = None,
                    truth: VehicleState | None = None, gps=None, battery=None) -> ActuatorOutputs:
        """:meth:`step` on plain arrays, the SITL's per-sample path (no sample objects built):
        the IMU sample's ``accel``, ``gyro``, ``mag`` (float64 3-vectors, e.g. views into the
        shell's one receive buffer; see ``Estimator.update_arrays``) and the position source's
        ``position`` and ``velocity`` of the same time, or None."""
        pos = None if position is None else (position, velocity, None)
        return self._step(t_us, accel, gyro, mag, baro_alt_m, pos, truth, gps, battery)

    def _step(self, t_us: int, accel, gyro, mag, baro_alt_m, pos, truth, gps, battery) -> ActuatorOutputs:
        """The one step behind :meth:`step` and :meth:`step_arrays`; ``pos``: (position,
        velocity, time or None for ``t``) or None."""
        self.t_us = t_us
        t = t_us * 1e-6
        while self.fault_schedule and self.fault_schedule[0].t_s <= t + 1e-9:
            self.announce_fault(self.fault_schedule.pop(0))
        if battery is not None:
            self.battery = battery
            self.commander.battery(t, battery.remaining)
        if self.nav.source == "gps":
            pos = None                       # flying on GNSS: a motion-capture sample is not used
        if gps is not None and not self.gps_failed:
            from_gps = self.nav.fix(t, gps, None if self.state is None else self.state.position, baro_alt_m)
            if from_gps is not None:
                pos = (from_gps.position, from_gps.velocity, from_gps.t)
        if accel is not None:
            try:
                if pos is None:
                    self.estimator.update_arrays(t, accel, gyro, mag)
                else:
                    self.estimator.update_arrays(t, accel, gyro, mag, pos[0], pos[1], pos[2])
            except RejectedSample:           # refused by design (NaN, out of order): counted; a bug goes through
                self.rejected_samples += 1
        elif self.feedback != "truth":
            raise BadInput(f"sample t = {t:.6f} s has no IMU sample: the estimator needs one on every sample")
        self.truth = truth
        if self.clock is not None:
            self.clock.mark("estimator")
        if self.feedback == "truth":
            if truth is None:
                raise BadInput(f"sample t = {t:.6f} s has no ground truth: flying on the truth needs "
                                 "HIL_STATE_QUATERNION on every sample (python -m sim --truth-rate = --sensor-rate)")
            self.state = truth
            self.commander.position_received(t)
        else:
            self.state = self.estimator.state() if self.estimator.initialized else None
            if pos is not None and self.state is not None:
                self.commander.position_received(t)
        com = self.commander
        if self.state is not None and not com.armed and (com.home is None or (
                _moved_from(com.home, self.state.position) and com.landed(self.state))):
            # home once the estimate exists, and again where the vehicle stands when it has been moved
            # (landed and disarmed elsewhere): PX4's HomePosition::update, so that a ground station
            # reading home before it arms (MAVSDK's geofence example) gets where the vehicle is
            com.home = np.array(self.state.position)
        if t_us >= self.next_control_us and self.state is not None:
            self._control(t, self.state)
            self.next_control_us = t_us + self.period_us
        return self.outputs

    def _build_allocator(self) -> None:
        """The allocation of the belief airframe with the ``CA_*`` parameters, over the actuators
        that work when faults are announced (CA_FAULT_AWARE 1, ``autopilot.faults``)."""
        self.base_alloc = Allocator(self.af, self.params.allocation_config())
        self.alloc = self.base_alloc
        if self.faults and self.base_alloc.config.fault_aware:
            last = self.last_allocation
            self.alloc = FaultedAllocator(self.base_alloc, self.faults,
                                          None if last is None else last.rotor_speed_rad_s,
                                          None if last is None else last.tilt_rad)

    def schedule_faults(self, faults) -> None:
        """Actuator faults the flight stack is told in advance (``--fault``): each is announced
        (:meth:`announce_fault`) at the first sample at or after its time."""
        self.fault_schedule = sorted([*self.fault_schedule, *check_faults(faults, self.af)], key=lambda f: f.t_s)

    def inject_fault(self, fault: ActuatorFault) -> str:
        """An injected failure (MAV_CMD_INJECT_FAILURE): announced now, and queued in
        :attr:`injected` for the process shell to forward to the physics."""
        self.injected.append(fault)
        return self.announce_fault(fault)

    def announce_fault(self, fault: ActuatorFault) -> str:
        """An actuator fault the flight stack now knows (a ``--fault`` schedule it was told, an
        injected failure it forwarded): with CA_FAULT_AWARE 1 the allocation is re-solved over
        the actuators that work (from the last commanded speeds and tilts) and the attitude is
        levelled when they cannot hold it; a vehicle that can no longer hover lands. Says it in
        a STATUSTEXT (critical) and returns the text."""
        self.faults.append(fault)
        self._build_allocator()
        t = max(self.t_us, 0) * 1e-6
        com = self.commander
        if not self.base_alloc.config.fault_aware:
            text = f"{fault.describe()}: the allocation is not re-solved (CA_FAULT_AWARE 0)"
        elif isinstance(self.alloc, FaultedAllocator):
            text = f"{fault.describe()}: {self.alloc.authority()}"
            if not self.alloc.can_hover and self._flying():
                com.land(t)
        else:
            text = f"{fault.describe()}: every actuator works again"
        com.say(Severity.CRITICAL, text)
        return text

    def _control(self, t: float, state: VehicleState) -> None:
        com = self.commander
        if self.ref is not None and self.ticks == 0 and com.mode is Mode.DISARMED:
            com.start_trajectory(t, arm=True, state=state, clock_start=0.0)
        out = com.step(t, state)
        clk = self.clock
        if clk is not None:
            clk.mark("modes")
        if com.arming_count != self._arming_seen:            # a new arming: fresh controller state
            self._arming_seen = com.arming_count
            self.ctrl.reset()
        n_r, n_t = self.af.n_rotors, self.af.n_tilts
        self.last_setpoint = None if out.idle else out.setpoint
        sp = out.setpoint
        if out.idle:
            self.ctrl.reset()
            self.last_allocation = None
            self.outputs = ActuatorOutputs(np.zeros(n_r), np.zeros(n_t), out.armed,
                                           self.idle_speed if out.armed else np.zeros(n_r))
        else:
            if self._feedback:
                self.ctrl.allocation_feedback(self.last_allocation)
            if self.faults and self.alloc.level_only:
                sp = self.last_setpoint = level_setpoint(sp)     # what the remaining actuators can fly
            try:
                command = self.ctrl.update(state, sp)
            except Exception as exc:        # noqa: BLE001 - any error of the law is its fault (PX4 too)
                command = self._law_failed(t, state, sp, exc)
            if clk is not None:
                clk.mark("controller")
            try:
                a = allocate(self.alloc, command)
            except AllocationError as exc:
                if self.fallback is not None:
                    return               # the fallback's command cannot be flown: keep the last one
                command = self._law_failed(t, state, sp, None, f"its output cannot be flown: {exc}")
                try:
                    a = allocate(self.alloc, command)
                except AllocationError:
                    return
            if clk is not None:
                clk.mark("allocation")
            self.last_allocation = a
            self.outputs = ActuatorOutputs(a.throttle_pct, a.servo_command_rad, True, a.rotor_speed_rad_s)
        if self.log is not None and self.ticks % self.log_every == 0:
            self._log_row(t, sp, state)
        self.ticks += 1

    @property
    def _feedback(self) -> bool:
        """Whether the flying law takes the previous tick's allocation (it declares so)."""
        law = self.fallback or self.law
        return law.capabilities.allocation_feedback

    def _flying(self) -> bool:
        com = self.commander
        return com.armed and TRAITS[com.mode].flying

    def _law_failed(self, t: float, state: VehicleState, sp: Setpoint, exc: BaseException | None,
                    reason: str | None = None):
        """The law raised ``exc`` or returned what cannot be flown (``reason``): recorded in
        :attr:`law_faults`; with ``on_law_fault="raise"`` the flight ends (``LawFailure``); else, as
        PX4 on a controller fault, a built-in hover law (``hover_fallback``) flies from now on, a
        flying vehicle lands, a critical STATUSTEXT says it. Returns the fallback's command."""
        fault = law_fault(self.law, t, exc, reason)
        self.law_faults.append(fault)
        if self.on_law_fault == "raise":
            raise LawFailure(fault)
        self.fallback = hover_fallback(self.af, self.alloc)
        self.ctrl = self.fallback.make(self.af, self.alloc, self.rate_hz)
        com = self.commander
        landing = self._flying()
        if landing:
            com.land(t)
        com.say(Severity.CRITICAL, f"{fault.describe()}; flying {self.fallback.name}"
                + (", landing" if landing else ""))
        return self.ctrl.update(state, sp)

    def _log_row(self, t: float, sp: Setpoint, state: VehicleState) -> None:
        tr = self.truth
        o = self.outputs
        self.log.append((t, self.commander.mode.value, state.position, state.velocity, state.quaternion,
                         np.full(3, np.nan) if tr is None else tr.position,
                         np.full(4, np.nan) if tr is None else tr.quaternion,
                         sp.position, sp.rotation, o.throttle_pct, o.servo_cmd_rad, o.armed))

    def log_arrays(self) -> dict[str, np.ndarray]:
        """The flight log as arrays (:data:`LOG_COLUMNS`), complete to the last control tick."""
        if not self.log:
            n_r, n_t = self.af.n_rotors, self.af.n_tilts
            empty = {"t": (0,), "mode": (0,), "position": (0, 3), "velocity": (0, 3), "quaternion": (0, 4),
                     "truth_position": (0, 3), "truth_quaternion": (0, 4), "setpoint_position": (0, 3),
                     "setpoint_rotation": (0, 3, 3), "throttle_pct": (0, n_r), "tilt_cmd_rad": (0, n_t),
                     "armed": (0,)}
            return {n: np.empty(empty[n], dtype="<U10" if n == "mode" else float) for n in LOG_COLUMNS}
        return {n: np.array(c) for n, c in zip(LOG_COLUMNS, zip(*self.log))}

    # -- parameters -----------------------------------------------------------------------------
    def set_parameter(self, name: str, value) -> str:
        """Set a parameter and apply it; returns "" or the reason it was refused (nothing changed)."""
        ps = self.params
        spec = ps.spec(name)
        if spec.kind == "belief" and self.commander.armed:
            return f"{name}: belief values change only while disarmed"
        old = ps.values[name]
        try:
            ps.set(name, value)
            self._apply_parameters(spec.kind)
        # ParameterError, a law's LawError, AllocationError, AirframeError; a belief or CA_* value
        # the allocation's numerics cannot take (a singular matrix)
        except (BadInput, np.linalg.LinAlgError) as exc:
            ps.values[name] = old
            self._apply_parameters(spec.kind)
            return str(exc)
        return ""

    def _apply_parameters(self, kind: str) -> None:
        if kind == "sim":
            self.sim_changes = True          # the process shell forwards them to the physics
            return
        if kind == "commander":
            self.commander.cfg = self.params.commander_config()
            return
        if kind == "allocation":
            self._build_allocator()               # the law keeps its state: only the mixing changes
            self.last_allocation = None
            return
        if kind == "belief":
            self.af = self.params.belief_airframe(self.airframe_file)
            self._build_allocator()
        if self.fallback is not None:
            self.ctrl = self.fallback.make(self.af, self.alloc, self.rate_hz)   # the faulty law stays out
        else:
            self.ctrl = self._make_law()
        self.last_allocation = None
