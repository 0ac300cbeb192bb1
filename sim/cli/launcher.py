"""The SITL launcher: start the physics and the flight-control processes, link, fly, reap.

The physics starts first and binds the HIL port (a port already in use is an error that names
it); the flight stack then connects. Readiness comes from the children's token lines
(``autopilot.mavlink.shell``: ``@tiltsitl ready`` once the physics is bound, ``@tiltsitl
linked`` once it hears the flight stack), never from their prose; the token lines are not
shown, the rest of both children's output is relayed.

Stopping: SIGINT / SIGTERM to the launcher (or Ctrl-C to its process group) stop both children
with SIGTERM; each ends its step, writes its log atomically and exits, and the launcher reaps
them (SIGKILL after :data:`REAP_S`). A child that dies or fails gives the other
:data:`GRACE_S` to notice and exit by itself (the physics reports a dead flight stack with
exit 1 and writes its log), then it is stopped; the launcher exits with the failed child's
code and names it. No child outlives the launcher.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Sequence

from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.shell import LINKED, READY, parse_token
from autopilot.references import build_reference
from autopilot.rotation import rot_to_quat
from params.cli import write_json_atomic
from params.errors import BadInput
from sim.world import DISTURBANCES

GRACE_S = 1.0          #: a surviving child's time to exit by itself after its peer failed
REAP_S = 2.0           #: a stopped child's time to exit before SIGKILL
START_S = 60.0         #: the physics' time to bind its port
LINK_S = 120.0         #: the two processes' time to link
CLIENT_GRACE_S = 5.0  #: after a Ctrl-C, the client's own stop (closing its recording) before SIGTERM
UNTIL_STOPPED_S = 1e7  #: the duration without a scenario: until Ctrl-C, as PX4's SITL (115 days)


class StopFlag:
    """The launcher's "stop" (a signal, the client's end, a failed child): a plain attribute, so
    that the signal handler that sets it takes no lock. (A ``threading.Event`` takes its
    condition's lock in ``set``; a second signal landing while the first handler holds it, as
    Ctrl-C to a process group does beside a parent's forwarded SIGINT under ``tiltsitl run
    --count``, ran the handler again inside the first and waited on that lock forever.) The
    loops that wait for it poll :meth:`is_set`."""

    __slots__ = ("_set",)

    def __init__(self):
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set


class _Stopper:
    """The launcher's SIGINT / SIGTERM handler, also called once at the end: stops every child
    started so far (again at the end: one may have started since). A signal that lands while a
    stop is under way (Ctrl-C to the group beside the parent's forwarded one) returns at once:
    the stop under way does the work."""

    def __init__(self, children: list, stopping: StopFlag, signals: list):
        self.children, self.stopping, self.signals = children, stopping, signals
        self.busy = False

    def __call__(self, signum=None, frame=None) -> None:
        if signum is not None:
            self.signals.append(signum)
        if self.busy:
            return
        self.busy = True
        try:
            self.stopping.set()
            for c in self.children:
                c.stop()
        finally:
            self.busy = False


class _Child:
    """A child process whose stdout is relayed line by line, token lines turned into events."""

    def __init__(self, name: str, cmd: list[str], env: dict, cpu: int | None):
        self.name = name
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        if cpu is not None:
            os.sched_setaffinity(self.proc.pid, {cpu})
        self.tokens: dict[str, threading.Event] = {READY: threading.Event(), LINKED: threading.Event()}
        self.done = threading.Event()
        self.stopped = False
        self.thread = threading.Thread(target=self._relay, daemon=True)
        self.thread.start()

    def _relay(self) -> None:
        for line in self.proc.stdout:
            tok = parse_token(line)
            if tok is None:
                print(line, end="", flush=True)
            elif tok[0] in self.tokens:
                self.tokens[tok[0]].set()
        self.done.set()

    def wait_token(self, word: str, timeout: float, stopping: StopFlag) -> bool:
        """True once the token came; False when the process ended, we were stopped or timed out."""
        t_end = time.monotonic() + timeout
        ev = self.tokens[word]
        while not ev.wait(0.02):
            if self.done.is_set() or stopping.is_set() or time.monotonic() > t_end:
                return ev.is_set()
        return True

    def stop(self) -> None:
        """SIGTERM, once: a second one could land while the child's interpreter finalizes."""
        if not self.stopped and self.proc.poll() is None:
            self.stopped = True
            self.proc.terminate()

    def reap(self, timeout: float = REAP_S) -> int:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        self.thread.join(timeout=1.0)          # the rest of its output is shown before we go on
        return code


def _describe(code: int) -> str:
    return f"was killed by signal {-code}" if code < 0 else f"exited with {code}"


def _commands(airframe, controller, scenario, hil, sensor_rate, control_rate, speed, dur, log, python, gcs, seed,
              noise, truth, autopilot_log, extra_sim, extra_autopilot) -> tuple[list[str], list[str]]:
    ref = build_reference(scenario) if scenario is not None else None
    sim_cmd = [python, "-m", "sim", "--airframe", airframe, "--hil", f"udpin:{hil}", "--duration", str(dur),
               "--sensor-rate", str(sensor_rate), "--seed", str(seed), "--noise", noise, *extra_sim]
    if truth:
        sim_cmd += ["--truth-rate", str(sensor_rate)]   # the flight stack flies on it: every sample
    if ref is not None:
        sim_cmd += ["--start", *(repr(float(v)) for v in ref.start_position),
                    "--start-quaternion", *(repr(float(v)) for v in rot_to_quat(ref.start_rotation))]
        if ref.airborne:
            sim_cmd += ["--airborne"]
        if scenario in DISTURBANCES:
            sim_cmd += ["--disturbance", scenario]
    if speed is not None:
        sim_cmd += ["--speed", str(speed)]
    if log:
        sim_cmd += ["--log", log]
    ap_cmd = [python, "-m", "autopilot", "--airframe", airframe, "--controller", controller,
              "--hil", f"udpout:{hil}", "--rate", str(control_rate), *extra_autopilot]
    if ref is not None:
        ap_cmd += ["--scenario", scenario]
    for url in gcs:
        ap_cmd += ["--gcs", url]
    if truth:
        ap_cmd += ["--truth"]
    if autopilot_log:
        ap_cmd += ["--log", autopilot_log]
    return sim_cmd, ap_cmd


#: the lockstep children's receive spin on two or more CPUs (``--spin-us``): long enough for a
#: step's answer to come back while spinning (``BENCHMARKS.md``)
LOCKSTEP_SPIN_US = 1000.0


def placement(speed: float | None, pin: bool | None = None, spin_us: float | None = None) -> tuple[bool, float]:
    """(pin both children to one CPU, their receive spin in us) for a run: given values are kept
    (a pinned pair never spins: the spinner would hold the CPU its peer needs); by default, in
    lockstep, unpinned and spinning with two or more CPUs, pinned and blocking with one; in real
    time neither."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if pin is None:
        pin = speed is None and cpus < 2
    if spin_us is None:
        spin_us = LOCKSTEP_SPIN_US if speed is None and not pin and cpus >= 2 else 0.0
    return pin, (0.0 if pin else float(spin_us))


def check_launch(airframe, controller, scenario, duration, sensor_rate, control_rate, gcs, hil_port, speed) -> float:
    """The run's duration; BadInput for bad arguments before any process starts (in well under
    a second: the law is loaded and checked against the airframe, no numba kernel is compiled).
    The HIL port's availability is the caller's next check (:func:`check_port_free`): the
    machine's state comes after the arguments' own errors."""
    import math

    from autopilot.allocation import Allocator
    from autopilot.control import LawError, load_law
    from params import load_airframe

    af = load_airframe(airframe)                             # AirframeError names what is wrong
    law = load_law(controller)                               # LawError: the file, the import, the class
    law.check_fits(af, Allocator(af), control_rate)
    ref = build_reference(scenario) if scenario is not None else None   # unknown: fails here, no process
    if law.capabilities.airborne_start and not (ref is not None and ref.airborne):
        raise LawError(f"controller {law.name!r} needs an airborne start (a --scenario that starts in the air)")
    for name, rate in (("sensor rate", sensor_rate), ("control rate", control_rate)):
        if not (math.isfinite(rate) and rate > 0):
            raise BadInput(f"the {name} must be positive, got {rate:g} Hz")
    ratio = sensor_rate / control_rate
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise BadInput(f"the sensor rate {sensor_rate:g} Hz must be a whole multiple of the control rate "
                         f"{control_rate:g} Hz")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise BadInput(f"the duration must be positive, got {duration:g} s")
    if speed is not None and not (math.isfinite(speed) and 0.1 <= speed <= 50.0):
        raise BadInput(f"the speed must be in [0.1, 50], got {speed:g}")
    if not 0 < hil_port < 65536:
        raise BadInput(f"the HIL port must be in [1, 65535], got {hil_port}")
    for url in gcs:
        parse_endpoint(url, ("udpout",))
    return (ref.duration if ref is not None else UNTIL_STOPPED_S) if duration is None else duration


def check_port_free(hil_port: int) -> None:
    """BadInput when the HIL port is taken on 127.0.0.1 (another SITL holds it)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("127.0.0.1", hil_port))
        except OSError as exc:
            raise BadInput(f"the HIL port {hil_port} (UDP on 127.0.0.1) is in use ({exc.strerror}): another "
                             "SITL (PX4's uses 4560 too) holds it; choose a free one with --hil-port N") from None


def _supervise(children: list[_Child], client: subprocess.Popen | None, stopping: StopFlag) -> str | None:
    """Wait until the run ends: both children done, one failed, the client done or a stop.
    Returns the name of the child that failed first, if one did."""
    failed = None
    while any(c.proc.poll() is None for c in children):
        if stopping.is_set() or (client is not None and client.poll() is not None):
            return None
        bad = [c for c in children if c.proc.poll() not in (None, 0)]
        if bad:
            failed = bad[0].name
            t_end = time.monotonic() + GRACE_S      # the other may notice and exit by itself
            while time.monotonic() < t_end and any(c.proc.poll() is None for c in children):
                time.sleep(0.02)
            return failed
        time.sleep(0.02)
    return failed


def _start(sim_cmd, ap_cmd, env, cpu, hil_port, children: list[_Child], stopping: StopFlag) -> int | None:
    """Start both children and wait for the link; an exit code when that failed, else None."""
    physics = _Child("physics", sim_cmd, env, cpu)
    children.append(physics)
    if not physics.wait_token(READY, START_S, stopping):
        if stopping.is_set():
            return 130
        code = physics.reap(timeout=5.0) if physics.done.is_set() else None
        if code is None:
            print("tiltsitl: error: the physics did not start within 60 s", file=sys.stderr)
            return 1
        print(f"tiltsitl: error: the physics process {_describe(code)} before it was ready (its message "
              "is above)", file=sys.stderr)
        return code or 1
    children.append(_Child("flight stack", ap_cmd, env, cpu))
    if not physics.wait_token(LINKED, LINK_S, stopping):
        if stopping.is_set():
            return 130
        for c in children:
            c.stop()
        codes = [c.reap() for c in children]
        dead = [c.name for c, code in zip(children, codes) if code not in (0, -signal.SIGTERM)]
        print("tiltsitl: error: " + (f"the {dead[0]} process exited before linking (its message is above)"
                                     if dead else "the physics and the flight stack did not link"),
              file=sys.stderr)
        return next((c for c in codes if c not in (0, -signal.SIGTERM)), 1)
    return None


def _run_client(client_cmd, env) -> tuple[subprocess.Popen, object]:
    # the client's output goes to a file, shown when it ends (streamed through a pipe and a
    # relay thread it can stall for seconds at a time)
    out = tempfile.TemporaryFile(mode="w+")
    return subprocess.Popen(list(client_cmd), stdout=out, stderr=subprocess.STDOUT, text=True, env=env), out


def launch(airframe: str, controller: str, scenario: str | None, hil_port: int = 4560,
           sensor_rate: float = 250.0, control_rate: float = 250.0, speed: float | None = None,
           duration: float | None = None, log: str | None = None, python: str = sys.executable,
           on_running: Callable[[], None] | None = None, gcs: Sequence[str] = (), seed: int = 0,
           noise: str = "default", truth: bool = False, autopilot_log: str | None = None,
           extra_sim: Sequence[str] = (), extra_autopilot: Sequence[str] = (), pin: bool | None = None,
           client_cmd: Sequence[str] | None = None, spin_us: float | None = None,
           config_path: str | None = None) -> int:
    """Run the SITL until the physics has simulated ``duration`` (default: the scenario's, or
    until stopped without one: a GCS flies the vehicle); returns the exit code.

    ``gcs``: MAVLink endpoints the flight stack talks to (``udpout:127.0.0.1:14550`` ...).
    ``on_running`` is called once both processes are linked (tests use it to act during a run).

    ``client_cmd``: a client process (e.g. a ground-station script) started once the SITL is
    linked; when it exits the SITL is stopped and its exit code is the launcher's.

    Where the two children run (``pin``, ``spin_us``; by default :func:`placement`): in
    lockstep exactly one of the two works at any time. With two CPUs or more each gets its own
    and polls for its peer's answer for up to ``spin_us`` before blocking (``--spin-us``,
    ``autopilot.mavlink.shell.Receiver``): no vCPU halts and wakes per hand-over. With one CPU
    (or ``pin=True``) both are pinned to it and block: each hand-over is a context switch on
    the same core. In real time neither (the physics paces itself).

    The two children are started from one configuration (:func:`run_config`, ``params.runconfig``)
    written at ``config_path`` (a run folder's ``config.json``; default: a temporary file).
    """
    dur = check_launch(airframe, controller, scenario, duration, sensor_rate, control_rate, gcs, hil_port, speed)
    check_port_free(hil_port)
    hil = f"127.0.0.1:{hil_port}"
    pin, spin_us = placement(speed, pin, spin_us)
    spin = ["--spin-us", repr(float(spin_us))] if spin_us else []
    sim_cmd, ap_cmd = _commands(airframe, controller, scenario, hil, sensor_rate, control_rate, speed, dur, log,
                                python, gcs, seed, noise, truth, autopilot_log, [*spin, *extra_sim],
                                [*spin, *extra_autopilot])
    run = {"airframe": airframe, "controller": controller, "scenario": scenario, "speed": speed,
           "feedback": "truth" if truth else "estimator", "noise": noise, "seed": seed, "links": list(gcs)}
    doc = run_config(sim_cmd[3:], ap_cmd[3:], run)          # one typed configuration, checked once
    with tempfile.TemporaryDirectory() as tmp:
        path = config_path or os.path.join(tmp, "config.json")
        write_json_atomic(path, doc)
        return launch_config(doc, path, python, pin, on_running, client_cmd)


def run_config(sim_args: Sequence[str], ap_args: Sequence[str], run: dict) -> dict:
    """The run's configuration (``params.runconfig``) of the two children's command lines: the
    physics' world, link and run as typed, checked configurations (``sim.world.WorldConfig``,
    ``sim.config.LinkConfig``), the flight stack's arguments checked by its own parser. BadInput
    for anything either child would refuse."""
    from params.runconfig import CONFIG_FORMAT
    from sim.process import build_parser as physics_parser, config_document

    physics = config_document(_parse(physics_parser(), sim_args))
    check_flight_stack_args(ap_args)
    return {"format": CONFIG_FORMAT, **physics, "flight_stack": list(ap_args), "run": run}


def check_flight_stack_args(argv: Sequence[str]) -> None:
    """BadInput (its parser's one line) when ``python -m autopilot`` would refuse ``argv``."""
    from autopilot.app import build_parser as flight_stack_parser

    _parse(flight_stack_parser(), argv)


def _parse(parser, argv: Sequence[str]):
    """``parser``'s namespace of ``argv``; BadInput with its one-line message instead of its exit."""
    import contextlib
    import io

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return parser.parse_args(list(argv))
    except SystemExit:
        raise BadInput((err.getvalue().strip().splitlines() or ["bad arguments"])[-1]) from None


def launch_config(doc: dict, path: str, python: str = sys.executable, pin: bool | None = None,
                  on_running: Callable[[], None] | None = None, client_cmd: Sequence[str] | None = None) -> int:
    """Run the SITL of a run configuration written at ``path`` (both children started from it:
    ``--config path``); returns the exit code (see :func:`launch`)."""
    link, run = doc["link"], doc["run"]
    speed = link["speed"]
    if pin is None:
        pin = placement(speed)[0]
    hil_port = parse_endpoint(link["hil_url"], ("udpin",))[2]
    hil = f"127.0.0.1:{hil_port}"
    dur = doc["physics"]["duration_s"]
    # --hil beside --config only labels the process (``ps`` shows which SITL it belongs to)
    sim_cmd = [python, "-m", "sim", "--config", path, "--hil", link["hil_url"]]
    fs = doc["flight_stack"]
    ap_hil = fs[fs.index("--hil") + 1] if "--hil" in fs[:-1] else f"udpout:127.0.0.1:{hil_port}"
    ap_cmd = [python, "-m", "autopilot", "--config", path, "--hil", ap_hil]
    airframe, controller, scenario = run["airframe"], run["controller"], run["scenario"]
    truth, noise, seed, gcs = run["feedback"] == "truth", run["noise"], run["seed"], run["links"]
    cpu = max(os.sched_getaffinity(0)) if pin and hasattr(os, "sched_setaffinity") else None
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    children: list[_Child] = []
    stopping = StopFlag()
    signals: list[int] = []
    stop = _Stopper(children, stopping, signals)
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    client = client_out = None
    try:
        code = _start(sim_cmd, ap_cmd, env, cpu, hil_port, children, stopping)
        if code is not None:
            return code
        print(f"tiltsitl: SITL running: physics on udp {hil}, {airframe}, {controller}, "
              f"{scenario or 'GCS-driven'}, {'lockstep' if speed is None else f'real time x{speed:g}'}, "
              f"feedback {'truth' if truth else 'estimator'}, noise {noise} seed {seed}"
              + "".join(f"; MAVLink to {g}" for g in gcs), flush=True)
        if on_running is not None:
            on_running()
        if client_cmd is not None:
            client, client_out = _run_client(client_cmd, env)
        failed = _supervise(children, client, stopping)
    finally:
        stop()
        codes = [c.reap() for c in children]
        for s, h in old.items():
            signal.signal(s, h)
        client_code = None if client is None else _stop_client(client, client_out, signals)
    return _verdict(children, codes, failed, signals, client_code, dur, time.monotonic() - wall0)


def _stop_client(client: subprocess.Popen, client_out, signals: list) -> int:
    """The client's exit code once it has ended: after a Ctrl-C (the terminal's whole process
    group has it) its own stop first, for a few seconds, then SIGTERM, then SIGKILL; its output
    printed."""
    if signal.SIGINT in signals:
        with contextlib.suppress(subprocess.TimeoutExpired):
            client.wait(timeout=CLIENT_GRACE_S)
    if client.poll() is None:
        client.terminate()
    try:
        code = client.wait(timeout=10.0)        # it closes its files on SIGTERM
    except subprocess.TimeoutExpired:
        client.kill()
        code = client.wait()
    client_out.seek(0)
    print(client_out.read(), end="", flush=True)
    client_out.close()
    return code


def _verdict(children, codes, failed, signals, client_code, dur, wall) -> int:
    by_name = {c.name: code for c, code in zip(children, codes)}
    if failed is not None:
        print(f"tiltsitl: error: the {failed} process {_describe(by_name[failed])}", file=sys.stderr)
        return by_name[failed] if by_name[failed] > 0 else 1
    if signals:
        # stopped: SIGTERM (a supervisor's stop) is 0 when both children ended cleanly; Ctrl-C
        # (SIGINT) is 130, as a shell reports an interrupted command
        print(f"tiltsitl: stopped after {wall:.2f} s wall ("
              + ", ".join(f"{c.name} {_describe(code)}" for c, code in zip(children, codes)) + ")", flush=True)
        return 130 if signal.SIGINT in signals or any(code != 0 for code in codes) else 0
    if client_code is not None:
        return client_code
    for c, code in zip(children, codes):
        if code != 0:
            print(f"tiltsitl: error: the {c.name} process {_describe(code)}", file=sys.stderr)
            return code if code > 0 else 1
    print(f"tiltsitl: {dur:g} s simulated in {wall:.2f} s wall ({dur / wall:.1f}x real time)", flush=True)
    return 0
