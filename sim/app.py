"""``python -m sim``: the physics process of the SITL.

It owns simulation time. Lockstep (default): for each sensor sample at time t it sends one
datagram (``sim.hil``: the position source ODOMETRY on position samples, the ground-truth
HIL_STATE_QUATERNION, the HIL_SENSOR) to the flight stack, waits for the HIL_ACTUATOR_CONTROLS
stamped t, then integrates the physics to the next sample. Sensor noise (``sim.sensors``) comes
from a generator seeded with ``--seed``. A reply that does not come within
``--resend-ms`` makes it send the sample again (a lost datagram never stalls the loop silently;
resends are counted). With ``--speed X`` it paces itself to the wall clock times X instead and
keeps the last actuator command when a reply is late.

Datagrams that are not MAVLink, fail the CRC, carry other messages, or hold NaN / out-of-range
actuator values are dropped and counted; the counters are printed at exit and written in the log.
"""

from __future__ import annotations

import argparse
import gc
import dataclasses
import math
import socket
import sys
import time
from typing import Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from params import AirframeError, load_airframe
from sim.dynamics import f, integrate
from autopilot.hil_link import ActuatorMap, HilError, parse_endpoint, sigterm_as_interrupt
from sim.hil import position_message, sensor_message, truth_message
from sim.model import initial_state, pack_input, pack_params
from sim.scenarios import DISTURBANCES, build_scenario
from sim.sensors import NoiseSpec, Sensors
from autopilot.allocation import Allocator


class PhysicsServer:
    """The lockstep / real-time loop around the pure physics."""

    def __init__(self, airframe: str, hil: str, physics_rate: float = 1000.0, sensor_rate: float = 250.0,
                 speed: float | None = None, resend_ms: float = 200.0, start=(0.0, 0.0, 0.0),
                 reply_timeout: float = 10.0, position_rate: float = 50.0, seed: int = 0,
                 noise: str = "default", inertia_scale: float = 1.0, start_from: str | None = None,
                 disturbance: str | None = None, truth_rate: float | None = None):
        af = load_airframe(airframe)
        if not (math.isfinite(inertia_scale) and 0.2 <= inertia_scale <= 5.0):
            raise ValueError(f"--inertia-scale must be in [0.2, 5], got {inertia_scale!r}")
        if inertia_scale != 1.0:
            af = dataclasses.replace(af, inertia_kg_m2=np.asarray(af.inertia_kg_m2) * inertia_scale)
        self.af = af
        self.p = pack_params(self.af)
        self.amap = ActuatorMap.of(self.af)
        self.sub = _whole_ratio(physics_rate, sensor_rate, "physics", "sensor")
        self.pos_every = _whole_ratio(sensor_rate, position_rate, "sensor", "position")
        self.truth_every = _whole_ratio(sensor_rate, position_rate if truth_rate is None else truth_rate,
                                        "sensor", "truth")
        self.sensors = Sensors(NoiseSpec.named(noise), np.random.default_rng(seed), self.af.gravity_m_s2)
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
        kind, host, port = parse_endpoint(hil, ("udpin",))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            raise ValueError(f"cannot bind {hil}: {exc.strerror} (port {port} in use?)") from None
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=mavlink.MAV_COMP_ID_SIM if hasattr(
            mavlink, "MAV_COMP_ID_SIM") else 200)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.peer = None
        self.thr = np.zeros(self.af.n_rotors)
        self.tilt = np.zeros(self.af.n_tilts)
        self.armed = False
        if start_from is not None:
            scenario = build_scenario(start_from)
            alloc = Allocator(self.af)             # the truth's own trim, for an airborne start
            self.x = scenario.initial_state(self.p, alloc)
            if scenario.airborne:                  # hold the trim until the first command
                trim = alloc.trim
                self.thr, self.tilt, self.armed = trim.throttle_pct, trim.tilt_rad, True
        else:
            self.x = initial_state(self.p, position=start)
        self.u = pack_input(self.p, self.thr, self.tilt, armed=self.armed)
        self.dropped = 0
        self.resends = 0
        self.samples = 0
        self.lateness: list[float] = []
        self.run_wall_s = float("nan")
        self.t_now = 0.0
        self.log_t: list[float] = []
        self.log_x: list[np.ndarray] = []
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel before the link exists, so that no sample
        waits on the compiler while the flight stack is counting its timeouts."""
        xdot = f(0.0, self.x, self.u, self.p)
        integrate(self.x, self.u, self.dt, 1, self.p)
        self._sample_bytes(0, np.random.default_rng(0))

    def _datagrams(self, timeout: float):
        self.sock.settimeout(max(timeout, 1e-4))
        try:
            data, addr = self.sock.recvfrom(4096)
        except socket.timeout:
            return None, None
        return data, addr

    def _parse(self, data: bytes):
        try:
            return self.rx.parse_buffer(data) or []
        except Exception:          # pymavlink raises on malformed frames
            self.dropped += 1
            return []

    def wait_for_peer(self, timeout: float) -> None:
        t_end = time.monotonic() + timeout       # wall clock: only for the link timeout, not for logic
        while time.monotonic() < t_end:
            data, addr = self._datagrams(0.5)
            if data is None:
                continue
            for m in self._parse(data):
                if m.get_type() == "HEARTBEAT":
                    self.peer = addr
                    return
            self.dropped += 1
        raise TimeoutError(f"no flight stack said HEARTBEAT within {timeout:g} s")

    def _sample_bytes(self, k: int, rng: np.random.Generator | None = None) -> bytes:
        """The datagram of sample k (see ``sim.hil``); ``rng`` replaces the run's generator
        (the warm-up must not consume the seeded draws)."""
        t_us = k * self.period_us
        xdot = f(0.0, self.x, self.u, self.p)
        sensors = self.sensors if rng is None else Sensors(self.sensors.spec, rng, self.af.gravity_m_s2)
        parts = []
        if k % self.pos_every == 0:
            pos, vel = sensors.position(self.x)
            parts.append(position_message(self.mav, t_us, pos, vel).pack(self.mav))
        imu, specific_force = sensors.measure(self.x, xdot)
        if k % self.truth_every == 0:
            parts.append(truth_message(self.mav, t_us, self.x, specific_force).pack(self.mav))
        parts.append(sensor_message(self.mav, t_us, imu).pack(self.mav))
        return b"".join(parts)

    def _apply(self, msg) -> bool:
        try:
            thr, tilt, armed = self.amap.decode(msg)
        except HilError:
            self.dropped += 1
            return False
        self.thr, self.tilt, self.armed = thr, tilt, armed
        force, torque = self.disturbance(self.t_now) if self.disturbance is not None else ((0, 0, 0), (0, 0, 0))
        self.u = pack_input(self.p, thr, tilt, armed, force, torque)
        return True

    def run(self, duration: float) -> None:
        n_samples = int(math.floor(duration * 1e6 / self.period_us + 1e-9))
        wall0 = time.monotonic()
        for k in range(n_samples):
            t_us = k * self.period_us
            if self.disturbance is not None:
                force, torque = self.disturbance(t_us * 1e-6)
                self.u = pack_input(self.p, self.thr, self.tilt, self.armed, force, torque)
            if self.speed is not None:
                deadline = wall0 + t_us * 1e-6 / self.speed
                _wait_until(deadline)
                self.lateness.append(max(0.0, time.monotonic() - deadline))   # wake-up overshoot included
            sample = self._sample_bytes(k)
            self.sock.sendto(sample, self.peer)
            self.t_now = t_us * 1e-6
            self.log_t.append(self.t_now)
            self.log_x.append(self.x.copy())
            got = False
            # real time: wait for the reply until shortly before the next sample is due (the
            # pacing spins the rest, see _wait_until)
            deadline = (self.resend if self.speed is None else
                        max(0.0, wall0 + (t_us + self.period_us) * 1e-6 / self.speed
                            - min(SPIN_S, 0.5 * self.period_us * 1e-6 / self.speed) - time.monotonic()))
            t_wait = time.monotonic() + deadline
            t_give_up = time.monotonic() + self.reply_timeout
            while not got:
                data, addr = self._datagrams(t_wait - time.monotonic())
                if data is None:
                    if self.speed is not None:
                        break                      # real time: keep the last command
                    if time.monotonic() > t_give_up:
                        raise TimeoutError(f"the flight stack stopped answering at t = {t_us * 1e-6:.3f} s "
                                           f"({self.reply_timeout:g} s without a reply)")
                    self.resends += 1
                    self.sock.sendto(sample, self.peer)
                    t_wait = time.monotonic() + self.resend
                    continue
                if addr != self.peer:
                    self.dropped += 1
                    continue
                for m in self._parse(data):
                    kind = m.get_type()
                    if m.get_srcSystem() != 1 or kind not in ("HEARTBEAT", "HIL_ACTUATOR_CONTROLS"):
                        self.dropped += 1          # another system, or not a message of this link
                    elif kind == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_us:
                        got = self._apply(m) or got
            self.x, _ = integrate(self.x, self.u, self.dt, self.sub, self.p)
            self.samples += 1
        self.run_wall_s = time.monotonic() - wall0
        self.power_off()

    def power_off(self) -> None:
        """Tell the flight stack that the simulation is over: HEARTBEAT with MAV_STATE_POWEROFF
        (sent a few times: UDP may lose one)."""
        if self.peer is None:
            return
        b = self.mav.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                      mavlink.MAV_STATE_POWEROFF).pack(self.mav)
        for _ in range(3):
            self.sock.sendto(b, self.peer)


SPIN_S = 0.002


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
    ap.add_argument("--start-from", metavar="SCENARIO",
                    help="initial state of a scenario (position, attitude, airborne trim) instead of --start")
    ap.add_argument("--disturbance", help="external disturbance schedule (thesis section 4.3: 'disturbance')")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="wait for each actuator reply (default)")
    mode.add_argument("--speed", type=float, help="real time times SPEED (0.1-50) instead of lockstep")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    ap.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                    help="start position on the ground, NED m (default 0 0 0)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the flight stack (default 30)")
    ap.add_argument("--log", metavar="FILE.npz", help="write the truth states (sensor rate) to FILE.npz")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    sigterm_as_interrupt()
    try:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration must be positive, got {args.duration!r}")
        srv = PhysicsServer(args.airframe, args.hil, args.physics_rate, args.sensor_rate, args.speed,
                            start=tuple(args.start), position_rate=args.position_rate, seed=args.seed,
                            noise=args.noise, inertia_scale=args.inertia_scale, start_from=args.start_from,
                            disturbance=args.disturbance, truth_rate=args.truth_rate)
    except (ValueError, AirframeError) as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"sim: {srv.af.name}, HIL on {args.hil}, waiting for the flight stack", flush=True)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        srv.wait_for_peer(args.link_timeout)
        print(f"sim: linked to {srv.peer[0]}:{srv.peer[1]}", flush=True)
        srv.run(args.duration)
    except TimeoutError as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        srv.sock.close()
        if args.log and srv.log_x:
            np.savez_compressed(args.log, t=np.array(srv.log_t), x=np.array(srv.log_x),
                                airframe=np.array(srv.af.name), dropped=srv.dropped, resends=srv.resends,
                                lateness_s=np.array(srv.lateness), run_wall_s=srv.run_wall_s)
    print(f"sim: {srv.samples} samples, {srv.resends} resends, {srv.dropped} datagrams dropped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
