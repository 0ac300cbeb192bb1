"""``python -m autopilot``: the flight-control process of the SITL.

It knows only its *belief* airframe and what arrives over the HIL link. For every sensor sample
(HIL_SENSOR with the ground-truth ODOMETRY of the same ``time_usec``) it answers one
HIL_ACTUATOR_CONTROLS stamped with that time: the physics owns time, and this process follows
it (its logic never reads the wall clock; only the link timeout does). The controller runs at
``--rate`` on simulation time; between its ticks the last command is repeated.

Feedback: ``--feedback truth`` flies on the ground-truth ODOMETRY (the linear acceleration from
the accelerometer's specific force, R f + g e3). It is the only source so far; the estimator
(attitude from the IMU, position from a position source) comes with the rest of the SITL work.

What it flies: ``--scenario NAME``, one of the reference flights of ``autopilot.references``,
armed from t = 0 and disarmed when the reference says so. Datagrams that are not MAVLink, fail
their CRC, or are not for this link are dropped and counted.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import time
from typing import Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.allocation import Allocator, AllocationError
from autopilot.control import CONTROLLERS, make_controller
from autopilot.hil_link import ActuatorMap, parse_endpoint
from autopilot.messages import VehicleState, WrenchSetpoint
from autopilot.references import REFERENCES, build_reference
from autopilot.rotation import quat_to_rot
from params import AirframeError, load_airframe


class FlightStack:
    def __init__(self, airframe: str, controller: str, scenario: str, hil: str, rate_hz: float = 250.0):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"--rate must be positive, got {rate_hz!r}")
        self.af = load_airframe(airframe)
        self.alloc = Allocator(self.af)
        self.ref = build_reference(scenario)
        opts = self.ref.options_for(controller)
        if controller == "loopshaping":
            opts["rate_hz"] = rate_hz
        self.ctrl = make_controller(controller, self.af, self.alloc, **opts)
        if getattr(self.ctrl, "needs_airborne_start", False) and not self.ref.airborne:
            raise ValueError(f"controller {controller!r} needs an airborne start; scenario {scenario!r} "
                             "starts on the ground")
        self.amap = ActuatorMap.of(self.af)
        self.period_us = int(round(1e6 / rate_hz))
        _, host, port = parse_endpoint(hil, ("udpout",))
        self.peer = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if self.peer[0] in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.next_control_us = 0
        n_r, n_t = self.af.n_rotors, self.af.n_tilts
        self.cmd = (np.zeros(n_r), np.zeros(n_t), False)
        self.pending: dict[int, dict] = {}
        self.dropped = 0
        self.ticks = 0
        self.answered = 0
        self.g = self.af.gravity_m_s2
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load from cache) the controller's and the allocation's kernels before the
        link exists: a first sample must not wait on the compiler."""
        state = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),
                             quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))
        out = self.ctrl.update(state, self.ref.trajectory(0.0))
        if isinstance(out, WrenchSetpoint):
            self.alloc.allocate(out.vector)
        else:
            self.alloc.from_actuators(out.rotor_speed_rad_s, out.tilt_rad)
        self.alloc.wrench_from_actuators(self.alloc.trim.rotor_speed_rad_s, self.alloc.trim.tilt_rad)
        self.amap.encode(self.mav, 0, np.zeros(self.af.n_rotors), np.zeros(self.af.n_tilts), False)
        self.ctrl.reset()

    def heartbeat(self) -> None:
        hb = self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                       mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, mavlink.MAV_STATE_ACTIVE)
        self.sock.sendto(hb.pack(self.mav), self.peer)

    def _state(self, sensor, odo) -> VehicleState:
        q = np.array(odo.q, dtype=float)
        q /= np.linalg.norm(q)
        r = quat_to_rot(q)
        f = np.array([sensor.xacc, sensor.yacc, sensor.zacc])
        return VehicleState(t=odo.time_usec * 1e-6, position=np.array([odo.x, odo.y, odo.z]),
                            velocity=np.array([odo.vx, odo.vy, odo.vz]), quaternion=q,
                            angular_velocity=np.array([odo.rollspeed, odo.pitchspeed, odo.yawspeed]),
                            acceleration=r @ f + np.array([0.0, 0.0, self.g]))

    def _control(self, t_us: int, state: VehicleState) -> None:
        sp = self.ref.trajectory(t_us * 1e-6)
        out = self.ctrl.update(state, sp)
        try:
            if isinstance(out, WrenchSetpoint):
                a = self.alloc.allocate(out.vector)
            else:
                a = self.alloc.from_actuators(out.rotor_speed_rad_s, out.tilt_rad)
        except AllocationError:
            return                       # keep the last command: a NaN from a bad sample is not flown
        thr = a.throttle_pct if sp.armed else np.zeros(self.af.n_rotors)
        self.cmd = (thr, a.servo_command_rad, sp.armed)
        self.ticks += 1

    def _answer(self, t_us: int) -> None:
        thr, servo, armed = self.cmd
        msg = self.amap.encode(self.mav, t_us, thr, servo, armed)
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.answered += 1

    def handle(self, data: bytes) -> None:
        try:
            msgs = self.rx.parse_buffer(data) or []
        except Exception:
            self.dropped += 1
            return
        for m in msgs:
            kind = m.get_type()
            if kind not in ("HIL_SENSOR", "ODOMETRY"):
                self.dropped += 1
                continue
            values = [getattr(m, k) for k in (("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro")
                                             if kind == "HIL_SENSOR" else ("x", "y", "z", "vx", "vy", "vz"))]
            if not all(math.isfinite(v) for v in values):
                self.dropped += 1
                continue
            slot = self.pending.setdefault(m.time_usec, {})
            slot[kind] = m
            if len(slot) == 2:
                t_us = m.time_usec
                del self.pending[t_us]
                for old in [k for k in self.pending if k < t_us]:
                    del self.pending[old]
                if t_us >= self.next_control_us:
                    self._control(t_us, self._state(slot["HIL_SENSOR"], slot["ODOMETRY"]))
                    self.next_control_us = t_us + self.period_us
                self._answer(t_us)

    def run(self, link_timeout: float, idle_timeout: float) -> None:
        linked = False
        t_start = time.monotonic()      # wall clock only for the link timeouts
        last_rx = t_start
        while True:
            self.sock.settimeout(0.2)
            try:
                data, addr = self.sock.recvfrom(4096)
            except socket.timeout:
                now = time.monotonic()
                if not linked:
                    if now - t_start > link_timeout:
                        raise TimeoutError(f"no physics on {self.peer[0]}:{self.peer[1]} within {link_timeout:g} s")
                    self.heartbeat()
                    continue
                if now - last_rx > idle_timeout:
                    return               # the physics stopped sending: the run is over
                continue
            if addr != self.peer:
                self.dropped += 1
                continue
            linked = True
            last_rx = time.monotonic()
            self.handle(data)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m autopilot", description="tiltsitl flight-control process.")
    ap.add_argument("--airframe", default="tiltarm", help="belief airframe name or file (default: tiltarm)")
    ap.add_argument("--controller", default="geometric", help=", ".join(CONTROLLERS))
    ap.add_argument("--scenario", default="hover", help=", ".join(REFERENCES))
    ap.add_argument("--hil", default="udpout:127.0.0.1:4560", help="physics endpoint (default: udpout:127.0.0.1:4560)")
    ap.add_argument("--rate", type=float, default=250.0, help="control rate in Hz of simulation time (default 250)")
    ap.add_argument("--feedback", choices=["truth"], default="truth", help="state fed back (default: truth)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the physics (default 30)")
    ap.add_argument("--idle-timeout", type=float, default=10.0,
                    help="s of silence after the link is up that ends the run (default 10)")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        fs = FlightStack(args.airframe, args.controller, args.scenario, args.hil, args.rate)
    except (ValueError, AirframeError, AllocationError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"autopilot: {fs.af.name}, {args.controller} at {args.rate:g} Hz, scenario {args.scenario}, "
              f"HIL to {args.hil}", flush=True)
        fs.run(args.link_timeout, args.idle_timeout)
    except TimeoutError as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        fs.sock.close()
    print(f"autopilot: {fs.answered} samples answered, {fs.ticks} control ticks, {fs.dropped} dropped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
