"""``python -m autopilot``: the flight-control process of the SITL - only the process shell.

The flight stack itself is :class:`autopilot.core.FlightCore` (pure: no sockets, files or
clocks); this module wires it to UDP, keeps the link timeouts (the only use of the wall clock),
writes the log and parses the command line. One UDP socket serves every link, told apart by
the sender's address:

- **HIL** (``--hil udpout:127.0.0.1:4560``, the physics): each datagram is one sensor sample
  (``autopilot.mavlink.hil``: the position source ODOMETRY on position samples, the
  ground-truth HIL_STATE_QUATERNION, the HIL_SENSOR), decoded and handed to
  :meth:`FlightCore.step`; every sample is answered with one HIL_ACTUATOR_CONTROLS stamped with
  its ``time_usec`` (between control ticks the last command is repeated). A sample received
  twice (the physics re-sent it) gets the same answer again and changes nothing; an older one
  is dropped.
- **GCS and API** (``--gcs udpout:127.0.0.1:14550``, ``--gcs udpout:127.0.0.1:14540``, PX4's
  ports): ``autopilot.mavlink.gcs_link.GcsLink`` (telemetry, commands, offboard, PARAM, MISSION).

Feedback: the estimate (default), or ``--truth``: the ground truth HIL_STATE_QUATERNION (for
A/B checks; its ~1 cm and 1 cm/s quantization moves the `eight` metrics by < 0.5 %).
``--scenario NAME`` flies one of ``autopilot.references`` from the first sample (armed at once,
disarmed by the reference's schedule): batch runs and benchmarks. Without it the vehicle waits
disarmed for a GCS. Datagrams that are not MAVLink, fail their CRC, come from an unknown
address, are for another system, or carry NaN or unknown messages are dropped and counted.

Stopping: SIGINT / SIGTERM end the loop after the current datagram (a flag, never an
exception); the log (``--log``) is then written atomically and complete. The run also ends when
the physics says POWEROFF, falls silent for ``--idle-timeout``, or its port closes.
"""

from __future__ import annotations

import argparse
import gc
import os
import socket
import sys
import time
from typing import Sequence

import numpy as np

from autopilot.allocation import AllocationError
from autopilot.control import CONTROLLERS
from autopilot.core import FlightCore
from autopilot.estimator import ImuSample, PositionSample
from autopilot.mavlink import hil
from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.mavlink.shell import PeerProbe, StopSignal, atomic_savez, udp_socket
from autopilot.messages import VehicleState
from autopilot.references import REFERENCES
from autopilot.rotation import quat_to_rot
from params import AirframeError, load_airframe
from params.parameters import ParameterError, read_parameter_file, write_parameter_file


class ParameterFile:
    """The ``--params`` file behind PREFLIGHT_STORAGE (``NAME VALUE`` lines, written atomically)."""

    def __init__(self, path: str):
        self.path = path

    def save(self, values: dict) -> None:
        write_parameter_file(self.path, values)

    def load(self) -> dict:
        return read_parameter_file(self.path)


def truth_state(frame: hil.TruthFrame, g: float) -> VehicleState:
    """The flight stack's view of a decoded ground truth (acceleration = R f + g e3)."""
    return VehicleState(t=frame.time_usec * 1e-6, position=frame.position, velocity=frame.velocity,
                        quaternion=frame.quaternion, angular_velocity=frame.angular_velocity,
                        acceleration=quat_to_rot(frame.quaternion) @ frame.specific_force + np.array([0.0, 0.0, g]))


class FlightStackProcess:
    """The UDP shell around one :class:`FlightCore`."""

    def __init__(self, core: FlightCore, hil_url: str, gcs: Sequence[str] = (), local_port: int = 0,
                 params_file: str | None = None):
        self.core = core
        _, host, port = parse_endpoint(hil_url, ("udpout",))
        self.peer = (socket.gethostbyname(host), port)
        self.gcs_peers = []
        for url in gcs:
            _, h, p = parse_endpoint(url, ("udpout",))
            self.gcs_peers.append((socket.gethostbyname(h), p))
        local = all(a[0].startswith("127.") for a in [self.peer, *self.gcs_peers])
        host = "127.0.0.1" if local else "0.0.0.0"
        self.sock = udp_socket(host, local_port, f"the MAVLink port {host}:{local_port}")
        self.probe = PeerProbe(self.peer)
        self.mav = packer(1, 1)
        self.rx = parser()
        self.amap = hil.ActuatorMap.of(core.af)
        self.gcs = GcsLink(core, self.gcs_peers, self.sock.sendto, self.mav,
                           ParameterFile(params_file) if params_file is not None else None)
        self.last_answer = b""
        self.dropped = 0
        self.answered = 0
        self.duplicates = 0
        self.finished = False
        self.amap.encode(self.mav, 0, np.zeros(core.af.n_rotors), np.zeros(core.af.n_tilts), False)   # warm-up

    @property
    def dropped_total(self) -> int:
        return self.dropped + self.gcs.dropped + self.core.rejected_samples

    def heartbeat(self, peers) -> None:
        b = self.gcs.heartbeat_msg().pack(self.mav)
        for p in peers:
            self.sock.sendto(b, p)

    # -- the HIL link ---------------------------------------------------------------------------
    def _decode(self, msgs):
        """(sensor, position, truth message) of one datagram; the rest is dropped and counted."""
        sensor = truth = pos = None
        for m in msgs:
            kind = m.get_type()
            if kind not in hil.PHYSICS_MESSAGES or m.get_srcSystem() != 1:
                self.dropped += 1
            elif kind == "HEARTBEAT":
                if m.system_status == mavlink.MAV_STATE_POWEROFF:
                    self.finished = True            # the physics ended the run
            elif kind == "HIL_STATE_QUATERNION":
                truth = m                           # decoded only when it is used (it costs ~15 us)
            else:
                try:
                    if kind == "HIL_SENSOR":
                        sensor = hil.decode_sensor(m)
                    else:
                        pos = hil.decode_position(m)
                except hil.HilError:
                    self.dropped += 1
        return sensor, pos, truth

    def handle_hil(self, msgs) -> None:
        sensor, pos, truth_msg = self._decode(msgs)
        if sensor is None:
            return
        core = self.core
        t_us = sensor.time_usec
        if t_us == core.t_us:                   # the physics re-sent the sample: same answer
            self.duplicates += 1
            self.sock.sendto(self.last_answer, self.peer)
            return
        if t_us < core.t_us:
            self.dropped += 1
            return
        t = t_us * 1e-6
        imu = ImuSample(t, sensor.accel, sensor.gyro, sensor.mag)
        psample = (PositionSample(t, pos.position, pos.velocity) if pos is not None and pos.time_usec == t_us
                   else None)
        truth = None
        if truth_msg is not None and truth_msg.time_usec == t_us and core.needs_truth:
            try:
                truth = truth_state(hil.decode_truth(truth_msg), core.g)
            except hil.HilError:
                self.dropped += 1
        out = core.step(t_us, imu, psample, truth)
        self.last_answer = self.amap.encode(self.mav, t_us, out.throttle_pct, out.servo_cmd_rad,
                                            out.armed).pack(self.mav)
        self.sock.sendto(self.last_answer, self.peer)
        self.answered += 1
        self.gcs.telemetry(t_us)

    # -- the loop -------------------------------------------------------------------------------
    def handle(self, data: bytes, addr) -> None:
        is_hil = addr == self.peer
        if not is_hil and addr not in self.gcs_peers:
            self.dropped += 1                 # not one of our links
            return
        good, bad = parse_datagram(self.rx, data)
        self.dropped += bad
        if not good:
            return
        if is_hil:
            self.handle_hil(good)
        else:
            self.gcs.handle(good, addr)

    def run(self, link_timeout: float, idle_timeout: float, stop: StopSignal) -> None:
        """Serve until the physics ends the run, falls silent or closes its port, or ``stop``."""
        linked = False
        t_start = time.monotonic()      # wall clock only for the link timeouts
        last_rx = t_start
        self.sock.settimeout(0.2)
        while not stop.is_set():
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                now = time.monotonic()
                if not linked:
                    if now - t_start > link_timeout:
                        raise TimeoutError(f"no physics on {self.peer[0]}:{self.peer[1]} within {link_timeout:g} s")
                    self.heartbeat([self.peer, *self.gcs_peers])
                    continue
                if now - last_rx > idle_timeout:
                    return               # the physics stopped sending: the run is over
                if self.probe.gone():
                    print("autopilot: the physics is gone (its port is closed): the run is over", flush=True)
                    return
                continue
            if addr == self.peer:
                linked = True
                last_rx = time.monotonic()
            self.handle(data, addr)
            if self.finished:
                return

    def save_log(self, path: str) -> str:
        return atomic_savez(path, **self.core.log_arrays(), dropped=self.dropped_total, duplicates=self.duplicates,
                            airframe=np.array(self.core.af.name))

    def close(self) -> None:
        self.sock.close()
        self.probe.close()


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
    ap.add_argument("--takeoff-alt", type=float,
                    help="NAV_TAKEOFF altitude without one, m (sets MIS_TAKEOFF_ALT; default 2.5)")
    ap.add_argument("--params", metavar="FILE", help="parameter file: loaded at start if it exists, written by "
                    "MAV_CMD_PREFLIGHT_STORAGE (NAME VALUE lines)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the physics (default 30)")
    ap.add_argument("--idle-timeout", type=float, default=10.0,
                    help="s of silence after the link is up that ends the run (default 10)")
    ap.add_argument("--log", metavar="FILE.npz", help="write estimate, truth, setpoints and commands per control tick")
    return ap


def build_flight_stack(args: argparse.Namespace) -> FlightStackProcess:
    """The flight core and its process shell from the command line's arguments."""
    values = {}
    if args.params is not None and os.path.exists(args.params):
        values = read_parameter_file(args.params)
    try:
        core = FlightCore(load_airframe(args.airframe), args.controller, args.rate, args.scenario, args.feedback,
                          log=bool(args.log), parameters=values)
    except ValueError as exc:
        if values and "unknown parameter" in str(exc):
            raise ValueError(f"{args.params}: {exc}") from None
        raise
    if args.takeoff_alt is not None:
        err = core.set_parameter("MIS_TAKEOFF_ALT", args.takeoff_alt)
        if err:
            raise ValueError(f"--takeoff-alt: {err}")
    return FlightStackProcess(core, args.hil, args.gcs, args.local_port, args.params)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop = StopSignal()
    try:
        fs = build_flight_stack(args)
    except (ValueError, AirframeError, AllocationError, OSError, ParameterError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    code = 0
    try:
        print(f"autopilot: {fs.core.af.name}, {args.controller} at {args.rate:g} Hz on the {args.feedback}, "
              f"{'scenario ' + args.scenario if args.scenario else 'waiting for a GCS'}, HIL to {args.hil}"
              + "".join(f", GCS to {g}" for g in args.gcs)
              + f", local port {fs.sock.getsockname()[1]}", flush=True)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        fs.run(args.link_timeout, args.idle_timeout, stop)
        code = stop.exit_code
    except (TimeoutError, ValueError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        stop.ignore_further()
        fs.close()
        if args.log:
            fs.save_log(args.log)
    print(f"autopilot: {fs.answered} samples answered, {fs.core.ticks} control ticks, {fs.dropped_total} dropped",
          flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
