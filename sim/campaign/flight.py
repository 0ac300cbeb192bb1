"""One campaign flight: the SITL's flight core (``autopilot.core.FlightCore``) in lockstep with
the truth physics, in memory (no sockets), under the perturbations of its coordinates.

The loop is the SITL's lockstep without the link: at each sample time t_k (the control rate,
``rate_hz``) the physics gives what the flight stack would receive, the core steps once, and
its outputs are applied to the physics until t_{k+1} (1 kHz RK4 substeps). With
``delay_samples = d`` the outputs computed at t_k are applied from t_{k+d} instead (until then
the start-up outputs: the hover trim of an airborne start), an extra pure delay on top of the
ZOH. Feedback:

- ``truth``: the true state at t_k, the thesis' 100 Hz ZOH "Measurements" block (§1.4), with
  the true accelerations under the held input (what ``fl-dynext`` reads);
- ``truth+noise``: that state plus thesis Table 4.1 white noise scaled by ``noise_scale``
  (``sim.inprocess.noise.ThesisNoise``, §4.1);
- ``estimator``: the SITL's sensors (``sim.sensors``: IMU every sample, the position source
  at 50 Hz, both scaled by ``noise_scale``) through the flight stack's estimator. Unlike the
  SITL the values are not rounded to MAVLink's float32.

The truth airframe is the belief airframe perturbed by the flight's parameters
(:func:`truth_airframe`); the flight core flies the nominal belief, so every perturbation is a
model mismatch. Disturbances: a constant force (world NED) from ``force_from_s``, a constant
torque (body FRD) from ``torque_from_s``, and a constant horizontal wind acting through the
quadratic drag ``F = 1/2 rho CdA |w - v| (w - v)`` (rho = 1.225 kg/m^3; ``drag_area_m2`` CdA is
an assumption, the thesis has no aerodynamic drag), held over each sample like the command.
A campaign flight takes its scenario's reference only: every disturbance comes from the
campaign's parameters, so a grid over them is explicit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from typing import Any, NamedTuple

import numpy as np

from autopilot.control.registry import LawFailure, load_law
from autopilot.core import FlightCore
from sim.wind import AIR_DENSITY_KG_M3, Wind, WindSpec
from sim.world import StepDisturbance, World, start_state
from autopilot.references import Bounds, build_reference
from autopilot.rotation import rot_to_quat
from params import Airframe, BadInput, ServoModel, load_airframe
from params.campaign import FAULTS, LAW_PARAMETER, PARAMETERS
from params.faults import check_faults, parse_fault
from sim.inprocess.fly import FLY_KEYS
from sim.inprocess.harness import FlightLog, vehicle_state
from sim.inprocess.metrics import flight_metrics
from sim.inprocess.noise import TABLE_4_1, ThesisNoise
from sim.model import pack_params
from sim.sensors import NoiseSpec, Sensors

PHYSICS_RATE_HZ = 1000.0     #: the physics' RK4 rate (as the SITL's default)
POSITION_RATE_HZ = 50.0      #: the position source's rate with estimator feedback (as the SITL)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
DIVERGENCE_CHECK = 25        #: samples between two checks that the state is still finite


class FlightPlan(NamedTuple):
    """Everything one campaign flight depends on (picklable: what a worker receives)."""

    id: str
    airframe: str
    scenario: str
    law: str
    feedback: str
    rate_hz: float
    duration_s: float
    stable: tuple[float, float, float]     #: pos_err_max_m, att_err_max_deg, final_pos_err_m
    params: dict                           #: every PARAMETERS value of the flight
    coords: dict                           #: the flight's coordinates in the campaign
    seed: int
    #: a ``FILE.py:Class`` law's (source text, SHA-256): a worker, local or on a cluster, loads
    #: this code, not whatever the path holds there (``autopilot.control.registry.load_law``)
    law_code: tuple[str, str] | None = None


def default_parameters() -> dict[str, Any]:
    return {**{name: spec.default for name, spec in PARAMETERS.items()}, FAULTS: ()}


def _servo(s: ServoModel, wn_scale: float, zeta_scale: float) -> ServoModel:
    """The servo with its complex pole pair moved to (wn * wn_scale, min(zeta * zeta_scale, 0.99))
    and its real poles kept; the numerator is rescaled so the DC gain is unchanged. A servo with
    real poles only has them all scaled by ``wn_scale`` (and refuses a damping change)."""
    if wn_scale == 1.0 and zeta_scale == 1.0:
        return s
    poles = np.roots(s.denominator)
    pair = [p for p in poles if p.imag > 0]
    if not pair:
        if zeta_scale != 1.0:
            raise BadInput(f"servo {s.name!r} has no complex pole pair: servo_zeta_scale does not apply")
        new = poles * wn_scale
    else:
        new = [p for p in poles if abs(p.imag) < 1e-12 * abs(p)]
        for p in pair:
            wn, zeta = abs(p) * wn_scale, min(-p.real / abs(p) * zeta_scale, 0.99)
            new += [complex(-zeta * wn, wn * math.sqrt(1 - zeta * zeta)),
                    complex(-zeta * wn, -wn * math.sqrt(1 - zeta * zeta))]
    den = np.real(np.poly(new)) * s.denominator[0]
    num = np.asarray(s.numerator) * (den[-1] / s.denominator[-1])
    return ServoModel(s.name, tuple(float(v) for v in num), tuple(float(v) for v in den))


def truth_airframe(af: Airframe, p: dict) -> Airframe:
    """The nominal airframe perturbed by the parameters ``p`` (see ``params.campaign.PARAMETERS``):
    mass, the diagonal inertia (absolute I_ii, then a scale; the off-diagonal terms scale too),
    rotor positions (arm length), Kt, Kq, motor time constants, servo poles. Thesis §4.2
    perturbs the diagonal of I_b (1.46) only; the rest is the Monte-Carlo's."""
    inertia = np.array(af.inertia_kg_m2, dtype=float)
    for i, key in enumerate(("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2")):
        if p[key] is not None:
            inertia[i, i] = p[key]
    inertia = inertia * p["inertia_scale"]
    motors = {n: dataclasses.replace(m, time_constant_s=m.time_constant_s * p["motor_tau_scale"])
              for n, m in af.motors.items()}
    servos = {n: _servo(s, p["servo_wn_scale"], p["servo_zeta_scale"]) for n, s in af.servos.items()}
    rotors = []
    for r in af.rotors:
        tilt = None if r.tilt is None else dataclasses.replace(r.tilt, servo=servos[r.tilt.servo.name])
        rotors.append(dataclasses.replace(
            r, position_m=np.asarray(r.position_m) * p["arm_scale"],
            thrust_coef_n_s2=r.thrust_coef_n_s2 * p["kt_scale"], drag_coef_n_m_s2=r.drag_coef_n_m_s2 * p["kq_scale"],
            motor=motors[r.motor.name], tilt=tilt,
            hover_speed_rad_s=None))
    return _aero(dataclasses.replace(af, mass_kg=af.mass_kg * p["mass_scale"], inertia_kg_m2=inertia,
                                     rotors=tuple(rotors), motors=motors, servos=servos), p)


#: the campaign parameters of each rotor's aerodynamic coefficients (``params.airframe.RotorAero``)
_ROTOR_AERO = ("rotor_drag_kg_rad", "induced_inflow_kg_rad", "translational_lift_kg_m", "flapping_kg_m_rad")


def _aero(af: Airframe, p: dict) -> Airframe:
    """The truth's aerodynamics (``sim.dynamics``): the coefficients a campaign sets (every rotor
    the same), then all of them times ``aero_scale``; the airframe as it is when none is set."""
    from params.airframe import AeroSpec

    scale = p.get("aero_scale", 1.0)
    given = {k: p.get(k) for k in ("parasitic_drag_n_s2_m2", *_ROTOR_AERO)}
    if scale == 1.0 and all(v is None for v in given.values()):
        return af
    drag = np.asarray(given["parasitic_drag_n_s2_m2"] if given["parasitic_drag_n_s2_m2"] is not None
                      else af.aero.parasitic_drag_n_s2_m2, float) * scale
    rotors = tuple(dataclasses.replace(r, aero=dataclasses.replace(r.aero, **{
        k: (given[k] if given[k] is not None else getattr(r.aero, k)) * scale for k in _ROTOR_AERO}))
        for r in af.rotors)
    return dataclasses.replace(af, rotors=rotors, aero=AeroSpec(drag, af.aero.ground_effect))


def _wind_vector(p: dict) -> np.ndarray:
    """The wind velocity (world NED, m/s): blowing *from* ``wind_from_deg`` (0 = from north)."""
    a = math.radians(p["wind_from_deg"])
    return -p["wind_speed_m_s"] * np.array([math.cos(a), math.sin(a), 0.0])


class Lockstep:
    """The lockstep in memory: the world (``sim.world``), what it measures, the core, the
    delayed outputs."""

    def __init__(self, plan: FlightPlan, belief: Airframe):
        p = plan.params
        self.plan = plan
        self.ref = build_reference(plan.scenario)
        self.truth = pack_params(truth_airframe(belief, p))
        law = load_law(plan.law, *plan.law_code) if plan.law_code is not None else load_law(plan.law)
        self.core = FlightCore(belief, law, plan.rate_hz, plan.scenario, feedback="estimator"
                               if plan.feedback == "estimator" else "truth", on_law_fault="raise")
        # actuator faults: the truth breaks (sim.faults), the flight stack is told at the time
        faults = check_faults([parse_fault(text) for text in p.get(FAULTS, ())], belief)
        self.faults = tuple(faults)
        if faults:
            self.core.set_parameter("CA_FAULT_AWARE", int(p["fault_aware"]))
            self.core.schedule_faults(faults)
        for name in (k for k in p if LAW_PARAMETER.fullmatch(k)):     # a law's declared parameter
            err = self.core.set_parameter(name, p[name])
            if err:
                raise BadInput(f"{name}: {err}")
        self.period_us = int(round(1e6 / plan.rate_hz))
        if abs(round(PHYSICS_RATE_HZ / plan.rate_hz) * plan.rate_hz - PHYSICS_RATE_HZ) > 1e-6:
            raise BadInput(f"rate_hz {plan.rate_hz:g} must divide the physics rate {PHYSICS_RATE_HZ:g} Hz")
        rng = np.random.default_rng(plan.seed)
        scale = p["noise_scale"]
        self.noise = None
        sensors = None
        pos_every = 0
        if plan.feedback == "truth+noise":
            self.noise = ThesisNoise(rng, {k: v * scale for k, v in TABLE_4_1.items()})
        elif plan.feedback == "estimator":
            spec = NoiseSpec()
            spec = NoiseSpec(*[tuple(v * scale for v in x) if isinstance(x, tuple) else x * scale
                               for x in dataclasses.astuple(spec)])
            sensors = Sensors(spec, rng, belief.gravity_m_s2)
            pos_every = int(round(plan.rate_hz / POSITION_RATE_HZ))
            if pos_every < 1 or abs(pos_every * POSITION_RATE_HZ - plan.rate_hz) > 1e-6:
                raise BadInput(f"rate_hz {plan.rate_hz:g} must be a whole multiple of the position source's "
                                 f"{POSITION_RATE_HZ:g} Hz with estimator feedback")
        self.delay = int(p["delay_samples"])
        # the true accelerations cost a derivative per sample: only for a law that reads them
        self.accelerations = law.capabilities.reads_accelerations
        x0, thr, tilt, armed = start_state(self.truth, self.ref.start_position, rot_to_quat(self.ref.start_rotation),
                                           self.ref.airborne)
        self.queue = deque([(np.concatenate([thr, tilt]), armed)] * self.delay)
        # the wind: its mean (no gust: the campaign's is constant), through the drag 1/2 rho CdA
        drag = 0.5 * AIR_DENSITY_KG_M3 * p["drag_area_m2"]
        wind = None
        if drag > 0.0 and p["wind_speed_m_s"] > 0.0:
            wind = Wind(WindSpec(tuple(_wind_vector(p)), 0.0),
                        np.random.default_rng(np.random.SeedSequence(plan.seed, spawn_key=(2,))), self.period_us * 1e-6)
        self.world = World(self.truth, x0, (thr, tilt, armed), plan.rate_hz, PHYSICS_RATE_HZ,
                           disturbance=StepDisturbance(p["force_n"], p["force_from_s"], p["torque_n_m"],
                                                       p["torque_from_s"]),
                           wind=wind, drag_coef=drag, faults=faults, sensors=sensors, position_every=pos_every)

    def _step(self, k: int, t_us: int):
        """The flight stack's step on sample k: the truth (with the thesis' noise, or not), or
        the sensors' readings through the SITL's array path (``FlightCore.step_arrays``)."""
        w = self.world
        if w.sensors is None:
            xdot = w.derivative() if self.accelerations else None
            truth = vehicle_state(t_us * 1e-6, w.x, xdot, copy=False)      # the world never writes into x
            return self.core.step(t_us, None, None, truth if self.noise is None else self.noise(truth))
        m = w.measure()
        if self.core.clock is not None:
            self.core.clock.mark("sensors")
        pn, vn = m.position if m.position is not None else (None, None)
        o = m.imu
        return self.core.step_arrays(t_us, o[3:6], o[6:9], o[9:12], float(o[12]), pn, vn)

    def run(self) -> FlightLog:
        n = int(round(self.plan.duration_s * self.plan.rate_hz))
        w = self.world
        rec = _Recorder(n, self.truth, self.core)
        self.law_fault = None
        clk = self.core.clock     # profiling (bench/flightcore.py --profile): the world's stages too
        for k in range(n):
            t_us = k * self.period_us
            t = t_us * 1e-6
            try:
                out = self._step(k, t_us)
            except LawFailure as exc:
                self.law_fault = exc.fault      # the flight ends: the rows left stay NaN
                break
            cmd, armed = np.concatenate([out.throttle_pct, out.servo_cmd_rad]), out.armed
            if self.delay:
                self.queue.append((cmd, armed))
                cmd, armed = self.queue.popleft()
            rec.row(k, t, w.x, (cmd, armed))
            if clk is not None:
                clk.mark("other")
            w.fly(cmd, armed)
            if clk is not None:
                clk.mark("physics")
            if k % DIVERGENCE_CHECK == 0 and not math.isfinite(float(w.x.sum())):
                break                           # diverged: the rows left stay NaN
        else:
            rec.last_x = w.x
        log = rec.log(self.period_us * 1e-6)
        # the faults that acted, at their times, as the harness' log has them (its plots mark them,
        # its metrics add the errors from the first on); the core was told each at its time
        acted = tuple((f.t_s, f, "") for f in self.faults if len(log.t_ctrl) and f.t_s <= log.t_ctrl[-1])
        return dataclasses.replace(log, faults=acted, law_fault=self.law_fault)


class _Recorder:
    """The flight's rows, one per sample (= control tick), as a harness ``FlightLog``. A row keeps
    references (the world's state, the core's setpoint and allocation are new objects each
    sample, never written after): the arrays are built once, at the end."""

    def __init__(self, n: int, p, core: FlightCore):
        self.p, self.core, self.n = p, core, n
        self.xs: list = []
        self.rows: list = []
        self.last_x = None

    def row(self, k: int, t: float, x: np.ndarray, cmd) -> None:
        self.xs.append(x)
        self.rows.append((self.core.last_setpoint, self.core.last_allocation, cmd))

    def log(self, dt: float) -> FlightLog:
        """The rows from the first control tick on (with the estimator, the core holds the trim
        during its 0.1 s of initialisation: there is no setpoint to measure errors against)."""
        n, p, rows = self.n, self.p, self.rows
        x = np.full((n + 1, p.n_state), np.nan)
        if self.xs:
            x[:len(self.xs)] = _stacked(self.xs, (p.n_state,))
        if self.last_x is not None:
            x[n] = self.last_x
        sp_pos = np.full((n, 3), np.nan)
        sp_rot = np.tile(np.eye(3), (n, 1, 1))
        w_req, w_ach = np.zeros((n, 6)), np.zeros((n, 6))
        thr, tilt = np.zeros((n, p.n_rotors)), np.zeros((n, p.n_tilts))
        armed, sat = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        with_sp = [k for k, r in enumerate(rows) if r[0] is not None]
        if with_sp:
            sp_pos[with_sp] = _stacked([rows[k][0].position for k in with_sp], (3,))
            sp_rot[with_sp] = _stacked([rows[k][0].rotation for k in with_sp], (3, 3))
        with_a = [k for k, r in enumerate(rows) if r[1] is not None]
        if with_a:
            allocs = [rows[k][1] for k in with_a]
            w_req[with_a] = _stacked([a.requested for a in allocs], (6,))
            w_ach[with_a] = _stacked([a.wrench for a in allocs], (6,))
            sat[with_a] = (_stacked([a.rotor_saturated for a in allocs], (p.n_rotors,)).any(axis=1)
                           | _stacked([a.tilt_saturated for a in allocs], (p.n_tilts,)).any(axis=1))
        if rows:
            cmd = _stacked([r[2][0] for r in rows], (p.n_rotors + p.n_tilts,))
            thr[:len(rows)], tilt[:len(rows)] = cmd[:, :p.n_rotors], cmd[:, p.n_rotors:]
            armed[:len(rows)] = [r[2][1] for r in rows]
        first = with_sp[0] if with_sp else None
        if len(rows) < n and with_sp:     # diverged: the rest keep the last setpoint
            last = rows[with_sp[-1]][0]
            sp_pos[len(rows):], sp_rot[len(rows):] = last.position, last.rotation
        k0 = first or 0
        t = np.arange(n + 1) * dt
        return FlightLog(params=p, dt=dt, t=t[k0:], x=x[k0:], t_ctrl=t[k0:n], setpoint_position=sp_pos[k0:],
                         setpoint_rotation=sp_rot[k0:], wrench_requested=w_req[k0:], wrench_allocated=w_ach[k0:],
                         throttle_pct=thr[k0:], tilt_cmd_rad=tilt[k0:], armed=armed[k0:], saturated=sat[k0:])


def _stacked(arrays: list, shape: tuple) -> np.ndarray:
    """Same-shape arrays as one array of ``(len, *shape)``: one concatenation (a list of arrays
    handed to ``np.array`` or to an assignment is converted element by element, 10x slower)."""
    if not arrays:
        return np.zeros((0, *shape))
    return np.concatenate(arrays).reshape((len(arrays), *shape))


def fly_plan(plan: FlightPlan) -> tuple[dict, FlightLog]:
    """Fly one campaign flight; returns (the ``tiltsitl fly --json`` figures, its log).

    The verdict (``sim.inprocess.metrics.judge``) is judged against the campaign's criteria (the
    plan's ``stable``: position error max, attitude error max, last second's position error), not
    the scenario's own bounds. A diverged flight (NaN states) is not an error: it is a flight
    that is ``lost``, with infinite errors; so is a law that raised or returned what cannot be
    flown: the flight ends there, with its ``law_fault`` (time, reason, source line) among the
    figures."""
    belief = load_airframe(plan.airframe)
    wall0 = time.perf_counter()
    flight = Lockstep(plan, belief)
    log = flight.run()
    m = flight_metrics(log, Bounds(*plan.stable), time.perf_counter() - wall0)
    m.update(scenario=plan.scenario, airframe=belief.name, controller=flight.core.law.name, seed=plan.seed)
    return {k: m[k] for k in FLY_KEYS + (("law_fault",) if log.law_fault is not None else ())}, log
