"""``python -m sim``: the physics process of the SITL.

It owns simulation time. Lockstep (default): for each sensor sample at time t it sends one
datagram (``autopilot.mavlink.hil``: the motion-capture source ODOMETRY on position samples, the
GNSS fix HIL_GPS on fix samples (``sim.gnss``, 10 Hz about ``--home``), the ground-truth
HIL_STATE_QUATERNION, the HIL_SENSOR; ``--position mocap|gps|both`` chooses the sources) to the
flight stack, waits for the HIL_ACTUATOR_CONTROLS stamped t, then integrates the physics to the
next sample. Sensor noise (``sim.sensors``) comes from a generator seeded with ``--seed``. A
reply that does not come within ``--resend-ms`` makes it send the sample again (a lost datagram
never stalls the loop silently; resends are counted); a flight stack whose port has closed (its
process died) ends the run with exit 1 and a message. With ``--speed X`` it paces itself to the
wall clock times X instead and keeps the last actuator command when a reply is late.

Stopping: SIGINT / SIGTERM end the run after the current sample (``autopilot.mavlink.shell``);
the truth log (``--log``) is written atomically on every exit path, complete to the last
sample simulated. Readiness is announced to the launcher with token lines (``@tiltsitl ready``
once bound, ``@tiltsitl linked`` once the flight stack is heard).

This process imports from the flight stack only the rotation maths and ``autopilot.mavlink``.
Datagrams that are not MAVLink, fail the CRC, carry other messages, or hold NaN / out-of-range
actuator values are dropped and counted; the counters are printed at exit and written in the log.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import sys
import time
from typing import Sequence

import numpy as np

from autopilot.mavlink import hil
from autopilot.mavlink.dialect import SIM_COMPONENT, mavlink, packer
from autopilot.mavlink.wire import Framer
from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.geodetic import ORIGIN
from autopilot.mavlink.linkfault import HIL_FAULT_PHYSICS, FaultSpec, HilImpairment, check_hil_fault, parse_fault
from autopilot.mavlink.shell import (LINKED, READY, PeerProbe, Receiver, StageClock, StopSignal, announce, atomic_savez,
                                     udp_socket)
from params import AirframeError, load_airframe
from params.cli import fault_text, home as home_type, vector3
from params.faults import ActuatorFault, FaultError, check_faults
from sim.disturbances import DISTURBANCES
from sim.battery import Battery, electrical_power_w
from sim.dynamics import f, integrate
from sim.wind import DEFAULT_DRAG_COEF_N_S2_M2, MAX_WIND_M_S, Wind, WindSpec, drag_force_ned
from sim.faults import PlantFaults
from sim.gnss import Gnss, GnssSpec, check_home
from sim.model import (BASE, SV_HOLD, StateView, initial_state, pack_input, pack_params, set_commands,
                       set_external)
from sim.sensors import NoiseSpec, Sensors
from sim.trim import TrimError, hover_trim

SPIN_S = 0.002
#: the physics' stages under ``--profile`` (``physics``: wind, disturbance and the RK4 steps)
STAGES = ("sensors", "codec", "syscalls", "log", "physics", "battery")
POSITION_SOURCES = ("mocap", "gps", "both")
_ZERO3 = (0.0, 0.0, 0.0)
BATTERY_RATE_HZ = 10.0        #: BATTERY_STATUS to the flight stack (PX4's battery_status rate)


class PeerGone(RuntimeError):
    """The flight stack's process is gone (its UDP port is closed)."""


class PhysicsServer:
    """The lockstep / real-time loop around the pure physics."""

    def __init__(self, airframe: str, hil_url: str, physics_rate: float = 1000.0, sensor_rate: float = 250.0,
                 speed: float | None = None, resend_ms: float = 200.0, start=(0.0, 0.0, 0.0),
                 reply_timeout: float = 10.0, position_rate: float = 50.0, seed: int = 0,
                 noise: str = "default", inertia_scale: float = 1.0, start_quaternion=(1.0, 0.0, 0.0, 0.0),
                 airborne: bool = False, disturbance: str | None = None, truth_rate: float | None = None,
                 home: tuple[float, float, float] = ORIGIN, position_source: str = "both",
                 battery_capacity_ah: float | None = None, wind=(0.0, 0.0, 0.0), gusts: float = 0.0,
                 gnss_rate: float = 10.0, hil_fault: FaultSpec | None = None, fault_seed: int = 0,
                 spin_us: float = 0.0, faults: Sequence[ActuatorFault] = ()):
        af = load_airframe(airframe)
        if position_source not in POSITION_SOURCES:
            raise ValueError(f"--position must be one of {', '.join(POSITION_SOURCES)}, got {position_source!r}")
        if not (math.isfinite(inertia_scale) and 0.2 <= inertia_scale <= 5.0):
            raise ValueError(f"--inertia-scale must be in [0.2, 5], got {inertia_scale!r}")
        if inertia_scale != 1.0:
            af = dataclasses.replace(af, inertia_kg_m2=np.asarray(af.inertia_kg_m2) * inertia_scale)
        self.af = af
        self.p = pack_params(self.af)
        self.amap = hil.ActuatorMap.of(self.af)
        self.sub = _whole_ratio(physics_rate, sensor_rate, "physics", "sensor")
        self.pos_every = _whole_ratio(sensor_rate, position_rate, "sensor", "position")
        self.truth_every = _whole_ratio(sensor_rate, position_rate if truth_rate is None else truth_rate,
                                        "sensor", "truth")
        self.sensors = Sensors(NoiseSpec.named(noise), np.random.default_rng(seed), self.af.gravity_m_s2)
        # the receiver draws from its own child stream of the seed: the IMU and motion-capture
        # noise are the same numbers with or without it
        self.battery = Battery(self.af.battery, capacity_ah=battery_capacity_ah)
        self.wind = Wind(WindSpec(tuple(float(v) for v in wind), float(gusts)),
                         np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,))), 1.0 / sensor_rate)
        self.drag_coef = DEFAULT_DRAG_COEF_N_S2_M2
        self.air = None                      #: the wind sample of the current period (None: calm, no drag)
        # a calm run keeps the thesis' drag-free model (and its logs bit for bit); the drag acts
        # once a wind is set, at start or by SIM_WIND_N/E/D
        self.wind_on = any(float(v) != 0.0 for v in wind) or float(gusts) > 0.0
        self.battery_every = _whole_ratio(sensor_rate, BATTERY_RATE_HZ, "sensor", "battery")
        self.log_battery: list[tuple[float, float, float, float]] = []
        self.log_wind: list[tuple[float, float, float]] = []
        self.mocap = position_source in ("mocap", "both")
        self.home = check_home(*home[:3])
        self.gnss = None
        if position_source in ("gps", "both"):
            spec = dataclasses.replace(GnssSpec.named(noise), rate_hz=gnss_rate)
            self.gnss = Gnss(spec, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))), self.home)
            _whole_ratio(sensor_rate, self.gnss.spec.rate_hz, "sensor", "GNSS")
        self.disturbance = None
        if disturbance is not None:
            if disturbance not in DISTURBANCES:
                raise ValueError(f"unknown disturbance {disturbance!r}: expected one of {', '.join(DISTURBANCES)}")
            self.disturbance = DISTURBANCES[disturbance]
        if speed is not None and not 0.1 <= speed <= 50.0:
            raise ValueError(f"--speed must be in [0.1, 50], got {speed:g}")
        self.dt = 1.0 / physics_rate
        self.period_us = int(round(1e6 / sensor_rate))
        self.speed = speed
        self.resend = resend_ms / 1000.0
        self.reply_timeout = reply_timeout
        self._open(hil_url, spin_us)
        self._initial_state(start, start_quaternion, airborne)
        # the actuator faults (sim.faults): scheduled (--fault) or injected (MAV_CMD_INJECT_FAILURE
        # forwarded by the flight stack); the plant and the input flown, the healthy ones until then
        self.faults = PlantFaults(self.p, faults)
        self.p_now = self.p
        self.u_fly = self.u
        self._tilt_rows, self._tilt_lo, self._tilt_hi = _servo_outputs(self.p)
        self._tilt_prev = StateView(self.p, self.x).tilt.tolist()
        self.dropped = 0
        self.resends = 0
        self.stale = 0                             #: answers for an earlier sample (late, duplicated)
        self.samples = 0
        # --hil-fault: this side's sends through the seeded impairment, in simulated time
        self.hil_fault = None if hil_fault is None else HilImpairment(hil_fault, fault_seed, HIL_FAULT_PHYSICS)
        self.lateness: list[float] = []
        self.clock: StageClock | None = None       #: ``--profile``: the loop's CPU by stage (:data:`STAGES`)
        self.run_wall_s = float("nan")
        self.t_now = 0.0
        self.log_every = 1                         #: log every k-th sample (``--log-every``)
        self.log_t: list[float] = []
        self.log_x: list[np.ndarray] = []
        self._warm_up()

    def _open(self, hil_url: str, spin_us: float) -> None:
        """The HIL socket, its receiver and codecs (no peer yet: the first HEARTBEAT names it)."""
        if not (math.isfinite(spin_us) and 0.0 <= spin_us <= 100_000.0):
            raise ValueError(f"--spin-us must be in [0, 100000], got {spin_us!r}")
        _, host, port = parse_endpoint(hil_url, ("udpin",))
        self.sock = udp_socket(host, port, hil_url)
        self.receiver = Receiver(self.sock, spin_s=spin_us * 1e-6)
        self.mav = packer(1, SIM_COMPONENT)
        self.framer = Framer(1, SIM_COMPONENT)     # the per-sample messages (autopilot.mavlink.wire)
        self.rx = hil.HilParser()
        self.peer = None
        self.probe: PeerProbe | None = None

    def _initial_state(self, start, start_quaternion, airborne: bool) -> None:
        """On the ground with the motors stopped, or (``airborne``) in the air at the truth's own
        hover trim (``sim.trim``), holding the trim until the first command."""
        thr, tilt = np.zeros(self.af.n_rotors), np.zeros(self.af.n_tilts)
        self.armed = False
        q = np.asarray(start_quaternion, dtype=float)
        if airborne:
            trim = hover_trim(self.p)
            self.x = trim.state(self.p, position=start, quaternion=q)
            thr, tilt, self.armed = trim.throttle_pct, trim.tilt_rad, True
        else:
            self.x = initial_state(self.p, position=start, quaternion=q)
        self.u = pack_input(self.p, thr, tilt, armed=self.armed)

    @property
    def thr(self) -> np.ndarray:
        """The motors' throttle commands (%) being flown (a view of the input vector)."""
        return self.u[:self.af.n_rotors]

    @property
    def tilt(self) -> np.ndarray:
        """The servos' commands (rad) being flown (a view of the input vector)."""
        return self.u[self.af.n_rotors:self.af.n_rotors + self.af.n_tilts]

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel before the link exists, so that no sample
        waits on the compiler while the flight stack is counting its timeouts."""
        f(0.0, self.x, self.u, self.p)
        integrate(self.x, self.u, self.dt, 1, self.p)
        self._sample_bytes(0, np.random.default_rng(0))

    def _datagrams(self, timeout: float):
        return self.receiver.recv(max(timeout, 1e-4))

    def _parse(self, data: bytes):
        """(struct-decoded frames, pymavlink messages) of a datagram; bad frames counted."""
        known, other, bad = self.rx.parse(data)
        self.dropped += bad
        return known, other

    def wait_for_peer(self, timeout: float, stop: StopSignal) -> bool:
        """Wait for the flight stack's HEARTBEAT; False when stopped first."""
        t_end = time.monotonic() + timeout       # wall clock: only for the link timeout, not for logic
        while time.monotonic() < t_end:
            if stop.is_set():
                return False
            data, addr = self._datagrams(0.2)
            if data is None:
                continue
            for m in self._parse(data)[1]:
                if m.get_type() == "HEARTBEAT":
                    self.peer = addr
                    self.probe = PeerProbe(addr)
                    return True
            self.dropped += 1
        raise TimeoutError(f"no flight stack said HEARTBEAT within {timeout:g} s")

    def _sample_bytes(self, k: int, rng: np.random.Generator | None = None) -> bytes:
        """The datagram of sample k (see ``autopilot.mavlink.hil``); ``rng`` replaces the run's
        generator (the warm-up must not consume the seeded draws)."""
        t_us = k * self.period_us
        x = self.x
        sensors = self.sensors if rng is None else Sensors(self.sensors.spec, rng, self.af.gravity_m_s2)
        # the measurements first (in the seeded draws' order: position source, GNSS, IMU), then
        # their frames
        pv = sensors.position(x) if self.mocap and k % self.pos_every == 0 else None
        gnss = self.gnss if rng is None or self.gnss is None else Gnss(self.gnss.spec, rng, self.home)
        fx = gnss.fix(t_us * 1e-6, x) if gnss is not None and gnss.due(t_us * 1e-6) else None
        o = sensors.measure_plant(x, self.u_fly, self.p_now)    # true specific force, IMU (sim.sensors)
        clk = self.clock
        if clk is not None:
            clk.mark("sensors")
        parts = []
        if pv is not None:
            parts.append(hil.encode_position(self.framer, t_us, pv[0], pv[1]))
        if k % self.battery_every == 0:
            b = self.battery
            parts.append(hil.encode_battery(self.mav, b.voltage_v, b.current_a, b.consumed_mah, b.energy_wh_used,
                                            b.remaining).pack(self.mav))
        if fx is not None:
            parts.append(hil.encode_gps(self.mav, t_us, fx.fix_type, fx.lat_e7, fx.lon_e7, fx.alt_mm, fx.vel_ned_m_s,
                                        fx.eph_m, fx.epv_m, fx.satellites).pack(self.mav))
        if k % self.truth_every == 0:
            parts.append(hil.encode_truth(self.framer, t_us, x[0:3], x[3:6], x[6:10], x[10:13], o[0:3]))
        parts.append(hil.encode_sensor(self.framer, t_us, o[3:6], o[6:9], o[9:12], float(o[12])))
        if clk is not None:
            clk.mark("codec")
        return b"".join(parts)

    def _apply(self, v) -> bool:
        """A HIL_ACTUATOR_CONTROLS payload into the input vector (``sim.model.pack_input``'s
        layout, written in place: the commands, armed, and the external force and torque over
        the sample); False, nothing changed, if it is bad."""
        try:
            values, armed = self.amap.values(v)
        except hil.HilError:
            self.dropped += 1
            return False
        set_commands(self.p, self.u, values, armed)
        self.armed = armed
        if self.disturbance is not None or self.air is not None:
            self._set_external(self.t_now)
        return True

    def _set_external(self, t: float) -> None:
        """The input vector's external force and torque over the sample from ``t``."""
        set_external(self.p, self.u, *self._external(t))

    def _external(self, t: float):
        """The external force (world NED) and torque (body FRD) over the sample from ``t``: the
        scenario's disturbance plus the drag of the air-relative velocity (``sim.wind``: the
        wind sample of this period, the velocity at its start)."""
        force, torque = self.disturbance(t) if self.disturbance is not None else (_ZERO3, _ZERO3)
        if self.air is not None:
            force = np.asarray(force, float) + drag_force_ned(self.x[3:6], self.air, self.drag_coef)
        return force, torque

    def set_wind(self, name: str, value: float) -> bool:
        """A SIM_WIND_N/E/D change forwarded by the flight stack (PARAM_SET); False if refused."""
        axis = {"SIM_WIND_N": 0, "SIM_WIND_E": 1, "SIM_WIND_D": 2}.get(name)
        if axis is None or not (math.isfinite(value) and abs(value) <= MAX_WIND_M_S):
            return False
        mean = self.wind.mean
        mean[axis] = value
        self.wind.set_mean(mean)
        self.wind_on = True
        return True

    def _reply_deadline(self, wall0: float, t_us: int) -> float:
        """Wall seconds to wait for a reply: the resend period in lockstep; in real time until
        shortly before the next sample is due (the pacing spins the rest, see _wait_until)."""
        if self.speed is None:
            return self.resend
        return max(0.0, wall0 + (t_us + self.period_us) * 1e-6 / self.speed
                   - min(SPIN_S, 0.5 * self.period_us * 1e-6 / self.speed) - time.monotonic())

    def _await_reply(self, sample: bytes, t_us: int, wall0: float, stop: StopSignal) -> None:
        """Receive until the HIL_ACTUATOR_CONTROLS of sample ``t_us`` has been applied (lockstep:
        re-sending on silence; real time: until the next sample is due). PeerGone when the
        flight stack's process is gone, TimeoutError after ``reply_timeout`` of silence."""
        timeout = self._reply_deadline(wall0, t_us)      # lockstep: the same every step (no setsockopt)
        t_wait = time.monotonic() + timeout
        t_give_up = time.monotonic() + self.reply_timeout
        while True:
            data, addr = self._datagrams(timeout)
            if data is None:
                if stop.is_set():
                    return                         # stopped (the flight stack may be stopping too)
                if time.monotonic() - self._last_reply > self.resend and self.probe.gone():
                    raise PeerGone(f"the flight stack at {self.peer[0]}:{self.peer[1]} is gone (its port is "
                                   f"closed) at t = {t_us * 1e-6:.3f} s")
                if self.speed is not None:
                    return                         # real time: keep the last command
                if time.monotonic() > t_give_up:
                    raise TimeoutError(f"the flight stack stopped answering at t = {t_us * 1e-6:.3f} s "
                                       f"({self.reply_timeout:g} s without a reply)")
                self.resends += 1
                self._send_sample(sample, t_us)
                timeout = self.resend
                t_wait = time.monotonic() + timeout
                continue
            if self.clock is not None:
                self.clock.mark("syscalls")
            got = self.handle_datagram(data, addr, t_us)
            if self.clock is not None:
                self.clock.mark("codec")
            if got:
                self._last_reply = time.monotonic()
                return
            timeout = t_wait - time.monotonic()

    def _faulty_input(self, t: float, dt: float) -> None:
        """The plant and the input the faulty actuators fly over the sample from ``t`` (the
        commands as received stay in ``u``: a lag filters each received command once)."""
        if self.u_fly is self.u:
            self.u_fly = self.u.copy()
        self.u_fly[:] = self.u
        self.p_now = self.faults.apply(t, self.u_fly, dt)

    def inject_failure(self, m) -> bool:
        """A MAV_CMD_INJECT_FAILURE the flight stack forwarded: its fault acts from this
        sample on; False (counted as dropped) if it does not fit the airframe."""
        try:
            faults = check_faults(hil.failure_faults(m.param1, m.param2, m.param3, m.param4, self.af.n_rotors,
                                                     self.af.n_tilts, self.t_now, m.param5), self.af)
        except FaultError:
            return False
        for fault in faults:
            self.faults.inject(fault, self.t_now, self.u)
        return True

    def handle_datagram(self, data: bytes, addr, t_us: int) -> bool:
        """One datagram received while waiting for the answer to sample ``t_us``: True when it
        held that answer (applied). Anything else changes nothing but the counters (or the wind,
        for a valid SIM_WIND_N/E/D PARAM_SET)."""
        if addr != self.peer:
            self.dropped += 1
            return False
        got = False
        known, other = self._parse(data)
        for lay, system, _, v in known:
            if system != 1 or lay is not hil.ACTUATORS:
                self.dropped += 1          # another system, or not a message of this link
            elif v[0] == t_us:
                got = self._apply(v) or got
            else:
                self.stale += 1            # the answer to an earlier sample: late or duplicated
        for m in other:
            kind = m.get_type()
            if m.get_srcSystem() != 1 or kind not in hil.FLIGHT_STACK_MESSAGES:
                self.dropped += 1
            elif kind == "PARAM_SET":
                name = m.param_id.split("\x00", 1)[0] if isinstance(m.param_id, str) else ""
                if not self.set_wind(name, m.param_value):
                    self.dropped += 1
            elif kind == "COMMAND_LONG":
                if m.command != mavlink.MAV_CMD_INJECT_FAILURE or not self.inject_failure(m):
                    self.dropped += 1
        return got

    def run(self, duration: float, stop: StopSignal) -> None:
        """Simulate ``duration`` s, or until ``stop`` (after the current sample)."""
        n_samples = int(math.floor(duration * 1e6 / self.period_us + 1e-9))
        wall0 = self._last_reply = time.monotonic()
        clk = self.clock
        if clk is not None:
            clk.reset()
        dt = self.period_us * 1e-6
        drain = False      # the battery over the last period: drained once the next sample is out
        try:
            for k in range(n_samples):
                if stop.is_set():
                    break
                t_us = k * self.period_us
                if self.wind_on:
                    self.air = self.wind.step()
                if self.disturbance is not None or self.air is not None:
                    self._set_external(t_us * 1e-6)
                if clk is not None:
                    clk.mark("physics")
                if self.speed is not None:
                    deadline = wall0 + t_us * 1e-6 / self.speed
                    _wait_until(deadline)
                    self.lateness.append(max(0.0, time.monotonic() - deadline))   # wake-up overshoot included
                if drain and k % self.battery_every == 0:
                    self._drain(dt)                  # this sample reports the battery
                    drain = False
                sample = self._sample_bytes(k)
                self._send_sample(sample, t_us)
                if clk is not None:
                    clk.mark("syscalls")
                if drain:
                    # while the flight stack steps (its own CPU, in lockstep on two or more): the
                    # same state, period and order as right after the integration
                    self._drain(dt)
                    drain = False
                    if clk is not None:
                        clk.mark("battery")
                self.t_now = t_us * 1e-6
                if k % self.log_every == 0:
                    self.log_t.append(self.t_now)
                    self.log_x.append(self.x.copy())
                    b = self.battery
                    self.log_battery.append((b.voltage_v, b.current_a, b.power_w, b.remaining))
                    self.log_wind.append(_ZERO3 if self.air is None else tuple(self.air))
                if clk is not None:
                    clk.mark("log")
                self._await_reply(sample, t_us, wall0, stop)
                if self.faults.any:
                    self._faulty_input(t_us * 1e-6, dt)
                self.x, _ = integrate(self.x, self.u_fly, self.dt, self.sub, self.p_now)
                drain = True
                self.samples += 1
                if clk is not None:
                    clk.mark("physics")
                    clk.steps += 1
            if drain:
                self._drain(dt)
        finally:
            self.run_wall_s = time.monotonic() - wall0
        self.power_off()

    def _send_sample(self, sample: bytes, t_us: int) -> None:
        if self.hil_fault is None:
            self.sock.sendto(sample, self.peer)
            return
        for data in self.hil_fault.send(t_us, sample):
            self.sock.sendto(data, self.peer)

    def _drain(self, dt: float) -> None:
        """The battery over one sample period, at the power the actuators of the new state draw
        (``sim.battery``; the tilt rates from the servo outputs' change over the period). The
        servo outputs are one product with :attr:`_tilt_rows` (``StateView.tilt``'s outputs as a
        matrix: 1 us instead of 10 on this per-sample path), clipped to the mechanical limits."""
        raw = (self._tilt_rows @ self.x).tolist()
        tilt = [min(max(v, lo), hi) for v, lo, hi in zip(raw, self._tilt_lo, self._tilt_hi)]
        rates = [(a - b) / dt for a, b in zip(tilt, self._tilt_prev)]
        self._tilt_prev = tilt
        speeds = self.x[BASE:BASE + self.p.n_rotors].tolist()
        self.battery.step(dt, electrical_power_w(self.af.battery, self.af, speeds, rates))

    def power_off(self) -> None:
        """Tell the flight stack that the simulation is over: HEARTBEAT with MAV_STATE_POWEROFF
        (sent a few times: UDP may lose one)."""
        if self.peer is None:
            return
        b = hil.power_off(self.mav).pack(self.mav)
        for _ in range(3):
            self.sock.sendto(b, self.peer)

    def save_log(self, path: str) -> str:
        """The truth states of every sample sent (complete to the last one), written atomically."""
        x = np.array(self.log_x) if self.log_x else np.empty((0, self.p.n_state))
        bat = np.array(self.log_battery) if self.log_battery else np.empty((0, 4))
        return atomic_savez(path, t=np.array(self.log_t), x=x, airframe=np.array(self.af.name),
                            battery_voltage_v=bat[:, 0], battery_current_a=bat[:, 1], battery_power_w=bat[:, 2],
                            battery_remaining=bat[:, 3],
                            wind_ned_m_s=np.array(self.log_wind) if self.log_wind else np.empty((0, 3)),
                            dropped=self.dropped, resends=self.resends, stale=self.stale,
                            hil_fault=np.array(json.dumps(self.hil_fault.counts if self.hil_fault else {})),
                            lateness_s=np.array(self.lateness),
                            profile_us=np.array(json.dumps({} if self.clock is None else self.clock.split_us())),
                            run_wall_s=self.run_wall_s, faults=np.array(self.faults.describe(), dtype=str))

    def close(self) -> None:
        self.sock.close()
        if self.probe is not None:
            self.probe.close()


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


def _wait_until(deadline: float) -> None:
    """Real-time pacing: sleep until ``SPIN_S`` before the deadline, then spin on the clock.
    A plain ``time.sleep`` to the deadline overshoots by 0.1 ms typically and by up to tens of
    ms on a virtual machine whose idle vCPU the host has descheduled (measured here: p99 0.36
    to 30 ms over 5 s of 4 ms sleeps); the last 2 ms of spinning keep the p99 below 0.1 ms."""
    delay = deadline - time.monotonic()
    if delay > SPIN_S:
        time.sleep(delay - SPIN_S)
    while time.monotonic() < deadline:
        pass


def _whole_ratio(fast: float, slow: float, fast_name: str, slow_name: str) -> int:
    if not (math.isfinite(fast) and math.isfinite(slow) and fast > 0 and slow > 0):
        raise ValueError(f"the {fast_name} and {slow_name} rates must be positive, got {fast!r} and {slow!r}")
    ratio = fast / slow
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9:
        raise ValueError(f"the {fast_name} rate {fast:g} Hz must be a whole multiple of the {slow_name} "
                         f"rate {slow:g} Hz")
    return n


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sim", description="tiltsitl physics process (HIL over MAVLink/UDP).")
    ap.add_argument("--fault", type=fault_text, action="append", default=[], metavar="FAULT",
                    help='an actuator fault of the truth, "ACTUATOR N FAULT [VALUE] at T" (repeatable; sim.faults)')
    ap.add_argument("--airframe", default="tiltarm", help="truth airframe name or file (default: tiltarm)")
    ap.add_argument("--hil", default="udpin:127.0.0.1:4560", help="HIL endpoint (default: udpin:127.0.0.1:4560)")
    ap.add_argument("--physics-rate", type=float, default=1000.0, help="Hz (default 1000)")
    ap.add_argument("--sensor-rate", type=float, default=250.0, help="IMU / lockstep exchange rate, Hz (default 250)")
    ap.add_argument("--position-rate", type=float, default=50.0, help="position source rate, Hz (default 50)")
    ap.add_argument("--truth-rate", type=float,
                    help="ground-truth HIL_STATE_QUATERNION rate, Hz (default: the position rate; the "
                         "sensor rate for a flight stack that flies on the truth)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sensor-noise generator (default 0)")
    ap.add_argument("--noise", choices=["default", "off"], default="default",
                    help="sensor noise: Table 4.1 + IMU defaults, or none (default: default)")
    ap.add_argument("--inertia-scale", type=float, default=1.0,
                    help="scale the truth inertia (model-mismatch experiments; default 1)")
    ap.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                    help="start position, NED m (default 0 0 0: on the ground)")
    ap.add_argument("--start-quaternion", type=float, nargs=4, default=(1.0, 0.0, 0.0, 0.0),
                    metavar=("W", "X", "Y", "Z"), help="start attitude, body FRD -> NED (default level)")
    ap.add_argument("--airborne", action="store_true",
                    help="start in the air at the truth's hover trim (motors spinning, holding the trim)")
    ap.add_argument("--home", type=home_type, default=ORIGIN, metavar="LAT,LON,ALT",
                    help="the GNSS receiver's home: latitude, longitude (deg), altitude (m AMSL) of the local "
                         "origin (default PX4's 47.397742,8.545594,488)")
    ap.add_argument("--gnss-rate", type=float, default=10.0, metavar="HZ",
                    help="GNSS fixes per second, a whole divisor of the sensor rate (default 10)")
    ap.add_argument("--position", choices=POSITION_SOURCES, default="both",
                    help="position sources sent: motion capture (ODOMETRY), GNSS (HIL_GPS) or both (default)")
    ap.add_argument("--battery-capacity", type=float, default=None, metavar="AH",
                    help="the pack's capacity in Ah (default: the airframe file's [battery]; a small one drains fast)")
    ap.add_argument("--wind", type=vector3(MAX_WIND_M_S, "wind"), default=(0.0, 0.0, 0.0), metavar="N,E,D",
                    help="constant wind, m/s NED (the air's velocity; default calm)")
    ap.add_argument("--gusts", type=float, default=0.0, metavar="SIGMA",
                    help="Dryden turbulence intensity, m/s (MIL-F-8785C, sim.wind; default 0)")
    ap.add_argument("--disturbance", help="external disturbance schedule (thesis section 4.3: 'disturbance')")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="wait for each actuator reply (default)")
    mode.add_argument("--speed", type=float, help="real time times SPEED (0.1-50) instead of lockstep")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the flight stack (default 30)")
    ap.add_argument("--log", metavar="FILE.npz", help="write the truth states (sensor rate) to FILE.npz")
    ap.add_argument("--log-every", type=int, default=1, metavar="K", help="with --log: every K-th sample (default 1)")
    ap.add_argument("--resend-ms", type=float, default=200.0, metavar="MS",
                    help="lockstep: wall ms without an answer before the sample is sent again (default 200)")
    ap.add_argument("--hil-fault", type=_hil_fault, default=None, metavar="SPEC",
                    help="impair this side of the HIL link in simulated time (autopilot.mavlink.linkfault)")
    ap.add_argument("--fault-seed", type=int, default=0, help="seed of --hil-fault (default 0)")
    ap.add_argument("--spin-us", type=float, default=0.0, metavar="US",
                    help="poll for each answer for up to US microseconds before blocking (the launcher's lockstep "
                         "on two or more CPUs; autopilot.mavlink.shell.Receiver; default 0: block at once)")
    ap.add_argument("--profile", action="store_true",
                    help="account the loop's CPU per sample by stage (sensors, codec, syscalls, physics, battery, "
                         "log); printed at exit and written to --log as profile_us")
    return ap


def _hil_fault(text: str):
    try:
        return check_hil_fault(parse_fault(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _serve(srv: PhysicsServer, args: argparse.Namespace, stop: StopSignal) -> int:
    try:
        print(f"sim: {srv.af.name}, HIL on {args.hil}, waiting for the flight stack", flush=True)
        announce(READY, args.hil)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        if not srv.wait_for_peer(args.link_timeout, stop):
            return stop.exit_code
        print(f"sim: linked to {srv.peer[0]}:{srv.peer[1]}", flush=True)
        announce(LINKED, f"{srv.peer[0]}:{srv.peer[1]}")
        srv.run(args.duration, stop)
    except (TimeoutError, PeerGone) as exc:
        print(f"sim: error: {exc}", file=sys.stderr, flush=True)
        return 1
    return stop.exit_code


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop = StopSignal()
    try:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration must be positive, got {args.duration!r}")
        srv = PhysicsServer(args.airframe, args.hil, args.physics_rate, args.sensor_rate, args.speed,
                            start=tuple(args.start), position_rate=args.position_rate, seed=args.seed,
                            noise=args.noise, inertia_scale=args.inertia_scale,
                            start_quaternion=tuple(args.start_quaternion), airborne=args.airborne,
                            disturbance=args.disturbance, truth_rate=args.truth_rate, home=args.home,
                            position_source=args.position, battery_capacity_ah=args.battery_capacity,
                            wind=args.wind, gusts=args.gusts, gnss_rate=args.gnss_rate,
                            resend_ms=args.resend_ms, hil_fault=args.hil_fault, fault_seed=args.fault_seed,
                            spin_us=args.spin_us, faults=args.fault)
        if not (math.isfinite(args.resend_ms) and 0.1 <= args.resend_ms <= 10_000):
            raise ValueError(f"--resend-ms must be in [0.1, 10000], got {args.resend_ms!r}")
        if args.log_every < 1:
            raise ValueError(f"--log-every must be >= 1, got {args.log_every}")
        srv.log_every = args.log_every
        if args.profile:
            srv.clock = StageClock(STAGES)
    except (ValueError, AirframeError, TrimError) as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    try:
        code = _serve(srv, args, stop)
    finally:
        stop.ignore_further()
        srv.close()
        if args.log:
            srv.save_log(args.log)
    print(f"sim: {srv.samples} samples, {srv.resends} resends, {srv.dropped} datagrams dropped"
          + (f", {srv.stale} stale answers" if srv.stale else "")
          + (f", {srv.receiver.spin_summary()}" if srv.receiver.spin_s else "")
          + ("" if srv.hil_fault is None else ", HIL fault " + ", ".join(
              f"{k} {v}" for k, v in srv.hil_fault.counts.items() if v)), flush=True)
    for line in srv.faults.describe():
        print(f"sim: actuator fault at {line.removeprefix('t = ')}", flush=True)
    if srv.clock is not None:
        print("sim: CPU per sample, us: " + ", ".join(f"{k} {v:.1f}" for k, v in srv.clock.split_us().items()),
              flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
