"""End to end with a third-party ground station: MAVProxy 1.8.x flies the SITL from piped stdin.

MAVProxy runs interactively (``--daemon``/``--non-interactive`` do not read stdin) with
``--master=udpin:127.0.0.1:PORT``, the vehicle sending to PORT (PX4 style udpout); the test
types commands on its stdin and waits for the lines MAVProxy prints (its own announcements, the
vehicle's STATUSTEXTs as ``AP: ...`` and, through ``watch``, the raw MAVLink messages in both
directions). The flight is then checked on the SITL's own logs: the physics' truth states and
the flight stack's mode column.

MAVProxy behaviour this test works around (client side, not the vehicle's):

- ``mode NAME`` for a PX4 autopilot fails in MAVProxy 1.8.75 / pymavlink 2.4.x with
  "ERROR in command [...]: required argument is not a float" (the mode module hands pymavlink's
  ``px4_map`` tuple to ``set_mode``, which only unpacks mode *names*); nothing is sent. The test
  tries ``mode NAME`` first and, on that error, sends the same DO_SET_MODE by hand
  (``long DO_SET_MODE 1 MAIN SUB``).
- ``land`` sends MAV_CMD_DO_LAND_START (an ArduPilot mission landing sequence), not NAV_LAND.
- ``wp load`` scales x/y by 1e7 for every command with a location, whatever the frame, so a
  LOCAL_NED item in metres would arrive 1e3 times too far (MAVLink wants 1e4): the mission is
  written in MAV_FRAME_GLOBAL_RELATIVE_ALT (3) about the SITL origin.
- ``mode`` announcements are rate-limited to one per 2 s (a shorter mode may never be printed).

Every wait is on a printed line with a wall-clock timeout that fails the test; no fixed sleeps.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.hil_link import local_to_geodetic
from sitl_helpers import children_of_this_process, free_udp_port

pytest.importorskip("MAVProxy", reason="MAVProxy is not installed in this environment")

ROOT = Path(__file__).resolve().parents[1]
TAKEOFF_ALT = 2.5
#: the mission: NED offsets (m) about the origin, flown at TAKEOFF_ALT above home
WAYPOINTS = [(2.0, 0.0), (2.0, 2.0), (0.0, 0.0)]
PREARM_CHECK = 1 << 28          # MAV_SYS_STATUS_PREARM_CHECK


class MavProxy:
    """MAVProxy as a child process: commands on stdin, every stdout line kept in order."""

    def __init__(self, cwd: Path, master: str):
        env = dict(os.environ, PYTHONUNBUFFERED="1", HOME=str(cwd))   # no ~/.mavinit.scr, ~/.mavproxy
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master={master}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd, env=env)
        self.lines: list[str] = []          # the transcript: MAVProxy's lines and ">>> " our commands
        self._q: queue.Queue = queue.Queue()
        self._t0 = time.monotonic()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def send(self, cmd: str) -> None:
        self.lines.append(f"{time.monotonic() - self._t0:6.2f} >>> {cmd}")
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float) -> re.Match:
        """The first line from now on matching ``pattern`` (re.search: the prompt may prefix it)."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                pytest.fail(f"MAVProxy: no line matching {pattern!r} within {timeout:g} s\n" + self.transcript())
            try:
                line = self._q.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line is None:
                pytest.fail(f"MAVProxy exited (rc {self.proc.poll()}) waiting for {pattern!r}\n" + self.transcript())
            self.lines.append(f"{time.monotonic() - self._t0:6.2f} {line}")
            m = rx.search(line)
            if m:
                return m

    def expect_all(self, patterns: list[str], timeout: float) -> dict[str, re.Match]:
        """Every pattern matched by some line from now on, in any order (MAVProxy's mode
        announcements lag the vehicle's messages by up to 2 s)."""
        end = time.monotonic() + timeout
        found: dict[str, re.Match] = {}
        while len(found) < len(patterns):
            left = [p for p in patterns if p not in found]
            m = self.expect("|".join(f"(?:{p})" for p in left), max(end - time.monotonic(), 0.01))
            for p in left:
                pm = re.search(p, m.string)
                if pm:
                    found[p] = pm
        return found

    def transcript(self, last: int = 120) -> str:
        return "\n".join(self.lines[-last:])

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write("exit\n")
                self.proc.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        while True:                              # the rest of the output, for the transcript
            try:
                line = self._q.get(timeout=2)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(f"{time.monotonic() - self._t0:6.2f} {line}")


def _set_mode(mp: MavProxy, name: str, main: int, sub: int) -> None:
    """``mode NAME``; when MAVProxy cannot send it for PX4 (see the module docstring), the same
    MAV_CMD_DO_SET_MODE by hand: param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 main, param3 sub."""
    mp.send(f"mode {name}")
    m = mp.expect(rf"ERROR in command \['{name}'\]|Got COMMAND_ACK: DO_SET_MODE: (\w+)", 10)
    if m.group(1) is None:
        mp.send(f"long DO_SET_MODE 1 {main} {sub}")
        m = mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: (\w+)", 10)
    assert m.group(1) == "ACCEPTED", mp.transcript()


def _mission_file(path: Path) -> list[tuple[int, int]]:
    """A QGC WPL 110 file of NAV_WAYPOINTs in MAV_FRAME_GLOBAL_RELATIVE_ALT (PX4: seq 0 is the
    first item, no home line); returns the (lat, lon) 1e-7 deg of each."""
    rows, latlon = ["QGC WPL 110"], []
    for seq, (n, e) in enumerate(WAYPOINTS):
        lat, lon, _ = local_to_geodetic(n, e, 0.0)
        latlon.append((lat, lon))
        rows.append("\t".join(map(str, (seq, 0, 3, 16, 0, 0, 0, 0, f"{lat * 1e-7:.8f}", f"{lon * 1e-7:.8f}",
                                         TAKEOFF_ALT, 1))))
    path.write_text("\n".join(rows) + "\n")
    return latlon


def test_mavproxy_flies_params_takeoff_mission_land(tmp_path):
    hil, gcs_port = free_udp_port(), free_udp_port()
    sim_log, ap_log = tmp_path / "SIM.npz", tmp_path / "AP.npz"
    mp = MavProxy(tmp_path, f"udpin:127.0.0.1:{gcs_port}")
    sitl = None
    sitl_out = ""
    try:
        mp.expect(r"Waiting for heartbeat", 30)                  # bound to the GCS port
        sitl = subprocess.Popen(
            [sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
             "--speed", "2", "--duration", "600", "--log", str(sim_log), "--autopilot-log", str(ap_log)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
        mp.expect(r"online system 1\b", 60)
        # the full parameter download (MAVProxy tries MAVLink FTP first, then PARAM_REQUEST_LIST)
        n_params = int(mp.expect(r"Received (\d+) parameters", 60).group(1))
        # arming right at the first HEARTBEAT is TEMPORARILY_REJECTED ("estimator not ready"): wait
        # for SYS_STATUS to report the pre-arm check healthy, as a GCS's "ready to fly" does
        mp.send("watch SYS_STATUS")
        deadline = time.monotonic() + 30
        while not int(mp.expect(r"< SYS_STATUS \{.*onboard_control_sensors_health : (\d+)",
                                max(deadline - time.monotonic(), 0.01)).group(1)) & PREARM_CHECK:
            pass
        mp.send("watch COMMAND_LONG COMMAND_ACK PARAM_SET PARAM_VALUE MISSION_COUNT MISSION_ITEM_INT "
                "MISSION_ACK MISSION_ITEM_REACHED")
        mp.expect(r"Watching \[", 10)

        # -- parameters
        mp.send("param show MIS_TAKEOFF_ALT")
        assert float(mp.expect(r"MIS_TAKEOFF_ALT\s+(\S+)\s*$", 10).group(1)) == TAKEOFF_ALT
        mp.send("param fetch MIS_TAKEOFF_ALT")                 # PARAM_REQUEST_READ: the vehicle's value
        assert float(mp.expect(r"MIS_TAKEOFF_ALT = (\S+)", 10).group(1)) == TAKEOFF_ALT
        mp.send("param set MPC_XY_CRUISE 1.5")
        mp.expect(r"> PARAM_SET \{.*param_id : MPC_XY_CRUISE, param_value : 1\.5, param_type : 9\}", 10)
        mp.expect(r"< PARAM_VALUE \{param_id : MPC_XY_CRUISE, param_value : 1\.5,", 10)   # the echo
        mp.send("param show MPC_XY_CRUISE")
        assert float(mp.expect(r"MPC_XY_CRUISE\s+(\S+)\s*$", 10).group(1)) == 1.5
        mp.send("param fetch MPC_XY_CRUISE")
        assert float(mp.expect(r"MPC_XY_CRUISE = (\S+)", 10).group(1)) == 1.5

        # -- arm, take off (MAVProxy: COMMAND_LONG NAV_TAKEOFF, param7 = 2.5; no mode needed first)
        mp.send("arm throttle")
        mp.expect(r"> COMMAND_LONG \{.*command : 400, .*param1 : 1,", 10)
        mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10)
        mp.expect(r"\bARMED\b", 10)
        mp.send(f"takeoff {TAKEOFF_ALT}")
        mp.expect(r"> COMMAND_LONG \{.*command : 22, .*param7 : 2\.5\}", 10)
        mp.expect(r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED", 10)
        mp.expect_all([r"Mode TAKEOFF", r"AP: take-off complete"], 30)
        mp.expect(r"Mode LOITER", 15)                             # PX4 AUTO.LOITER = the vehicle's HOLD

        # -- the mission
        latlon = _mission_file(tmp_path / "mission.txt")
        mp.send(f"wp load {tmp_path / 'mission.txt'}")
        mp.expect(rf"Loaded {len(WAYPOINTS)} waypoints from", 10)
        mp.expect(rf"> MISSION_COUNT \{{.*count : {len(WAYPOINTS)},", 10)
        for seq, (lat, lon) in enumerate(latlon):
            m = mp.expect(rf"> MISSION_ITEM_INT \{{.*seq : {seq}, frame : (\d+), command : 16, .*"
                          r"x : (-?\d+), y : (-?\d+), z : (\S+), mission_type", 10)
            assert int(m.group(1)) == 3 and float(m.group(4).rstrip(",")) == TAKEOFF_ALT
            assert abs(int(m.group(2)) - lat) <= 1 and abs(int(m.group(3)) - lon) <= 1   # int() truncation
        mp.expect(rf"Sent all {len(WAYPOINTS)} waypoints", 10)
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10)
        mp.expect(rf"AP: mission of {len(WAYPOINTS)} items uploaded", 10)
        _set_mode(mp, "MISSION", 4, 4)
        mp.expect_all([r"Mode MISSION", r"AP: mission complete: holding"]
                      + [rf"< MISSION_ITEM_REACHED \{{seq : {seq}\}}" for seq in range(len(WAYPOINTS))], 60)
        mp.expect(r"Mode LOITER", 15)

        # -- land: the vehicle lands and disarms itself
        _set_mode(mp, "LAND", 4, 6)
        mp.expect_all([r"Mode LAND", r"AP: landed: disarmed", r"\bDISARMED\b"], 60)
    finally:
        mp.stop()
        if sitl is not None:
            if sitl.poll() is None:
                sitl.send_signal(signal.SIGINT)
            try:
                sitl_out, _ = sitl.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                sitl.kill()
                sitl_out, _ = sitl.communicate()
        print(mp.transcript(400))
        print(sitl_out)

    assert mp.proc.returncode is not None
    assert sitl.returncode == 0, sitl_out
    assert children_of_this_process() == []

    # MAVProxy's own state: the parameter file of the full download
    parm = dict(line.split()[:2] for line in (tmp_path / "mav.parm").read_text().splitlines() if line.strip())
    assert len(parm) == n_params and float(parm["MIS_TAKEOFF_ALT"]) == TAKEOFF_ALT and float(parm["GEO_KP"]) == 12
    assert (tmp_path / "mav.tlog").stat().st_size > 0

    # the vehicle's truth (physics) and mode log
    sim, ap = np.load(sim_log), np.load(ap_log)
    pos = sim["x"][:, 0:3]                                   # NED m about the origin
    alt = -pos[:, 2]
    print(f"truth: max altitude {alt.max():.3f} m, final position {pos[-1].round(4).tolist()}")
    assert abs(alt.max() - TAKEOFF_ALT) <= 0.1, alt.max()
    assert alt[-1] < 0.05 and alt[-1] >= 0.0                  # back on the ground
    for n, e in WAYPOINTS:                                    # each waypoint flown through, at altitude
        d = np.linalg.norm(pos - np.array([n, e, -TAKEOFF_ALT]), axis=1)
        print(f"waypoint N {n:g} E {e:g}: truth passed within {d.min():.3f} m")
        assert d.min() <= 0.25, ((n, e), d.min())
    modes = [str(m) for m in ap["mode"]]
    seq = [m for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    print("modes:", " -> ".join(seq))
    for want in ("takeoff", "hold", "mission", "land"):
        assert want in seq, seq
    assert seq.index("takeoff") < seq.index("mission") < seq.index("land"), seq
    assert seq[-1] == "disarmed" and not ap["armed"][-1], seq
