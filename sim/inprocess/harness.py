"""In-process closed loop: truth physics at 1 kHz, a controller at 100 Hz, a recorded history.

The controller -> allocation dispatch is the flight core's (``autopilot.core.allocate``), and
the controller gets the previous tick's allocation as the core gives it (anti-windup). The
controller sees the true state sampled at each control tick (zero-order hold, as the
thesis' 100 Hz "Measurements" block, §1.4) and its command is held until the next tick. The
physics is the truth airframe; the controller and the allocation carry their own *belief*
airframe, so model mismatch is a matter of passing two different airframes.

This module composes the flight stack with the physics (design-time use), so it may import
both; the physics modules themselves never import the flight stack's logic.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from autopilot.allocation import AllocationError, Allocator
from autopilot.control.registry import ControlLaw, LawFailure, LawInfo, LawSource, law_fault
from autopilot.core import allocate
from autopilot.faults import FaultedAllocator, level_setpoint
from autopilot.messages import Setpoint, VehicleState
from params.faults import ActuatorFault
from sim.faults import PlantFaults
from sim.model import PlantParams, StateView
from sim.world import World


@dataclass(frozen=True, eq=False)
class FlightLog:
    """A recorded closed-loop flight.

    Physics-rate arrays: ``t`` (N+1,) s and ``x`` (N+1, n_state) (layout in ``sim.model``).
    Control-rate arrays (one row per tick, M rows): the setpoint, the wrench requested and the
    wrench the allocation achieved, actuator commands (throttle %, servo references in rad)
    and the saturation flag.
    """

    params: PlantParams
    dt: float
    t: np.ndarray
    x: np.ndarray
    t_ctrl: np.ndarray
    setpoint_position: np.ndarray
    setpoint_rotation: np.ndarray
    wrench_requested: np.ndarray
    wrench_allocated: np.ndarray
    throttle_pct: np.ndarray
    tilt_cmd_rad: np.ndarray
    armed: np.ndarray
    saturated: np.ndarray
    #: the actuator faults as they took effect: (time s, fault, what the allocation said or "")
    faults: tuple = field(default=())
    #: the law's fault that ended the flight (``autopilot.control.registry.LawFault``), or None
    law_fault: object = None

    def state(self, k: int) -> StateView:
        """Typed view of the k-th recorded physics state."""
        return StateView(self.params, self.x[k])

    @property
    def position(self) -> np.ndarray:
        return self.x[:, 0:3]

    def control_indices(self) -> np.ndarray:
        """Physics-sample index of each control tick."""
        return np.rint((self.t_ctrl - self.t[0]) / self.dt).astype(int)


def vehicle_state(t: float, x: np.ndarray, xdot: np.ndarray | None = None, copy: bool = True) -> VehicleState:
    """The true state as the flight stack's message (copies: the message is immutable); with
    ``xdot`` also the true linear and angular accelerations (what an accelerometer and a
    differentiated gyro would give, noise-free). ``copy=False`` gives views of ``x`` instead,
    for a loop that never writes into a state array (the integrator returns new ones)."""
    if not copy and x.dtype == np.float64 and x.flags.c_contiguous:
        # views of the physics' own state (float64, contiguous: no conversion needed)
        return VehicleState.of_arrays(t, x[0:3], x[3:6], x[6:10], x[10:13], None if xdot is None else xdot[3:6],
                                      None if xdot is None else xdot[10:13])
    c = (lambda a: a.copy()) if copy else (lambda a: a)
    return VehicleState(t=t, position=c(x[0:3]), velocity=c(x[3:6]), quaternion=c(x[6:10]),
                        angular_velocity=c(x[10:13]), acceleration=None if xdot is None else c(xdot[3:6]),
                        angular_acceleration=None if xdot is None else c(xdot[10:13]))


def fly(truth: PlantParams, controller: ControlLaw, allocator: Allocator,
        reference: Callable[[float], Setpoint], duration: float, x0: np.ndarray,
        dt: float = 1e-3, control_rate_hz: float = 100.0,
        disturbance=None,
        sense: Callable[[VehicleState], VehicleState] | None = None,
        faults: Sequence[ActuatorFault] = (), fault_aware: bool = True) -> FlightLog:
    """Fly ``reference`` for ``duration`` seconds from ``x0``; returns the :class:`FlightLog`.

    ``sense`` maps the true sampled state to what the controller is fed (e.g. measurement
    noise, ``sim.inprocess.noise.ThesisNoise``); by default the controller sees the truth.
    ``faults``: actuator faults of the truth (``sim.faults``) from their times on; each is
    announced at once, and with ``fault_aware`` the allocation is re-solved over the actuators
    that work (``autopilot.faults.FaultedAllocator``, from the last commanded speeds and tilts)
    and, when it says so, the attitude reference is levelled (``level_setpoint``; the logged
    setpoint is the one flown).
    """
    sub, n_ticks, x0 = _checked_run(truth, duration, x0, dt, control_rate_hz)
    n_r, n_t = truth.n_rotors, truth.n_tilts
    xs = np.empty((n_ticks * sub + 1, truth.n_state))
    xs[0] = x0
    t_ctrl = np.arange(n_ticks) * (sub * dt)
    sp_pos = np.empty((n_ticks, 3))
    sp_rot = np.empty((n_ticks, 3, 3))
    w_req = np.empty((n_ticks, 6))
    w_ach = np.empty((n_ticks, 6))
    thr = np.empty((n_ticks, n_r))
    tilt = np.empty((n_ticks, n_t))
    armed = np.empty(n_ticks, dtype=bool)
    sat = np.empty(n_ticks, dtype=bool)
    world = World(truth, x0, (np.zeros(n_r), np.zeros(n_t), False), control_rate_hz, 1.0 / dt,
                  disturbance=disturbance, faults=faults)
    alloc = None
    events: list[tuple[float, ActuatorFault, str]] = []
    feeds = controller.LAW.capabilities.allocation_feedback
    fault = None
    for k in range(n_ticks):
        t = t_ctrl[k]
        sp = reference(t)
        xdot = world.derivative() if k else None        # accelerations under the held input
        truth_now = vehicle_state(t, world.x, xdot)
        fed = truth_now if sense is None else sense(truth_now)
        if world.faults.any:
            allocator = _announce(world.faults, t, allocator, alloc, fault_aware, events)
            if allocator.level_only:
                sp = level_setpoint(sp)           # what the remaining actuators can fly
        if feeds:
            controller.allocation_feedback(alloc)     # the previous tick's saturation (anti-windup)
        try:
            alloc = _step_law(controller, fed, sp, allocator, t)
        except LawFailure as exc:
            fault, n_ticks = exc.fault, k          # the flight ends here: what was flown is kept
            break
        throttle = alloc.throttle_pct if sp.armed else np.zeros(n_r)
        xs[k * sub + 1:(k + 1) * sub + 1] = world.fly(np.concatenate([throttle, alloc.servo_command_rad]), sp.armed,
                                                     record=True)
        sp_pos[k] = sp.position
        sp_rot[k] = sp.rotation
        w_req[k] = alloc.requested
        w_ach[k] = alloc.wrench
        thr[k] = throttle
        tilt[k] = alloc.servo_command_rad
        armed[k] = sp.armed
        sat[k] = alloc.saturated
    if fault is not None:
        xs, t_ctrl = xs[:n_ticks * sub + 1], t_ctrl[:n_ticks]
        sp_pos, sp_rot, w_req, w_ach = sp_pos[:n_ticks], sp_rot[:n_ticks], w_req[:n_ticks], w_ach[:n_ticks]
        thr, tilt, armed, sat = thr[:n_ticks], tilt[:n_ticks], armed[:n_ticks], sat[:n_ticks]
    t_phys = np.arange(n_ticks * sub + 1) * dt
    return FlightLog(params=truth, dt=dt, t=t_phys, x=xs, t_ctrl=t_ctrl, setpoint_position=sp_pos,
                     setpoint_rotation=sp_rot, wrench_requested=w_req, wrench_allocated=w_ach,
                     throttle_pct=thr, tilt_cmd_rad=tilt, armed=armed, saturated=sat, faults=tuple(events),
                     law_fault=fault)


def _step_law(controller: ControlLaw, state: VehicleState, sp: Setpoint, allocator, t: float):
    """The law's command allocated; LawFailure (the flight ends, failed) when the law raises or
    returns what cannot be flown."""
    try:
        command = controller.update(state, sp)
    except Exception as exc:            # noqa: BLE001 - any error of the law ends its flight, with its line
        raise LawFailure(law_fault(_info(controller), t, exc)) from exc
    try:
        return allocate(allocator, command)
    except AllocationError as exc:
        raise LawFailure(law_fault(_info(controller), t, reason=f"its output cannot be flown: {exc}")) from None


def _info(controller: ControlLaw) -> LawInfo:
    return LawInfo(type(controller), controller.LAW, LawSource("module", type(controller).__module__))


def _checked_run(truth: PlantParams, duration: float, x0, dt: float, control_rate_hz: float):
    """(physics steps per control tick, control ticks, x0 as float64) of a run; ValueError
    naming what is wrong otherwise."""
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"physics step must be positive, got {dt!r}")
    if not (np.isfinite(control_rate_hz) and control_rate_hz > 0.0):
        raise ValueError(f"control rate must be a positive number of Hz, got {control_rate_hz!r}")
    ratio = 1.0 / (control_rate_hz * dt)
    sub = int(round(ratio))
    if sub < 1 or abs(ratio - sub) > 1e-9:
        raise ValueError(f"control period 1/{control_rate_hz:g} s must be a whole number of "
                         f"physics steps of {dt:g} s")
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (truth.n_state,):
        raise ValueError(f"x0 must have {truth.n_state} entries for airframe "
                         f"{truth.airframe.name!r}, got shape {x0.shape}")
    n_ticks = int(round(duration * control_rate_hz))
    if abs(n_ticks - duration * control_rate_hz) > 1e-6 or n_ticks < 1:
        raise ValueError(f"duration {duration:g} s must be a whole number of control periods "
                         f"(1/{control_rate_hz:g} s)")
    return sub, n_ticks, x0


def _announce(plant: PlantFaults, t: float, allocator, alloc, aware: bool, events: list):
    """The faults due at ``t`` announced to the flight stack: the allocator to fly with next
    (re-solved over what works when ``aware``), each fault recorded in ``events``."""
    due = [flt for flt in plant.pending if flt.t_s <= t + 1e-9]
    if not due:
        return allocator

    base = allocator.full if isinstance(allocator, FaultedAllocator) else allocator
    known = [flt for _, flt, _ in events] + due
    said = ""
    if aware:
        speed = None if alloc is None else alloc.rotor_speed_rad_s
        tilt = None if alloc is None else alloc.tilt_rad
        allocator = FaultedAllocator(base, known, speed, tilt)
        said = allocator.authority()
    events.extend((t, flt, said) for flt in due)
    return allocator
