"""End to end with a third-party ground station: MAVProxy 1.8.x flies the SITL from piped stdin:
parameters, arm, take-off, an offboard goto, a mission, land.

MAVProxy runs interactively (``--daemon``/``--non-interactive`` do not read stdin) with
``--master=udpin:127.0.0.1:PORT``, the vehicle sending to PORT (PX4 style udpout); the test
types commands on its stdin and waits for the lines MAVProxy prints (its own announcements, the
vehicle's STATUSTEXTs as ``AP: ...`` and, through ``watch``, the raw MAVLink messages in both
directions). The flight is then checked on the SITL's own logs: the physics' truth states and
the flight stack's mode column.

MAVProxy behaviour this test works around (client side, not the vehicle's):

- ``mode NAME`` for a PX4 autopilot fails in MAVProxy 1.8.75 / pymavlink 2.4.50 with
  "ERROR in command [...]: required argument is not a float" (the mode module hands pymavlink's
  ``px4_map`` tuple to ``set_mode``, which only unpacks mode *names*); nothing is sent. The
  project's MAVProxy module ``gcs.mavproxy_px4modes`` fixes that client side (``module load
  gcs.mavproxy_px4modes``, as a user does, docs/px4.md); the test loads it and flies every mode by
  name: OFFBOARD, LOITER, MISSION, RTL, LAND.
- ``land`` sends MAV_CMD_DO_LAND_START (an ArduPilot mission landing sequence), not NAV_LAND.
- ``wp load`` scales x/y by 1e7 for every command with a location, whatever the frame, so a
  LOCAL_NED item in metres would arrive 1e3 times too far (MAVLink wants 1e4): the mission is
  written in MAV_FRAME_GLOBAL_RELATIVE_ALT (3) about the SITL origin.
- ``mode`` announcements are rate-limited to one per 2 s (a shorter mode may never be printed).
- ``position N E D`` (module cmdlong) sends one SET_POSITION_TARGET_LOCAL_NED in
  MAV_FRAME_BODY_NED (8), type_mask 3576 (position only); ``setpos`` (module SetPos, not loaded by
  default) and ``guided forward`` send body frames too (9, 8): none sends MAV_FRAME_LOCAL_NED,
  which is the only frame this vehicle flies ("position target: frame 8 not LOCAL_NED"). The goto
  is therefore typed with the generic sender of module ``message`` (not loaded by default):
  ``message SET_POSITION_TARGET_LOCAL_NED 0 1 1 1 2552 N E D 0 0 0 0 0 0 0 0`` (the arguments
  are ``eval``-ed and passed to pymavlink's ``*_send`` in field order). Each command sends once,
  so the test re-types it every 0.2 s wall (>= 1 per COM_OF_LOSS_T = 1 s at --speed 2) before
  and during OFFBOARD.

The streamed target has no yaw (type_mask 3576, as ``position`` sends): this is the regression
test of a flight-stack bug it found (``Commander._offboard_replan`` re-derived the held heading
from the last setpoint every tick; for some headings the Euler round trip drifted by 1 ulp, a new
transition was planned every 4 ms and the vehicle never left its hold point, ~1 run in 3). The
heading is now taken once per OFFBOARD entry.

Every wait is on a printed line with a wall-clock timeout that fails the test; no fixed sleeps
(the setpoint stream's 0.2 s period aside).
"""

from __future__ import annotations

import math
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

from autopilot.geodesy import local_to_geodetic
from sitl_helpers import children_of_this_process, free_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.realtime]

pytest.importorskip("MAVProxy", reason="MAVProxy is not installed in this environment")

ROOT = Path(__file__).resolve().parents[1]
TAKEOFF_ALT = 2.5
#: the mission: NED offsets (m) about the origin, flown at TAKEOFF_ALT above home
WAYPOINTS = [(2.0, 0.0), (2.0, 2.0), (0.0, 0.0)]
#: the offboard goto between take-off and mission: NED (m) about the origin, at TAKEOFF_ALT
GOTO = (1.5, -1.0, -TAKEOFF_ALT)
POSITION_TYPE_MASK = 3576       # what `position` sends: position only (vel, acc, yaw, yaw rate ignored)
GOTO_TYPE_MASK = 3576           # the streamed goto: position only, no yaw (see the module docstring)
WATCHED = ("COMMAND_LONG COMMAND_ACK PARAM_SET PARAM_VALUE MISSION_COUNT MISSION_ITEM_INT MISSION_ACK "
           "MISSION_ITEM_REACHED")
PREARM_CHECK = 1 << 28          # MAV_SYS_STATUS_PREARM_CHECK
#: ATTITUDE_QUATERNION, ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED, SERVO_OUTPUT_RAW, ACTUATOR_OUTPUT_STATUS
QUIETED = (31, 83, 85, 36, 375)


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
        self._wlock = threading.Lock()      # the setpoint streamer types from its own thread
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def send(self, cmd: str) -> None:
        with self._wlock:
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
                with self._wlock:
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


class Repeater:
    """Types ``cmd`` on MAVProxy's stdin every ``period`` s of wall time, from a thread, until
    ``stop()`` (MAVProxy's one-shot setpoint commands made a stream)."""

    def __init__(self, mp: MavProxy, cmd: str, period: float = 0.2):
        self.mp, self.cmd, self.period = mp, cmd, period
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                self.mp.send(self.cmd)
            except (BrokenPipeError, OSError, ValueError):
                return
            self.sent += 1
            self._stop.wait(self.period)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        assert not self._thread.is_alive()


def _mode_seen(mode: str) -> str:
    """MAVProxy's own view of the vehicle's mode: its "Mode X" line or, where that falls in its
    2 s between two announcements (a return then a land 20 ms apart, a 2 s landing), its prompt
    "X>" on the lines it prints while it believes the mode X."""
    return rf"Mode {mode}\b|(?:^|\s){mode}> "


def _set_mode(mp: MavProxy, name: str, main: int, sub: int) -> None:
    """``mode NAME`` (with ``gcs.mavproxy_px4modes`` loaded): MAVProxy's DO_SET_MODE is PX4's
    (param1 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 main, param3 sub) and is ACCEPTED."""
    mp.send(f"mode {name}")
    m = mp.expect(r"ERROR in command|> COMMAND_LONG \{.*command : 176, .*param1 : (\d+), param2 : (\d+), "
                  r"param3 : (\d+),", 10)
    assert m.group(1) is not None and int(m.group(1)) & 1 and (int(m.group(2)), int(m.group(3))) == (main, sub), \
        mp.transcript()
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


@pytest.mark.seconds(31)
def test_mavproxy_flies_params_takeoff_mission_land(tmp_path):
    hil, gcs_port = free_port(), free_port()
    sim_log, ap_log = tmp_path / "SIM.npz", tmp_path / "AP.npz"
    mp = MavProxy(tmp_path, f"udpin:127.0.0.1:{gcs_port}")
    sitl = None
    sitl_out = ""
    try:
        mp.expect(r"Waiting for heartbeat", 30)                  # bound to the GCS port
        sitl = subprocess.Popen(
            # motion capture alone (the thesis' indoor set-up): the global frame of the mission file is
            # the conventional origin exactly (with GNSS it is placed by the receiver's first fix,
            # ~0.4 m off: tests/test_px4_experience.py flies that)
            [sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
             "--no-api", "--position", "mocap", "--speed", "2", "--duration", "600", "--log", str(sim_log),
             "--autopilot-log", str(ap_log), "--log-dir", str(tmp_path / "logs")],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
        mp.expect(r"online system 1\b", 60)
        mp.send("module load gcs.mavproxy_px4modes")            # PX4 mode names (see the module docstring)
        mp.expect(r"Loaded module gcs.mavproxy_px4modes", 10)
        # the 50 Hz streams this test does not read, at 2 Hz (SET_MESSAGE_INTERVAL, as on a slow link):
        # a starved MAVProxy that falls behind ~700 datagrams a second at --speed 2 has its socket
        # drop some, a STATUSTEXT among them (each is sent once, as PX4 sends it)
        for msg_id in QUIETED:
            mp.send(f"long SET_MESSAGE_INTERVAL {msg_id} 500000")
            mp.expect(r"Got COMMAND_ACK: SET_MESSAGE_INTERVAL: ACCEPTED", 10)
        # the full parameter download (MAVProxy tries MAVLink FTP first, then PARAM_REQUEST_LIST)
        n_params = int(mp.expect(r"Received (\d+) parameters", 60).group(1))
        # arming right at the first HEARTBEAT is TEMPORARILY_REJECTED ("estimator not ready"): wait
        # for SYS_STATUS to report the pre-arm check healthy, as a GCS's "ready to fly" does
        mp.send("watch SYS_STATUS")
        deadline = time.monotonic() + 30
        while not int(mp.expect(r"< SYS_STATUS \{.*onboard_control_sensors_health : (\d+)",
                                max(deadline - time.monotonic(), 0.01)).group(1)) & PREARM_CHECK:
            pass
        mp.send(f"watch {WATCHED}")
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
        mp.send(f"param set RTL_RETURN_ALT {TAKEOFF_ALT}")         # the return flies at the mission's height
        mp.expect(rf"< PARAM_VALUE \{{param_id : RTL_RETURN_ALT, param_value : {TAKEOFF_ALT},", 10)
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

        # -- offboard goto. MAVProxy's `position` sends BODY_NED (8): the vehicle rejects it
        mp.send(f"watch {WATCHED} SET_POSITION_TARGET_LOCAL_NED")
        mp.expect(r"Watching \[", 10)
        mp.send("position {:g} {:g} {:g}".format(*GOTO))
        m = mp.expect(r"> SET_POSITION_TARGET_LOCAL_NED \{.*coordinate_frame : (\d+), type_mask : (\d+), "
                      r"x : (\S+), y : (\S+), z : (\S+), vx", 10)
        position_sent = m.string[m.start() + 2:]
        assert (int(m.group(1)), int(m.group(2))) == (8, POSITION_TYPE_MASK), position_sent
        assert tuple(float(v.rstrip(",")) for v in m.group(3, 4, 5)) == GOTO, position_sent
        mp.expect(r"AP: position target: frame 8 not LOCAL_NED", 10)
        # the same target in LOCAL_NED through the generic sender, streamed
        mp.send("module load message")
        mp.expect(r"Loaded module message", 10)
        goto_cmd = ("message SET_POSITION_TARGET_LOCAL_NED 0 1 1 1 {} {:g} {:g} {:g} 0 0 0 0 0 0 0 0"
                    .format(GOTO_TYPE_MASK, *GOTO))
        stream = Repeater(mp, goto_cmd, 0.2)
        try:
            m = mp.expect(r"> SET_POSITION_TARGET_LOCAL_NED \{.*target_system : 1, target_component : 1, "
                          r"coordinate_frame : (\d+), type_mask : (\d+), x : (\S+), y : (\S+), z : (\S+), vx", 10)
            message_sent = m.string[m.start() + 2:]
            assert (int(m.group(1)), int(m.group(2))) == (1, GOTO_TYPE_MASK), message_sent
            assert tuple(float(v.rstrip(",")) for v in m.group(3, 4, 5)) == GOTO, message_sent
            mp.expect(r"> SET_POSITION_TARGET_LOCAL_NED \{", 5)           # a second one: a stream
            _set_mode(mp, "OFFBOARD", 6, 0)
            # the estimate (LOCAL_POSITION_NED, 50 Hz of simulation time) at the target and at rest
            mp.send(f"watch {WATCHED} SET_POSITION_TARGET_LOCAL_NED LOCAL_POSITION_NED")
            mp.expect(r"Watching \[", 10)
            t_goto, deadline = time.monotonic(), time.monotonic() + 20
            mode_seen, at_rest, est = False, 0, None
            num = r"(-?[\d.]+(?:e[-+]?\d+)?)"
            lpn = (r"< LOCAL_POSITION_NED \{time_boot_ms : \d+, "
                   + ", ".join(f"{f} : {num}" for f in ("x", "y", "z", "vx", "vy", "vz")) + r"\}")
            while not (mode_seen and at_rest >= 10):            # 10 samples: 0.2 s of simulation time
                m = mp.expect(rf"Mode OFFBOARD|AP: offboard setpoints lost|{lpn}",
                              max(deadline - time.monotonic(), 0.01))
                if m.group(0).startswith("Mode"):
                    mode_seen = True
                elif m.group(0).startswith("AP:"):
                    pytest.fail("offboard setpoint stream lost\n" + mp.transcript())
                else:
                    est = [float(v) for v in m.groups()]
                    near = math.dist(est[:3], GOTO) <= 0.03 and math.hypot(*est[3:]) <= 0.05
                    at_rest = at_rest + 1 if near else 0
            goto_wall_s = time.monotonic() - t_goto
        finally:
            stream.stop()
        _set_mode(mp, "LOITER", 4, 3)                              # HOLD, before the stream's loss timeout
        mp.send(f"watch {WATCHED}")
        mp.expect(r"Watching \[", 10)
        mp.expect(r"Mode LOITER", 15)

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
        mp.expect(_mode_seen("LOITER"), 15)

        # -- return (the mission ended over home, at RTL_RETURN_ALT), then land: the vehicle lands
        # and disarms itself
        _set_mode(mp, "RTL", 4, 5)
        mp.expect(r"AP: returning to home", 15)                  # (its "Mode RTL" may fall in MAVProxy's 2 s)
        _set_mode(mp, "LAND", 4, 6)
        mp.expect_all([_mode_seen("LAND"), r"AP: landed: disarmed", r"\bDISARMED\b"], 60)

        # -- the flight's ULog over MAVLink's log protocol, as `log list` and `log download` fetch it
        mp.send("log list")
        listed_size = int(mp.expect(r"Log 0  numLogs 1 lastLog 0 size (\d+)", 15).group(1))
        mp.send(f"log download 0 {tmp_path / 'flight-download.ulg'}")
        # (9 s alone at --speed 2; a starved MAVProxy drops pieces and asks for its gaps after)
        mp.expect(r"Finished downloading .*flight-download\.ulg", 150)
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
    assert sitl.returncode == 130, sitl_out              # stopped with SIGINT, as a terminal's Ctrl-C
    assert children_of_this_process() == []

    # MAVProxy's own state: the parameter file of the full download
    parm = dict(line.split()[:2] for line in (tmp_path / "mav.parm").read_text().splitlines() if line.strip())
    assert len(parm) == n_params and float(parm["MIS_TAKEOFF_ALT"]) == TAKEOFF_ALT and float(parm["GEO_KP"]) == 12
    assert (tmp_path / "mav.tlog").stat().st_size > 0
    (ulg,) = (tmp_path / "logs").glob("*/*/flight.ulg")
    got = (tmp_path / "flight-download.ulg").read_bytes()
    assert len(got) == listed_size > 100_000 and ulg.read_bytes()[:listed_size] == got   # as listed, byte for byte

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
    for want in ("takeoff", "hold", "offboard", "mission", "rtl", "land"):
        assert want in seq, seq
    assert (seq.index("takeoff") < seq.index("offboard") < seq.index("mission") < seq.index("rtl")
            < seq.index("land")), seq
    assert seq[seq.index("offboard") + 1] == "hold", seq               # left by our HOLD, not a failsafe
    # the goto on the truth: the physics' state at the autopilot's offboard log times (nearest)
    t_ob = ap["t"][np.array(modes) == "offboard"]
    k = np.clip(np.searchsorted(sim["t"], t_ob), 1, len(sim["t"]) - 1)
    k -= (t_ob - sim["t"][k - 1]) < (sim["t"][k] - t_ob)
    d_ob = np.linalg.norm(pos[k] - np.array(GOTO), axis=1)
    print(f"MAVProxy `position` sent: {position_sent}")
    print(f"`message` sent (x{stream.sent}, every 0.2 s wall): {message_sent}")
    print(f"offboard goto {GOTO}: {t_ob[-1] - t_ob[0]:.2f} s simulated in offboard ({len(t_ob)} log rows), "
          f"estimate at rest within 0.03 m after {goto_wall_s:.2f} s wall (last {np.round(est, 4).tolist()}); "
          f"truth: start {d_ob[0]:.3f} m from the target, closest {d_ob.min():.4f} m, "
          f"at the end of offboard {d_ob[-1]:.4f} m")
    assert d_ob.min() <= 0.1 and d_ob[-1] <= 0.1, (d_ob.min(), d_ob[-1])
    assert seq[-1] == "disarmed" and not ap["armed"][-1], seq
