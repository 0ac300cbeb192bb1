"""The physics process's loop: the UDP shell of the world (``sim.world.World``), as
``autopilot.app`` is the flight core's. ``python -m sim`` (``sim.process``) builds it from a
``sim.world.WorldConfig`` and a :class:`LinkConfig`.

It owns simulation time. Lockstep (default): for each sensor sample at time t it sends one
datagram (``autopilot.mavlink.hil``: the motion-capture source ODOMETRY on position samples, the
GNSS fix HIL_GPS on fix samples, the ground-truth HIL_STATE_QUATERNION, BATTERY_STATUS at 10 Hz,
the HIL_SENSOR) to the flight stack, waits for the HIL_ACTUATOR_CONTROLS stamped t, then flies
those commands to the next sample. A reply that does not come within the re-send period makes it
send the sample again (a lost datagram never stalls the loop silently; re-sends are counted); a
flight stack whose port has closed (its process died) ends the run with exit 1 and a message.
In real time (``speed``) it paces itself to the wall clock times the speed instead and keeps the
last actuator command when a reply is late.

Stopping: SIGINT / SIGTERM end the run after the current sample (``autopilot.mavlink.shell``);
the truth log is written atomically on every exit path, complete to the last sample simulated.
Datagrams that are not MAVLink, fail the CRC, carry other messages, or hold NaN / out-of-range
actuator values are dropped and counted. This process imports from the flight stack only the
rotation maths and ``autopilot.mavlink``.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from autopilot.mavlink import hil
from autopilot.mavlink.dialect import SIM_COMPONENT, mavlink, packer
from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.linkfault import HIL_FAULT_PHYSICS, HilImpairment
from autopilot.mavlink.shell import PeerProbe, Receiver, StageClock, StopSignal, atomic_savez, udp_socket
from autopilot.mavlink.wire import Framer
from params.faults import FaultError, check_faults
from sim.config import LinkConfig
from sim.wind import MAX_WIND_M_S
from sim.world import Measurement, WorldConfig, whole_ratio

#: real-time pacing: the longest spin on the clock before a sample's deadline, and its largest
#: share of the wall period (a spin is a CPU held: a SITL beside others, or several vehicles, on
#: a small machine must leave them theirs); the lateness it buys: ``BENCHMARKS.md``
SPIN_S, SPIN_SHARE = 0.0002, 0.125
#: the physics' stages under ``--profile`` (``physics``: wind, disturbance and the RK4 steps)
STAGES = ("sensors", "codec", "syscalls", "log", "physics", "battery")
_ZERO3 = (0.0, 0.0, 0.0)


class PeerGone(RuntimeError):
    """The flight stack's process is gone (its UDP port is closed)."""


class PhysicsServer:
    """The UDP shell of the world (``sim.world.World``), as ``autopilot.app`` is the flight
    core's: it encodes each :class:`~sim.world.Measurement` as the HIL datagram, waits for the
    answer, flies its commands, paces real time, logs, counts."""

    def __init__(self, world: WorldConfig, link: LinkConfig):
        """``world``: the world to simulate; ``link``: the HIL link (its URL, lockstep or real
        time, the re-send and impairment settings). BadInput (the airframe's and the trim's errors
        are) for a configuration that cannot run, before any socket is opened."""
        self.config = world.check()
        self.link = link.check()
        self.world = world.build()
        self.af = self.world.af
        self.p = self.world.p
        self.amap = hil.ActuatorMap.of(self.af)
        self.truth_every = whole_ratio(world.sensor_rate_hz, world.truth_rate, "sensor", "truth")
        self.period_us = self.world.period_us
        self.speed = link.speed
        #: real time: the spin before each deadline (:func:`_wait_until`), seconds of wall
        self.spin_s = 0.0 if self.speed is None else min(SPIN_S, SPIN_SHARE * self.period_us * 1e-6 / self.speed)
        self.resend = link.resend_ms / 1000.0
        self.reply_timeout = link.reply_timeout_s
        w = self.world
        self.commands = list(w.commands)             #: the last commands received (held until the next)
        self.armed = w.armed
        self._open(link.hil_url, link.spin_us)
        self.dropped = 0
        self.resends = 0
        self.stale = 0                             #: answers for an earlier sample (late, duplicated)
        self.samples = 0
        self.hil_fault = None if link.hil_fault is None else HilImpairment(link.hil_fault, link.fault_seed,
                                                                            HIL_FAULT_PHYSICS)
        self.lateness: list[float] = []
        self.clock: StageClock | None = None       #: ``--profile``: the loop's CPU by stage (:data:`STAGES`)
        self.run_wall_s = float("nan")
        #: keep the truth log (and the lateness) in memory for :meth:`save_log` (``--log``); off, the
        #: server's memory stays flat however long the run (``bench/memory.py``)
        self.logging = False
        self.log_every = 1                         #: log every k-th sample (``--log-every``)
        self.log_t: list[float] = []
        self.log_x: list[np.ndarray] = []
        self.log_battery: list[tuple[float, float, float, float]] = []
        self.log_wind: list[tuple[float, float, float]] = []
        self._warm_up()

    def _open(self, hil_url: str, spin_us: float) -> None:
        """The HIL socket, its receiver and codecs (no peer yet: the first HEARTBEAT names it)."""
        _, host, port = parse_endpoint(hil_url, ("udpin",))
        self.sock = udp_socket(host, port, hil_url)
        self.receiver = Receiver(self.sock, spin_s=spin_us * 1e-6)
        self.mav = packer(1, SIM_COMPONENT)
        self.framer = Framer(1, SIM_COMPONENT)     # the per-sample messages (autopilot.mavlink.wire)
        self.rx = hil.HilParser()
        self.peer = None
        self.probe: PeerProbe | None = None

    @property
    def thr(self) -> np.ndarray:
        """The motors' throttle commands (%) held (received, before any fault)."""
        return np.asarray(self.commands[:self.af.n_rotors])

    @property
    def tilt(self) -> np.ndarray:
        """The servos' commands (rad) held."""
        return np.asarray(self.commands[self.af.n_rotors:self.af.n_rotors + self.af.n_tilts])

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel before the link exists, so that no sample
        waits on the compiler while the flight stack is counting its timeouts."""
        self.world.warm_up()
        self.encode(self.world.measure(np.random.default_rng(0)))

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

    def sample_bytes(self) -> bytes:
        """The datagram of the current sample (the world's measurement at t_k, encoded)."""
        return self.encode(self.world.measure())

    def encode(self, m: Measurement) -> bytes:
        """A measurement as the HIL datagram (see ``autopilot.mavlink.hil``): the position source,
        the battery, the GNSS fix, the ground truth when due, the HIL_SENSOR."""
        t_us, x, o = m.t_us, self.world.x, m.imu
        clk = self.clock
        if clk is not None:
            clk.mark("sensors")
        parts = []
        if m.position is not None:
            parts.append(hil.encode_position(self.framer, t_us, m.position[0], m.position[1]))
        if m.battery:
            b = self.world.battery
            parts.append(hil.encode_battery(self.mav, b.voltage_v, b.current_a, b.consumed_mah, b.energy_wh_used,
                                            b.remaining).pack(self.mav))
        fx = m.gnss
        if fx is not None:
            parts.append(hil.encode_gps(self.mav, t_us, fx.fix_type, fx.lat_e7, fx.lon_e7, fx.alt_mm, fx.vel_ned_m_s,
                                        fx.eph_m, fx.epv_m, fx.satellites).pack(self.mav))
        if m.k % self.truth_every == 0:
            parts.append(hil.encode_truth(self.framer, t_us, x[0:3], x[3:6], x[6:10], x[10:13], o[0:3]))
        parts.append(hil.encode_sensor(self.framer, t_us, o[3:6], o[6:9], o[9:12], float(o[12])))
        if clk is not None:
            clk.mark("codec")
        return b"".join(parts)

    def _apply(self, v) -> bool:
        """A HIL_ACTUATOR_CONTROLS payload: its commands held for the coming period; False,
        nothing changed, if it is bad."""
        try:
            self.commands, self.armed = self.amap.values(v)
        except hil.HilError:
            self.dropped += 1
            return False
        return True

    def set_wind(self, name: str, value: float) -> bool:
        """A SIM_WIND_N/E/D change forwarded by the flight stack (PARAM_SET); False if refused."""
        axis = {"SIM_WIND_N": 0, "SIM_WIND_E": 1, "SIM_WIND_D": 2}.get(name)
        if axis is None or not (math.isfinite(value) and abs(value) <= MAX_WIND_M_S):
            return False
        self.world.set_wind_mean(axis, value)
        return True

    @property
    def wind(self):
        """The world's wind model (``sim.wind.Wind``)."""
        return self.world.wind

    def _reply_deadline(self, wall0: float, t_us: int) -> float:
        """Wall seconds to wait for a reply: the resend period in lockstep; in real time until
        shortly before the next sample is due (the pacing spins the rest, see _wait_until)."""
        if self.speed is None:
            return self.resend
        return max(0.0, wall0 + (t_us + self.period_us) * 1e-6 / self.speed
                   - self.spin_s - time.monotonic())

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

    def inject_failure(self, m) -> bool:
        """A MAV_CMD_INJECT_FAILURE the flight stack forwarded: its fault acts from this
        sample on; False (counted as dropped) if it does not fit the airframe."""
        w = self.world
        try:
            faults = check_faults(hil.failure_faults(m.param1, m.param2, m.param3, m.param4, self.af.n_rotors,
                                                     self.af.n_tilts, w.t, m.param5), self.af)
        except FaultError:
            return False
        for fault in faults:
            w.inject_fault(fault)
        return True

    def handle_datagram(self, data: bytes, addr, t_us: int) -> bool:
        """One datagram received while waiting for the answer to sample ``t_us``: True when it
        held that answer (applied). Anything else changes nothing but the counters (or the wind,
        for a valid SIM_WIND_N/E/D PARAM_SET)."""
        if not data:
            return False                   # a peer's liveness probe (``PeerProbe``): no message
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
        w = self.world
        try:
            for k in range(n_samples):
                if stop.is_set():
                    break
                t_us = k * self.period_us
                if self.speed is not None:
                    deadline = wall0 + t_us * 1e-6 / self.speed
                    _wait_until(deadline, self.spin_s)
                    if self.logging:
                        self.lateness.append(max(0.0, time.monotonic() - deadline))   # wake-up overshoot included
                sample = self.sample_bytes()
                self._send_sample(sample, t_us)
                if clk is not None:
                    clk.mark("syscalls")
                w.settle()      # the last period's battery drain, while the flight stack steps
                if clk is not None:
                    clk.mark("battery")
                logged = self.logging and k % self.log_every == 0
                if logged:
                    self.log_t.append(t_us * 1e-6)
                    self.log_x.append(w.x.copy())
                    b = w.battery
                    self.log_battery.append((b.voltage_v, b.current_a, b.power_w, b.remaining))
                if clk is not None:
                    clk.mark("log")
                self._await_reply(sample, t_us, wall0, stop)
                w.fly(self.commands, self.armed)
                if logged:
                    self.log_wind.append(_ZERO3 if w.air is None else tuple(w.air))     # the period's wind
                self.samples += 1
                if clk is not None:
                    clk.mark("physics")
                    clk.steps += 1
            w.settle()
        finally:
            self.run_wall_s = time.monotonic() - wall0
        self.power_off()

    def _send_sample(self, sample: bytes, t_us: int) -> None:
        if self.hil_fault is None:
            self.sock.sendto(sample, self.peer)
            return
        for data in self.hil_fault.send(t_us, sample):
            self.sock.sendto(data, self.peer)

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
        wind = list(self.log_wind)
        wind += [wind[-1] if wind else _ZERO3] * (len(self.log_t) - len(wind))   # a run ended in its last wait
        return atomic_savez(path, t=np.array(self.log_t), x=x, airframe=np.array(self.af.name),
                            battery_voltage_v=bat[:, 0], battery_current_a=bat[:, 1], battery_power_w=bat[:, 2],
                            battery_remaining=bat[:, 3],
                            wind_ned_m_s=np.array(wind) if wind else np.empty((0, 3)),
                            dropped=self.dropped, resends=self.resends, stale=self.stale,
                            hil_fault=np.array(json.dumps(self.hil_fault.counts if self.hil_fault else {})),
                            lateness_s=np.array(self.lateness),
                            profile_us=np.array(json.dumps({} if self.clock is None else self.clock.split_us())),
                            run_wall_s=self.run_wall_s, faults=np.array(self.world.faults.describe(), dtype=str))

    def close(self) -> None:
        self.sock.close()
        if self.probe is not None:
            self.probe.close()


def _wait_until(deadline: float, spin_s: float) -> None:
    """Real-time pacing: sleep until ``spin_s`` before the deadline, then spin on the clock.
    A plain ``time.sleep`` to the deadline overshoots by its wake-up latency (about 0.1 ms here,
    tens of ms on a virtual machine whose idle vCPU the host has descheduled); spinning through
    the last ``spin_s`` keeps each sample close to its deadline (the lateness figures:
    ``BENCHMARKS.md``)."""
    delay = deadline - time.monotonic()
    if delay > spin_s:
        time.sleep(delay - spin_s)
    while time.monotonic() < deadline:
        pass
