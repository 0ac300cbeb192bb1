"""``python -m autopilot``: the flight-control process of the SITL.

It knows only its *belief* airframe and what arrives over its links; its logic never reads the
wall clock (only the link timeouts do). One UDP socket serves every link, told apart by the
sender's address:

- **HIL** (``--hil udpout:127.0.0.1:4560``, the physics): each datagram is one sensor sample
  (``sim.hil``: the position source ODOMETRY on position samples, the ground-truth
  HIL_STATE_QUATERNION, the HIL_SENSOR). The estimator (``autopilot.estimator``) fuses it; at
  the control rate (``--rate``, on simulation time) the flight modes (``autopilot.modes``) give
  a setpoint, the controller a wrench, the allocation the actuators. Every sample is answered
  with one HIL_ACTUATOR_CONTROLS stamped with its ``time_usec`` (between control ticks the last
  command is repeated). A sample received twice (the physics re-sent it) gets the same answer
  again and changes nothing.
- **GCS and API** (``--gcs udpout:127.0.0.1:14550``, ``--api udpout:127.0.0.1:14540``, PX4's
  ports: QGroundControl/MAVProxy listen on 14550, MAVSDK on 14540): HEARTBEAT at 1 Hz with
  PX4 custom modes; LOCAL_POSITION_NED and ATTITUDE (the estimate) at 50 Hz of simulation time;
  STATUSTEXT for every event and rejection. COMMAND_LONG / COMMAND_INT (COMPONENT_ARM_DISARM,
  NAV_TAKEOFF, NAV_LAND, DO_SET_MODE) are answered with COMMAND_ACK; SET_POSITION_TARGET_LOCAL_NED
  and SET_ATTITUDE_TARGET feed OFFBOARD. Target system/component 0 (broadcast) is accepted.
  NAV_TAKEOFF's param7 is the altitude above home, or (PX4 / QGroundControl / MAVSDK semantics)
  an AMSL altitude when it lies above the home's AMSL altitude; NaN -> the take-off altitude.

Feedback: the estimate (default), or ``--truth``: the ground truth HIL_STATE_QUATERNION (for
A/B checks; its ~1 cm and 1 cm/s quantization moves the `eight` metrics by < 0.5 %).

``--scenario NAME`` flies one of ``autopilot.references`` from the first sample (armed at once,
disarmed by the reference's schedule): batch runs and benchmarks. Without it the vehicle waits
disarmed for a GCS. Datagrams that are not MAVLink, fail their CRC, come from an unknown
address, are for another system, or carry NaN or unknown messages are dropped and counted.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import socket
import sys
import time
from typing import Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.allocation import Allocator, AllocationError
from autopilot.control import CONTROLLERS, make_controller
from autopilot.estimator import Estimator, EstimatorConfig, ImuSample, PositionSample
from autopilot.hil_link import ORIGIN, ActuatorMap, HilError, geodetic_to_local, parse_endpoint, sigterm_as_interrupt
from autopilot.messages import VehicleState, WrenchSetpoint
from autopilot.gcs_link import GcsLink
from autopilot.modes import ACCEPTED, DENIED, FAILED, SEV_INFO, Commander, CommanderConfig, Mode, Result
from autopilot.parameters import Parameters
from autopilot.references import REFERENCES, build_reference
from autopilot.rotation import quat_to_rot, rot_to_euler
from autopilot.trajectory import SampledTrajectory, hold
from params import AirframeError, load_airframe
from params.parameters import ParameterError, read_parameter_file, write_parameter_file

_HIL_KINDS = ("HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY", "HEARTBEAT")
_G0 = 9.80665


def _finite(*values) -> bool:
    return all(math.isfinite(v) for v in values)


class FlightStack:
    def __init__(self, airframe: str, controller: str, hil: str, rate_hz: float = 250.0,
                 scenario: str | None = None, feedback: str = "estimator", gcs: Sequence[str] = (),
                 config: CommanderConfig | None = None, log: bool = False, local_port: int = 0,
                 params_file: str | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"--rate must be positive, got {rate_hz!r}")
        if feedback not in ("estimator", "truth"):
            raise ValueError(f"feedback must be 'estimator' or 'truth', got {feedback!r}")
        self.af = load_airframe(airframe)
        self.alloc = Allocator(self.af)
        self.ref = build_reference(scenario) if scenario is not None else None
        opts = self.ref.options_for(controller) if self.ref is not None else {}
        if controller == "loopshaping":
            opts["rate_hz"] = rate_hz
        self.af_file = self.af
        self.controller_name = controller
        self.scenario_options = dict(opts)
        self.params = Parameters(controller, self.af)
        for name, spec in [(s.name, s) for s in self.params.specs if s.kind == "controller"]:
            if spec.field in opts and spec.index is None:
                self.params.set(name, opts[spec.field])      # the scenario's option is the value flown
        self.params_file = params_file
        if params_file is not None and os.path.exists(params_file):
            for name, v in read_parameter_file(params_file).items():
                if name not in self.params:
                    raise ValueError(f"{params_file}: unknown parameter {name!r}")
                self.params.set(name, v)
        config = self.params.commander_config() if config is None else config
        self.af = self.params.belief_airframe(self.af_file)
        self.alloc = Allocator(self.af)
        self.ctrl = make_controller(controller, self.af, self.alloc, **{**self.params.controller_options(), **opts})
        if getattr(self.ctrl, "needs_airborne_start", False) and not (self.ref is not None and self.ref.airborne):
            raise ValueError(f"controller {controller!r} needs an airborne start (a scenario that starts "
                             "in the air)")
        self.feedback = feedback
        self.amap = ActuatorMap.of(self.af)
        self.period_us = int(round(1e6 / rate_hz))
        self.g = self.af.gravity_m_s2
        # 0.1 s of IMU averaged for the initial attitude (the vehicle is at rest at start-up); a
        # calibrated accelerometer: its residual bias prior 0.01 m/s^2 and a slow walk, so that a
        # hover (where a horizontal bias and a tilt look alike) blames the tilt, not the bias
        self.estimator = Estimator(EstimatorConfig(init_samples=max(1, int(round(0.1 * rate_hz))),
                                                   accel_bias_walk=1e-4, init_accel_bias_std=0.01),
                                   gravity=self.g)
        table = None
        if self.ref is not None:
            # the scenario is known in advance: its samples on the control grid, computed once
            n = int(self.ref.duration * 1e6) // self.period_us + 1
            table = SampledTrajectory(self.ref.trajectory, (k * self.period_us for k in range(n)))
        self.commander = Commander(config, self.ref, table)
        _, host, port = parse_endpoint(hil, ("udpout",))
        self.peer = (socket.gethostbyname(host), port)
        self.gcs_peers = []
        for url in gcs:
            _, h, p = parse_endpoint(url, ("udpout",))
            self.gcs_peers.append((socket.gethostbyname(h), p))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        local = all(a[0].startswith("127.") for a in [self.peer, *self.gcs_peers])
        try:
            self.sock.bind(("127.0.0.1" if local else "0.0.0.0", local_port))
        except OSError as exc:
            raise ValueError(f"cannot bind the MAVLink port {local_port}: {exc.strerror}") from None
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.gcs = GcsLink(self, self.gcs_peers, self._send)
        self.next_control_us = 0
        self.last_t_us = -1
        self.last_answer = b""
        self.cmd = (np.zeros(self.af.n_rotors), np.zeros(self.af.n_tilts), False)
        if self.ref is not None and self.ref.airborne:
            # an airborne start: hold the belief's hover trim while the estimator initializes
            trim = self.alloc.trim
            self.cmd = (trim.throttle_pct, trim.tilt_rad, True)
        self.state: VehicleState | None = None
        self.last_setpoint = None
        self.rotor_speed_cmd = np.zeros(self.af.n_rotors)
        self.idle_speed = np.array([r.motor.speed_min_rad_s for r in self.af.rotors])   # at 0 % throttle
        self.truth: VehicleState | None = None
        self._arming_seen = 0
        self.dropped = 0
        self.ticks = 0
        self.answered = 0
        self.duplicates = 0
        self.finished = False
        self.log = [] if log else None
        self._warm_up()

    # -- set-up -------------------------------------------------------------------------------
    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel before the link exists: a first sample
        must not wait on the compiler while the physics counts its timeouts."""
        state = VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),
                             quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))
        out = self.ctrl.update(state, self.ref.trajectory(0.0) if self.ref is not None else hold((0, 0, 0))(0.0))
        if isinstance(out, WrenchSetpoint):
            self.alloc.allocate(out.vector)
        else:
            self.alloc.from_actuators(out.rotor_speed_rad_s, out.tilt_rad)
        self.alloc.wrench_from_actuators(self.alloc.trim.rotor_speed_rad_s, self.alloc.trim.tilt_rad)
        self.amap.encode(self.mav, 0, np.zeros(self.af.n_rotors), np.zeros(self.af.n_tilts), False)
        est = Estimator(gravity=self.g)
        imu = ImuSample(0.0, np.array([0.0, 0.0, -self.g]), np.zeros(3), np.array([0.2, 0.0, 0.4]))
        est.update(imu, PositionSample(0.0, np.zeros(3), np.zeros(3)))
        est.update(ImuSample(0.004, imu.accel, imu.gyro, imu.mag), PositionSample(0.004, np.zeros(3), np.zeros(3)))
        est.state()
        self.ctrl.reset()

    # -- outgoing -----------------------------------------------------------------------------
    def _send(self, data: bytes, addr) -> None:
        self.sock.sendto(data, addr)

    def heartbeat(self, peers) -> None:
        b = self.gcs.heartbeat_msg().pack(self.mav)
        for p in peers:
            self.sock.sendto(b, p)

    # -- the HIL link ----------------------------------------------------------------------------
    def _truth_state(self, m, sensor) -> VehicleState:
        q = np.array(m.attitude_quaternion, dtype=float)
        q /= np.linalg.norm(q)
        f = np.array([m.xacc, m.yacc, m.zacc]) * (_G0 / 1000.0)
        return VehicleState(t=m.time_usec * 1e-6, position=geodetic_to_local(m.lat, m.lon, m.alt),
                            velocity=np.array([m.vx, m.vy, m.vz]) * 0.01, quaternion=q,
                            angular_velocity=np.array([m.rollspeed, m.pitchspeed, m.yawspeed]),
                            acceleration=quat_to_rot(q) @ f + np.array([0.0, 0.0, self.g]))

    def handle_hil(self, msgs) -> None:
        sensor = truth = pos = None
        for m in msgs:
            kind = m.get_type()
            if kind not in _HIL_KINDS or m.get_srcSystem() != 1:
                self.dropped += 1
            elif kind == "HEARTBEAT":
                if m.system_status == mavlink.MAV_STATE_POWEROFF:
                    self.finished = True            # the physics ended the run
            elif kind == "HIL_SENSOR":
                if _finite(m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro, m.xmag, m.ymag, m.zmag):
                    sensor = m
                else:
                    self.dropped += 1
            elif kind == "HIL_STATE_QUATERNION":
                if _finite(*m.attitude_quaternion, m.rollspeed, m.pitchspeed, m.yawspeed) and any(m.attitude_quaternion):
                    truth = m
                else:
                    self.dropped += 1
            elif kind == "ODOMETRY":
                if _finite(m.x, m.y, m.z, m.vx, m.vy, m.vz):
                    pos = m
                else:
                    self.dropped += 1
        if sensor is None:
            return
        t_us = sensor.time_usec
        if t_us == self.last_t_us:              # the physics re-sent the sample: same answer
            self.duplicates += 1
            self.sock.sendto(self.last_answer, self.peer)
            return
        if t_us < self.last_t_us:
            self.dropped += 1
            return
        self.last_t_us = t_us
        t = t_us * 1e-6
        imu = ImuSample(t, np.array([sensor.xacc, sensor.yacc, sensor.zacc]),
                        np.array([sensor.xgyro, sensor.ygyro, sensor.zgyro]),
                        np.array([sensor.xmag, sensor.ymag, sensor.zmag]))
        psample = (PositionSample(t, np.array([pos.x, pos.y, pos.z]), np.array([pos.vx, pos.vy, pos.vz]))
                   if pos is not None and pos.time_usec == t_us else None)
        try:
            self.estimator.update(imu, psample)
        except ValueError:
            self.dropped += 1
        # the truth is decoded only when it is flown on or logged (it costs ~15 us)
        truth_now = truth is not None and truth.time_usec == t_us
        self.truth = (self._truth_state(truth, sensor) if truth_now and (self.feedback == "truth" or self.log is not None)
                      else None)
        if self.feedback == "truth":
            if self.truth is None:
                raise HilError(f"sample t = {t:.6f} s has no ground truth: flying on the truth needs "
                               "HIL_STATE_QUATERNION on every sample (python -m sim --truth-rate = --sensor-rate)")
            self.state = self.truth
            self.commander.position_received(t)
        else:
            self.state = self.estimator.state() if self.estimator.initialized else None
            if psample is not None and self.state is not None:
                self.commander.position_received(t)
        if self.commander.home is None and self.state is not None and not self.commander.armed:
            self.commander.home = np.array(self.state.position)   # home once the estimate exists (PX4 too)
        if t_us >= self.next_control_us and self.state is not None:
            self._control(t, self.state)
            self.next_control_us = t_us + self.period_us
        thr, servo, armed = self.cmd
        self.last_answer = self.amap.encode(self.mav, t_us, thr, servo, armed).pack(self.mav)
        self.sock.sendto(self.last_answer, self.peer)
        self.answered += 1
        self.gcs.telemetry(t_us)

    def _control(self, t: float, state: VehicleState) -> None:
        com = self.commander
        if self.ref is not None and self.ticks == 0 and com.mode is Mode.DISARMED:
            com.start_trajectory(t, arm=True, state=state, clock_start=0.0)
        out = com.step(t, state)
        if com.arming_count != self._arming_seen:            # a new arming: fresh controller state
            self._arming_seen = com.arming_count
            self.ctrl.reset()
        n_r, n_t = self.af.n_rotors, self.af.n_tilts
        self.last_setpoint = None if out.idle else out.setpoint
        if out.idle:
            self.ctrl.reset()
            self.cmd = (np.zeros(n_r), np.zeros(n_t), out.armed)
            self.rotor_speed_cmd = self.idle_speed if out.armed else np.zeros(n_r)
        else:
            u = self.ctrl.update(state, out.setpoint)
            try:
                if isinstance(u, WrenchSetpoint):
                    a = self.alloc.allocate(u.vector)
                else:
                    a = self.alloc.from_actuators(u.rotor_speed_rad_s, u.tilt_rad)
            except AllocationError:
                return                   # keep the last command: a NaN from a bad sample is not flown
            self.cmd = (a.throttle_pct, a.servo_command_rad, True)
            self.rotor_speed_cmd = a.rotor_speed_rad_s
        self.ticks += 1
        if self.log is not None:
            tr = self.truth
            sp = out.setpoint
            self.log.append((t, com.mode.value, state.position, state.velocity, state.quaternion,
                             np.full(3, np.nan) if tr is None else tr.position,
                             np.full(4, np.nan) if tr is None else tr.quaternion,
                             sp.position, sp.rotation, self.cmd[0], self.cmd[1], self.cmd[2]))

    # -- parameters -------------------------------------------------------------------------------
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
        except (ParameterError, ValueError, AllocationError) as exc:
            ps.values[name] = old
            self._apply_parameters(spec.kind)
            return str(exc)
        return ""

    def _apply_parameters(self, kind: str) -> None:
        if kind == "commander":
            self.commander.cfg = self.params.commander_config()
            return
        if kind == "belief":
            self.af = self.params.belief_airframe(self.af_file)
            self.alloc = Allocator(self.af)
        opts = {**self.params.controller_options(), **self.scenario_options}
        self.ctrl = make_controller(self.controller_name, self.af, self.alloc, **opts)

    def save_parameters(self) -> Result:
        if self.params_file is None:
            return self.gcs._reject(DENIED, "save: no parameter file (--params FILE)")
        try:
            write_parameter_file(self.params_file, self.params.values)
        except OSError as exc:
            return self.gcs._reject(FAILED, f"save failed: {exc.strerror}"[:50])
        self.commander.say(SEV_INFO, "parameters saved")
        return Result(ACCEPTED)

    def load_parameters(self) -> Result:
        if self.params_file is None:
            return self.gcs._reject(DENIED, "load: no parameter file (--params FILE)")
        try:
            values = read_parameter_file(self.params_file)
        except ParameterError as exc:
            return self.gcs._reject(FAILED, str(exc)[-50:])
        for name, v in values.items():
            err = self.set_parameter(name, v) if name in self.params else f"unknown parameter {name}"
            if err:
                return self.gcs._reject(FAILED, err[:50])
        self.commander.say(SEV_INFO, f"{len(values)} parameters loaded")
        return Result(ACCEPTED)

    # -- the loop ---------------------------------------------------------------------------------
    def handle(self, data: bytes, addr) -> None:
        hil = addr == self.peer
        if not hil and addr not in self.gcs_peers:
            self.dropped += 1                 # not one of our links
            return
        try:
            msgs = self.rx.parse_buffer(data) or []
        except Exception:                     # pymavlink raises on some malformed frames
            self.dropped += 1
            return
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if len(good) != len(msgs):
            self.dropped += len(msgs) - len(good)
        if not good:
            return
        if hil:
            self.handle_hil(good)
        else:
            self.gcs.handle(good, addr)

    def run(self, link_timeout: float, idle_timeout: float) -> None:
        linked = False
        t_start = time.monotonic()      # wall clock only for the link timeouts
        last_rx = t_start
        self.sock.settimeout(0.2)
        while True:
            try:
                data, addr = self.sock.recvfrom(4096)
            except socket.timeout:
                now = time.monotonic()
                if not linked:
                    if now - t_start > link_timeout:
                        raise TimeoutError(f"no physics on {self.peer[0]}:{self.peer[1]} within {link_timeout:g} s")
                    self.heartbeat([self.peer, *self.gcs_peers])
                    continue
                if now - last_rx > idle_timeout:
                    return               # the physics stopped sending: the run is over
                continue
            if addr == self.peer:
                linked = True
                last_rx = time.monotonic()
            self.handle(data, addr)
            if self.finished:
                return

    def save_log(self, path: str) -> None:
        cols = list(zip(*self.log)) if self.log else [[]] * 12
        names = ("t", "mode", "position", "velocity", "quaternion", "truth_position", "truth_quaternion",
                 "setpoint_position", "setpoint_rotation", "throttle_pct", "tilt_cmd_rad", "armed")
        np.savez_compressed(path, **{n: np.array(c) for n, c in zip(names, cols)}, dropped=self.dropped,
                            duplicates=self.duplicates, airframe=np.array(self.af.name))


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m autopilot", description="tiltsitl flight-control process.")
    ap.add_argument("--airframe", default="tiltarm", help="belief airframe name or file (default: tiltarm)")
    ap.add_argument("--controller", default="geometric", help=", ".join(CONTROLLERS))
    ap.add_argument("--scenario", help="fly this reference from the first sample (" + ", ".join(REFERENCES)
                    + "); without it, wait for a GCS")
    ap.add_argument("--hil", default="udpout:127.0.0.1:4560", help="physics endpoint (default: udpout:127.0.0.1:4560)")
    ap.add_argument("--gcs", action="append", default=[], metavar="udpout:HOST:PORT",
                    help="a ground station / API endpoint (repeatable; PX4: 14550 GCS, 14540 MAVSDK)")
    ap.add_argument("--rate", type=float, default=250.0, help="control rate in Hz of simulation time (default 250)")
    fb = ap.add_mutually_exclusive_group()
    fb.add_argument("--feedback", choices=["estimator", "truth"], default="estimator",
                    help="state fed back (default: estimator)")
    fb.add_argument("--truth", action="store_const", const="truth", dest="feedback",
                    help="fly on the ground truth (same as --feedback truth)")
    ap.add_argument("--local-port", type=int, default=0,
                    help="local UDP port every link sends from and listens on (default: any free port)")
    ap.add_argument("--takeoff-alt", type=float, help="NAV_TAKEOFF altitude without one, m (sets MIS_TAKEOFF_ALT; default 2.5)")
    ap.add_argument("--params", metavar="FILE", help="parameter file: loaded at start if it exists, written by "
                    "MAV_CMD_PREFLIGHT_STORAGE (NAME VALUE lines)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the physics (default 30)")
    ap.add_argument("--idle-timeout", type=float, default=10.0,
                    help="s of silence after the link is up that ends the run (default 10)")
    ap.add_argument("--log", metavar="FILE.npz", help="write estimate, truth, setpoints and commands per control tick")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    sigterm_as_interrupt()
    try:
        fs = FlightStack(args.airframe, args.controller, args.hil, args.rate, args.scenario, args.feedback,
                         args.gcs, None, log=bool(args.log), local_port=args.local_port, params_file=args.params)
        if args.takeoff_alt is not None:
            err = fs.set_parameter("MIS_TAKEOFF_ALT", args.takeoff_alt)
            if err:
                raise ValueError(f"--takeoff-alt: {err}")
    except (ValueError, AirframeError, AllocationError, OSError, ParameterError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"autopilot: {fs.af.name}, {args.controller} at {args.rate:g} Hz on the {args.feedback}, "
              f"{'scenario ' + args.scenario if args.scenario else 'waiting for a GCS'}, HIL to {args.hil}"
              + "".join(f", GCS to {g}" for g in args.gcs)
              + f", local port {fs.sock.getsockname()[1]}", flush=True)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        fs.run(args.link_timeout, args.idle_timeout)
    except (TimeoutError, HilError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        fs.sock.close()
        if args.log:
            fs.save_log(args.log)
    print(f"autopilot: {fs.answered} samples answered, {fs.ticks} control ticks, {fs.dropped} dropped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
