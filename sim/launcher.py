"""The SITL launcher: start the physics and the flight-control processes, link, fly, reap.

The physics starts first and binds the HIL port (a port already in use is an error that names
it); the flight stack then connects. Both children's output is relayed with their prefixes.
SIGINT/SIGTERM stop both; a child that fails makes the launcher exit with its code and its
error. No child outlives the launcher.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from typing import Callable

from typing import Sequence

from autopilot.hil_link import parse_endpoint
from autopilot.references import build_reference
from sim.scenarios import DISTURBANCES


def _relay(proc: subprocess.Popen, lines: list[str]) -> None:
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        print(line, end="", flush=True)


def launch(airframe: str, controller: str, scenario: str | None, hil_port: int = 4560,
           sensor_rate: float = 250.0, control_rate: float = 250.0, speed: float | None = None,
           duration: float | None = None, log: str | None = None, python: str = sys.executable,
           on_running: Callable[[], None] | None = None, gcs: Sequence[str] = (), seed: int = 0,
           noise: str = "default", truth: bool = False, autopilot_log: str | None = None,
           extra_sim: Sequence[str] = (), extra_autopilot: Sequence[str] = (), pin: bool | None = None,
           client_cmd: Sequence[str] | None = None) -> int:
    """Run the SITL until the physics has simulated ``duration`` (default: the scenario's, or
    600 s without one: a GCS flies the vehicle).

    ``gcs``: MAVLink endpoints the flight stack talks to (``udpout:127.0.0.1:14550`` ...).
    ``on_running`` is called once both processes are started (tests use it to act during a run).

    ``client_cmd``: a client process (e.g. a ground-station script) started once the SITL is
    linked; when it exits the SITL is stopped and its exit code is the launcher's.

    ``pin`` (default: in lockstep) puts both children on one CPU. In lockstep exactly one of
    the two works at any time, so nothing is lost, and each hand-over becomes a context switch
    on the same core instead of a cross-core wake-up: on the 2-core VM a bare UDP ping-pong
    goes from 18k to 67k exchanges/s and the pymavlink one from 7k to 17k.
    """
    ref = build_reference(scenario) if scenario is not None else None   # unknown: fails here, no process
    dur = (ref.duration if ref is not None else 600.0) if duration is None else duration
    if control_rate <= 0 or sensor_rate <= 0 or abs(sensor_rate / control_rate - round(sensor_rate / control_rate)) > 1e-9:
        raise ValueError(f"the sensor rate {sensor_rate:g} Hz must be a whole multiple of the control rate "
                         f"{control_rate:g} Hz")
    for url in gcs:
        parse_endpoint(url, ("udpout",))
    hil = f"127.0.0.1:{hil_port}"
    sim_cmd = [python, "-m", "sim", "--airframe", airframe, "--hil", f"udpin:{hil}", "--duration", str(dur),
               "--sensor-rate", str(sensor_rate), "--seed", str(seed), "--noise", noise, *extra_sim]
    if truth:
        sim_cmd += ["--truth-rate", str(sensor_rate)]   # the flight stack flies on it: every sample
    if ref is not None:
        sim_cmd += ["--start-from", scenario]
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
    if pin is None:
        pin = speed is None
    cpu = max(os.sched_getaffinity(0)) if pin and hasattr(os, "sched_setaffinity") else None
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs: list[subprocess.Popen] = []
    outputs: list[list[str]] = []
    stopping = threading.Event()

    def stop(*_):
        stopping.set()
        for p in procs:
            if p.poll() is None:
                p.terminate()

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    try:
        for cmd in (sim_cmd, ap_cmd):
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
            if cpu is not None:
                os.sched_setaffinity(p.pid, {cpu})
            procs.append(p)
            out: list[str] = []
            outputs.append(out)
            threading.Thread(target=_relay, args=(p, out), daemon=True).start()
            if cmd is sim_cmd:
                # wait until the physics is bound (or has failed) before starting the flight stack
                t_end = time.monotonic() + 60.0
                while p.poll() is None and not any("waiting for the flight stack" in ln for ln in out):
                    if time.monotonic() > t_end:
                        stop()
                        print("tiltsitl: error: the physics did not start within 60 s", file=sys.stderr)
                        return 1
                    time.sleep(0.01)
                if p.poll() is not None:
                    p.wait()
                    time.sleep(0.05)
                    print(f"tiltsitl: error: the physics process failed (exit {p.returncode}) on HIL port "
                          f"{hil_port}", file=sys.stderr)
                    return p.returncode or 1
        # linked: the physics has the flight stack's first HEARTBEAT (or a child failed)
        t_end = time.monotonic() + 120.0
        while (all(p.poll() is None for p in procs) and not any("linked to" in ln for ln in outputs[0])
               and time.monotonic() < t_end):
            time.sleep(0.01)
        if not any("linked to" in ln for ln in outputs[0]):
            stop()
            for p in procs:
                p.wait()
            time.sleep(0.05)
            print("tiltsitl: error: the physics and the flight stack did not link", file=sys.stderr)
            return next((p.returncode for p in procs if p.returncode not in (0, None, -15)), 1)
        print(f"tiltsitl: SITL running: physics on udp {hil}, {airframe}, {controller}, "
              f"{scenario or 'GCS-driven'}, {'lockstep' if speed is None else f'real time x{speed:g}'}, "
              f"feedback {'truth' if truth else 'estimator'}, noise {noise} seed {seed}"
              + "".join(f"; MAVLink to {g}" for g in gcs), flush=True)
        if on_running is not None:
            on_running()
        client = None
        if client_cmd is not None:
            # the client's output goes to a file, shown when it ends (through a pipe and a relay
            # thread its streaming stalled for seconds at a time here: measured, not understood)
            import tempfile
            client_log = tempfile.TemporaryFile(mode="w+")
            client = subprocess.Popen(list(client_cmd), stdout=client_log, stderr=subprocess.STDOUT, text=True,
                                      env=env)
        # wait for both; a child that fails stops the other at once (polling process exit); a
        # client that ends (its work done) stops the SITL
        while any(p.poll() is None for p in procs):
            if any(p.poll() not in (None, 0) for p in procs):
                stop()
                break
            if client is not None and client.poll() is not None:
                stop()
                break
            time.sleep(0.05)
        codes = [p.wait() for p in procs]
        if client is not None:
            if client.poll() is None:
                client.terminate()
            client_code = client.wait()
            client_log.seek(0)
            print(client_log.read(), end="", flush=True)
            client_log.close()
            if not stopping.is_set() or client_code != 0:
                for name, code in zip(("physics", "flight stack"), codes):
                    if code not in (0, -signal.SIGTERM):
                        print(f"tiltsitl: error: the {name} process exited with {code}", file=sys.stderr)
                        return code
            return client_code
    finally:
        stop()
        for p in procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - wall0
    if stopping.is_set() and any(c != 0 for c in codes):
        return 130
    for name, code in zip(("physics", "flight stack"), codes):
        if code != 0:
            print(f"tiltsitl: error: the {name} process exited with {code}", file=sys.stderr)
            return code
    if stopping.is_set():
        print(f"tiltsitl: stopped after {wall:.2f} s wall", flush=True)
    else:
        print(f"tiltsitl: {dur:g} s simulated in {wall:.2f} s wall ({dur / wall:.1f}x real time)", flush=True)
    return 0
