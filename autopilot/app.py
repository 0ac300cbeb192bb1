"""``python -m autopilot``: the flight-control process of the SITL - only the process shell.

The flight stack itself is :class:`autopilot.core.FlightCore` (pure: no sockets, files or
clocks); this module wires it to UDP, keeps the link timeouts (with the signing start timestamp,
the only uses of the wall clock), writes the log and parses the command line. One UDP socket
serves every link, told apart by the sender's address:

- **HIL** (``--hil udpout:127.0.0.1:4560``, the physics): each datagram is one sensor sample
  (``autopilot.mavlink.hil``: the position source ODOMETRY on position samples, the
  ground-truth HIL_STATE_QUATERNION, the HIL_SENSOR), decoded and handed to
  :meth:`FlightCore.step`; every sample is answered with one HIL_ACTUATOR_CONTROLS stamped with
  its ``time_usec`` (between control ticks the last command is repeated). A sample received
  twice (the physics re-sent it) gets the same answer again and changes nothing; an older one
  is dropped.
- **GCS and API** (``--gcs udpout:127.0.0.1:14550``, ``--gcs udpout:127.0.0.1:14540``, PX4's
  ports): ``autopilot.mavlink.gcs_link.GcsLink`` (telemetry, commands, offboard, PARAM, MISSION).
  ``--signing-key FILE``: MAVLink 2 signing on these links (``autopilot.mavlink.signing``).
- ``--hil-fault SPEC``: this side's HIL sends go through a seeded impairment in simulated time
  (``autopilot.mavlink.linkfault.HilImpairment``); a duplicate or re-sent sample is answered
  again, a stale one dropped.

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
import json
import math
import os
import socket
import sys
import time
from typing import Sequence

import numpy as np

from autopilot.core import FlightCore
from autopilot.mavlink import hil
from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from autopilot.mavlink.wire import Framer
from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.mavlink.linkfault import HIL_FAULT_FLIGHT_STACK, FaultSpec, HilImpairment, hil_fault_argument
from autopilot.mavlink.signing import timestamp_of
from autopilot.mavlink.tlog import TlogWriter
from autopilot.mavlink.ftp import VirtualTree
from autopilot.mavlink.logfiles import LogDirectory
from autopilot.mavlink.metadata import metadata_files
from autopilot.logger import FlightLogger
from autopilot.control.registry import LAW_BUDGET_SHARE
from autopilot.mavlink.shell import (LawBudget, PeerProbe, Receiver, StageClock, StopSignal, atomic_savez,
                                     udp_socket)
from autopilot.messages import VehicleState
from autopilot.navigation import SOURCES
from params.cli import fault_text, home as home_type, parameter_assignment, vector3
from autopilot.references import REFERENCES
from autopilot.rotation import quat_to_rot
from params import load_airframe
from params.errors import BadInput, UnknownParameter, command_failed
from params.runconfig import read_run_config
from params.signing import read_key, write_key
from params.parameters import UnknownParameterName, read_parameter_file, write_parameter_file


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


#: the flight stack's stages under ``--profile`` (``other``: the core's own bookkeeping, the log)
STAGES = ("syscalls", "codec", "estimator", "modes", "controller", "allocation", "other", "gcs")
MAX_SAMPLE_STEP_US = 1_000_000    #: a sample more than 1 s after the last one (or the first after 1 s) is refused


class FlightStackProcess:
    """The UDP shell around one :class:`FlightCore`."""

    def __init__(self, core: FlightCore, hil_url: str, gcs: Sequence[str] = (), local_port: int = 0,
                 params_file: str | None = None, sysid: int = 1, tlogs: Sequence[str] = (),
                 hil_fault: FaultSpec | None = None, fault_seed: int = 0, ulog: str | None = None,
                 log_root: str | None = None):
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
        self.mav = packer(1, 1)                  # the HIL link (its own port per instance): system 1
        self.framer = Framer(1, 1)               # its per-sample answers (autopilot.mavlink.wire)
        self.gcs_mav = packer(sysid, 1)
        self.hil_rx = hil.HilParser()
        self.gcs_rx = parser()                   # its own parser: signing state is the GCS links' only
        self.amap = hil.ActuatorMap.of(core.af)
        self.hil_fault = (None if hil_fault is None
                          else HilImpairment(hil_fault, fault_seed, HIL_FAULT_FLIGHT_STACK))
        if len(tlogs) > len(self.gcs_peers):
            raise BadInput(f"{len(tlogs)} --tlog files for {len(self.gcs_peers)} --gcs links")
        self.tlogs = {peer: TlogWriter(path) for peer, path in zip(self.gcs_peers, tlogs)}
        self.gcs = GcsLink(core, self.gcs_peers, self._send_gcs if self.tlogs else self.sock.sendto, self.gcs_mav,
                           ParameterFile(params_file) if params_file is not None else None,
                           LogDirectory(log_root, ulog) if log_root is not None else None,
                           VirtualTree(metadata_files(core.params), {"/logs": log_root} if log_root else None))
        #: the flight's ULog (``autopilot.logger``; ``--ulog``), written as it flies
        self.logger = None if ulog is None else FlightLogger(ulog, core, sysid, self.amap)
        if self.logger is not None:
            self.gcs.on_text = self.logger.text
        self.last_answer = b""
        self.dropped = 0
        self.answered = 0
        self.duplicates = 0
        self.finished = False
        self.clock: StageClock | None = None     #: ``--profile``: the loop's CPU by stage (see :data:`STAGES`)
        self.budget: LawBudget | None = None     #: the law's calls against its budget (``profile`` installs it)
        self.receiver: Receiver | None = None     #: the loop's, while it runs
        # the per-sample receive buffers the core reads (``FlightCore.step_arrays``): the IMU
        # (accelerometer, gyro, magnetometer, barometric altitude) and the position source
        self._imu = np.zeros(10)
        self._pos = np.zeros(6)
        self._imu_views = (self._imu[0:3], self._imu[3:6], self._imu[6:9])
        self._pos_views = (self._pos[0:3], self._pos[3:6])
        self.amap.encode(Framer(1, 1), 0, np.zeros(core.af.n_rotors), np.zeros(core.af.n_tilts), False)  # warm-up

    @property
    def dropped_total(self) -> int:
        refused = 0 if self.gcs.signing is None else self.gcs.signing.refused
        return self.dropped + self.gcs.dropped + self.core.rejected_samples + refused

    def heartbeat(self, peers) -> None:
        msg = self.gcs.heartbeat_msg()
        b = msg.pack(self.gcs_mav)
        for p in peers:
            if p == self.peer:
                self.sock.sendto(msg.pack(self.mav), p)      # the HIL link speaks as system 1
            else:
                self._send_gcs(b, p)

    def _send_gcs(self, data: bytes, addr) -> None:
        """Send to a link, logging the frame in that link's tlog (one frame per datagram)."""
        self.sock.sendto(data, addr)
        log = self.tlogs.get(addr)
        if log is not None:
            log.write(self.core.t_us, data)

    # -- the HIL link ---------------------------------------------------------------------------
    def _decode(self, known, other):
        """(sensor, position and truth payloads, GNSS fix, battery) of one datagram's frames (as
        :class:`~autopilot.mavlink.hil.HilParser` gives them); the rest is dropped and counted."""
        sensor = truth = pos = gps = battery = None
        for lay, system, _, v in known:
            if system != 1 or lay is hil.ACTUATORS:
                self.dropped += 1
            elif lay is hil.SENSOR:
                sensor = v                          # payloads: decoded into the buffers when used
            elif lay is hil.TRUTH:
                truth = v
            else:
                pos = v
        for m in other:
            kind = m.get_type()
            if kind not in hil.PHYSICS_MESSAGES or m.get_srcSystem() != 1:
                self.dropped += 1
            elif kind == "HEARTBEAT":
                if m.system_status == mavlink.MAV_STATE_POWEROFF:
                    self.finished = True            # the physics ended the run
            else:
                try:
                    if kind == "HIL_GPS":
                        gps = hil.decode_gps(m)
                    else:
                        battery = hil.decode_battery(m)
                except hil.HilError:
                    self.dropped += 1
        return sensor, pos, truth, gps, battery

    def handle_hil(self, known, other=()) -> None:
        sensor, pos, truth_msg, gps, battery = self._decode(known, other)
        if sensor is None:
            return
        core = self.core
        t_us = sensor[0]
        if t_us == core.t_us:                   # the physics re-sent the sample: same answer
            self.duplicates += 1
            self._answer(t_us)
            return
        if t_us < core.t_us or t_us - max(core.t_us, 0) > MAX_SAMPLE_STEP_US:
            # older than the last (stale), or a jump no physics makes (a corrupted or hostile
            # frame that would otherwise lock out every later sample as stale): dropped
            self.dropped += 1
            return
        try:
            hil.sensor_into(sensor, self._imu)
            has_pos = pos is not None and pos[0] == t_us
            if has_pos:
                hil.position_into(pos, self._pos)
        except hil.HilError:
            self.dropped += 1
            return
        truth = None
        logger = self.logger
        if truth_msg is not None and truth_msg[0] == t_us and (
                core.needs_truth or (logger is not None and logger.wants_truth(t_us))):
            try:
                truth = truth_state(hil.decode_truth(truth_msg), core.g)
            except hil.HilError:
                self.dropped += 1
        clk = self.clock
        if clk is not None:
            clk.mark("codec")
        pv = self._pos_views if has_pos else (None, None)
        out = core.step_arrays(t_us, *self._imu_views, float(self._imu[9]), *pv, truth,
                               gps if gps is not None and gps.time_usec == t_us else None, battery)
        if logger is not None:
            logger.update(t_us, self._imu_views[0], self._imu_views[1])
        if clk is not None:
            clk.mark("other")
        self.last_answer = self.amap.encode(self.framer, t_us, out.throttle_pct, out.servo_cmd_rad, out.armed)
        if clk is not None:
            clk.mark("codec")
        self._answer(t_us)
        if clk is not None:
            clk.mark("syscalls")
        self.answered += 1
        self.gcs.telemetry(t_us)
        if clk is not None:
            clk.mark("gcs")
            clk.steps += 1

    def _answer(self, t_us: int) -> None:
        if self.hil_fault is None:
            self.sock.sendto(self.last_answer, self.peer)
            return
        for data in self.hil_fault.send(t_us, self.last_answer):
            self.sock.sendto(data, self.peer)

    def forward_sim_parameters(self) -> None:
        """Send the physics' parameters (``SIM_*``, changed by a ground station) over the HIL link."""
        self.core.sim_changes = False
        ps = self.core.params
        for spec in ps.specs:
            if spec.kind == "sim":
                self.sock.sendto(hil.sim_parameter(self.mav, spec.name, ps.values[spec.name]).pack(self.mav), self.peer)

    def forward_failures(self) -> None:
        """Send the failures a ground station injected (MAV_CMD_INJECT_FAILURE, one actuator
        each) to the physics over the HIL link."""
        for fault in self.core.injected:
            self.sock.sendto(hil.failure_command(self.mav, fault).pack(self.mav), self.peer)
        self.core.injected.clear()

    # -- the loop -------------------------------------------------------------------------------
    def handle(self, data: bytes, addr) -> None:
        if not data:
            return                            # a peer's liveness probe (``PeerProbe``): no message
        is_hil = addr == self.peer
        if not is_hil and addr not in self.gcs_peers:
            self.dropped += 1                 # not one of our links
            return
        if is_hil:
            known, other, bad = self.hil_rx.parse(data)
            self.dropped += bad
            if known or other:
                self.handle_hil(known, other)
            return
        good, bad = parse_datagram(self.gcs_rx, data)
        self.dropped += bad
        good = self.gcs.authenticate(good)
        if good:
            log = self.tlogs.get(addr)
            if log is not None:
                for m in good:
                    log.write(self.core.t_us, m.get_msgbuf())
            self.gcs.handle(good, addr)
            if self.core.sim_changes:
                self.forward_sim_parameters()
            if self.core.injected:
                self.forward_failures()
        if self.clock is not None:
            self.clock.mark("gcs")

    def run(self, link_timeout: float, idle_timeout: float, stop: StopSignal, spin_s: float = 0.0) -> None:
        """Serve until the physics ends the run, falls silent or closes its port, or ``stop``;
        ``spin_s``: see :class:`autopilot.mavlink.shell.Receiver`."""
        linked = False
        t_start = time.monotonic()      # wall clock only for the link timeouts
        last_rx = t_start
        self.receiver = receiver = Receiver(self.sock, spin_s=spin_s)
        while not stop.is_set():
            data, addr = receiver.recv(0.2)
            if self.clock is not None:
                self.clock.mark("syscalls")
            if data is None:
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
                if not linked and self.clock is not None:
                    self.clock.reset()
                linked = True
                last_rx = time.monotonic()
            self.handle(data, addr)
            if self.finished:
                return

    def profile(self, on: bool = True) -> None:
        """Account the loop's CPU by stage (:data:`STAGES`; ``--profile``)."""
        self.clock = StageClock(STAGES) if on else None
        self.core.clock = self.budget = LawBudget(LAW_BUDGET_SHARE / self.core.rate_hz, self.clock)

    def save_log(self, path: str) -> str:
        prof = {} if self.clock is None else self.clock.split_us()
        return atomic_savez(path, **self.core.log_arrays(), dropped=self.dropped_total, duplicates=self.duplicates,
                            airframe=np.array(self.core.af.name), profile_us=np.array(json.dumps(prof)))

    def close(self) -> None:
        self.sock.close()
        self.probe.close()
        for log in self.tlogs.values():
            log.close()
        if self.logger is not None:
            self.logger.close()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m autopilot", description="tiltsitl flight-control process.")
    ap.add_argument("--airframe", default="tiltarm", help="belief airframe name or file (default: tiltarm)")
    ap.add_argument("--controller", default="geometric", metavar="LAW",
                    help="the control law: a registered name (`tiltsitl controller list`), FILE.py:Class or "
                         "package.module:Class (default: geometric)")
    ap.add_argument("--scenario", help="fly this reference from the first sample (" + ", ".join(REFERENCES)
                    + "); without it, wait for a GCS")
    ap.add_argument("--hil", default="udpout:127.0.0.1:4560", help="physics endpoint (default: udpout:127.0.0.1:4560)")
    ap.add_argument("--gcs", action="append", default=[], metavar="udpout:HOST:PORT",
                    help="a ground station / API endpoint (repeatable; PX4: 14550 GCS, 14540 MAVSDK)")
    ap.add_argument("--sysid", type=int, default=1, help="MAVLink system id on the GCS/API links (default 1; "
                    "PX4's instance N is N + 1)")
    ap.add_argument("--position", choices=SOURCES, default="both",
                    help="position sources: motion capture, GNSS alone, or both (mocap for the local estimate, "
                         "GNSS for the global position; default)")
    ap.add_argument("--gps-origin", type=home_type, default=None, metavar="LAT,LON,ALT",
                    help="the local frame's geodetic origin (PX4 SET_GPS_GLOBAL_ORIGIN; default: the first good fix)")
    ap.add_argument("--wind", type=vector3(50.0, "wind"), default=None, metavar="N,E,D",
                    help="the physics' start wind, m/s NED: the initial SIM_WIND_N/E/D (default 0)")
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
    ap.add_argument("--ulog", metavar="FILE.ulg",
                    help="the flight log as PX4 writes it (ULog, written as the vehicle flies; autopilot.logger)")
    ap.add_argument("--log-root", metavar="DIR",
                    help="the run folders' root (DIR/YYYY-MM-DD/HH-MM-SS[-iN]/flight.ulg): the logs served over "
                         "MAVLink (LOG_REQUEST_LIST, LOG_REQUEST_DATA; autopilot.mavlink.logfiles)")
    ap.add_argument("--log-every", type=int, default=1, metavar="K", help="with --log: every K-th tick (default 1)")
    ap.add_argument("--tlog", action="append", default=[], metavar="FILE.tlog",
                    help="telemetry log of the i-th --gcs link (both directions, simulation-time stamps; repeatable)")
    ap.add_argument("--hil-fault", type=hil_fault_argument, default=None, metavar="SPEC",
                    help="impair this side of the HIL link in simulated time (autopilot.mavlink.linkfault)")
    ap.add_argument("--fault-seed", type=int, default=0, help="seed of --hil-fault (default 0)")
    ap.add_argument("--param", type=parameter_assignment, action="append", default=[], metavar="NAME=VALUE",
                    help="a parameter at start (repeatable), after --params' file")
    ap.add_argument("--fault", type=fault_text, action="append", default=[], metavar="FAULT",
                    help='an actuator fault the flight stack is told of, "ACTUATOR N FAULT [VALUE] at T" '
                         "(repeatable; announced at T: the allocation re-solved, a STATUSTEXT; the physics' own "
                         "--fault makes it happen)")
    ap.add_argument("--spin-us", type=float, default=0.0, metavar="US",
                    help="poll for each datagram for up to US microseconds before blocking (the launcher's lockstep "
                         "on two or more CPUs; autopilot.mavlink.shell.Receiver; default 0: block at once)")
    ap.add_argument("--profile", action="store_true",
                    help="account the loop's CPU per sample by stage (syscalls, codec, estimator, modes, controller, "
                         "allocation, GCS); printed at exit and written to --log as profile_us")
    ap.add_argument("--config", metavar="FILE.json",
                    help="a run's configuration (`tiltsitl run` writes config.json into its run folder): this "
                         "process's arguments are its flight_stack section; no other option with it")
    ap.add_argument("--signing-key", metavar="FILE", default=None,
                    help="MAVLink 2 signing on the GCS links with the 32-byte key of FILE (params.signing); "
                         "SETUP_SIGNING rewrites FILE")
    return ap


def build_flight_stack(args: argparse.Namespace) -> FlightStackProcess:
    """The flight core and its process shell from the command line's arguments."""
    values = {}
    if args.params is not None and os.path.exists(args.params):
        values = read_parameter_file(args.params)
    try:
        if not 1 <= args.sysid <= 254:
            raise BadInput(f"--sysid must be in [1, 254], got {args.sysid}")
        core = FlightCore(load_airframe(args.airframe), args.controller, args.rate, args.scenario, args.feedback,
                          log=bool(args.log), parameters=values, position_source=args.position,
                          gps_origin=None if args.gps_origin is None else args.gps_origin[:3])
    except UnknownParameter as exc:
        if values:                                  # a name of the --params file
            raise UnknownParameterName(f"{args.params}: {exc}") from None
        raise
    if args.log_every < 1:
        raise BadInput(f"--log-every must be >= 1, got {args.log_every}")
    if not (math.isfinite(args.spin_us) and 0.0 <= args.spin_us <= 100_000.0):
        raise BadInput(f"--spin-us must be in [0, 100000], got {args.spin_us!r}")
    for name, v in zip(("SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D"), args.wind or ()):
        core.params.set(name, v)                   # the physics starts with it: nothing to forward
    core.log_every = args.log_every
    for name, value in args.param:
        if name not in core.params:
            raise UnknownParameterName(f"--param {name}: not a parameter of the flight stack flying {core.law.name} "
                                       f"(its parameters: {', '.join(s.name for s in core.law.parameters) or 'none'})")
        err = core.set_parameter(name, value)
        if err:
            raise BadInput(f"--param {name}: {err}")
    core.schedule_faults(args.fault)
    if args.takeoff_alt is not None:
        err = core.set_parameter("MIS_TAKEOFF_ALT", args.takeoff_alt)
        if err:
            raise BadInput(f"--takeoff-alt: {err}")
    fs = FlightStackProcess(core, args.hil, args.gcs, args.local_port, args.params, args.sysid, args.tlog,
                            args.hil_fault, args.fault_seed, args.ulog, args.log_root)
    fs.profile(args.profile)
    if args.signing_key is not None:
        path = args.signing_key
        # the signing timestamp is wall time by the protocol's definition (10 us since 2015): read
        # once here, in the shell; from then on it only counts frames and follows received ones
        fs.gcs.require_signing(read_key(path), timestamp_of(time.time()),
                               on_new_key=lambda key: write_key(path, key, overwrite=True))
    return fs


def parse_arguments(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line, or (``--config FILE`` alone) the flight_stack section of a run
    configuration (``params.runconfig``) parsed by the same parser."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.config is None:
        return args
    labelled = "--hil" in argv or any(a.startswith("--hil=") for a in argv)
    if len(argv) - (2 if labelled else 0) not in (1, 2) or (len(argv) - (2 if labelled else 0) == 1
                                                           and not any(a.startswith("--config=") for a in argv)):
        parser.error("--config holds the whole configuration: no other option with it but --hil (a label)")
    try:
        section = read_run_config(args.config)["flight_stack"]
    except BadInput as exc:
        parser.error(str(exc))
    if any(a == "--config" or a.startswith("--config=") for a in section):
        parser.error(f"{args.config}: its flight_stack section names a --config itself")
    out = parser.parse_args(section)
    if labelled and args.hil != out.hil:
        parser.error(f"--hil {args.hil} is not the configuration's {out.hil}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = parse_arguments(argv)
    except Exception as exc:                    # noqa: BLE001 - a bug in an argument's check (a usage error exits)
        return command_failed("autopilot", exc)
    stop = StopSignal()
    try:
        fs = build_flight_stack(args)
    except (BadInput, OSError) as exc:         # the user's: a value, a file, an address (gethostbyname)
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:                    # noqa: BLE001 - a bug: reported, its traceback saved
        return command_failed("autopilot", exc)
    code = 0
    try:
        law = fs.core.law
        print(f"autopilot: {fs.core.af.name}, {law.name} ({law.source.describe()}) at {args.rate:g} Hz on the "
              f"{args.feedback}, "
              f"{'scenario ' + args.scenario if args.scenario else 'waiting for a GCS'}, HIL to {args.hil}"
              + "".join(f", GCS to {g}" for g in args.gcs)
              + f", local port {fs.sock.getsockname()[1]}", flush=True)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        fs.run(args.link_timeout, args.idle_timeout, stop, args.spin_us * 1e-6)
        code = stop.exit_code
    except (TimeoutError, BadInput) as exc:     # no physics, or a sample the flight cannot go on from
        print(f"autopilot: error: {exc}", file=sys.stderr, flush=True)
        code = 1
    except Exception as exc:                    # noqa: BLE001 - a bug: reported (exit 70), the log still written
        code = command_failed("autopilot", exc)
    finally:
        stop.ignore_further()
        fs.close()
        if args.log:
            fs.save_log(args.log)
    spin = "" if fs.receiver is None else fs.receiver.spin_summary()
    over = fs.budget.summary() if fs.budget is not None else ""
    print(f"autopilot: {fs.answered} samples answered, {fs.core.ticks} control ticks, {fs.dropped_total} dropped"
          + (f", {spin}" if spin else "") + (f"; {over}" if over else ""), flush=True)
    for fault in fs.core.law_faults:
        print(f"autopilot: {fault.describe()}; {fs.core.fallback.name} flew from then on", flush=True)
    if fs.clock is not None:
        print("autopilot: CPU per sample, us: " + ", ".join(f"{k} {v:.1f}" for k, v in fs.clock.split_us().items()),
              flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
