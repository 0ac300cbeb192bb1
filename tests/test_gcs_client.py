"""The ground-station client and CLI (``gcs.client``, ``tiltgcs``).

Against the real SITL (lockstep) for the flight commands; against a small in-test fake vehicle
for the PARAM and MISSION microservices (their exchanges exactly as MAVLink specifies them,
with a lost message on each side). Every wait is on messages or on the vehicle's telemetry;
wall-clock timeouts only turn a hang into a failure.
"""

import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.cli import main as gcs
from gcs.client import CsvPlan, Vehicle, euler_to_rot, quat_to_rot, rot_to_euler, rot_to_quat
from sitl_helpers import children_of_this_process, free_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

M = mavlink


def _json_status(url, capsys):
    assert gcs(["--url", url, "status", "--json"]) == 0
    out = capsys.readouterr().out              # the earlier commands' lines, then the document
    return json.loads(out[out.index("{\n"):])


# -- the real SITL ------------------------------------------------------------------------------

@pytest.mark.waits
@pytest.mark.seconds(40)
def test_cli_flies_the_sitl_status_arm_takeoff_goto_roll_fly_land_disarm(capsys, tmp_path):
    gport, hil = free_port(), free_port()
    url = f"udpin:127.0.0.1:{gport}"
    # paced at 4x, not lockstep: the ground station is not in the lockstep, and a lockstep vehicle
    # on a loaded machine outran its starved stream (0.1 s of wall time was a second of the eight
    # without setpoints, 0.24 m off; at 4x the same stalls leave it within 0.08 m, as
    # the closing note of issue 29 measured)
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs",
                             f"udpout:127.0.0.1:{gport}", "--no-api", "--duration", "900", "--speed", "4"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with Vehicle.connect(url, timeout=120.0) as v:       # the SITL's start-up: a generous bound
            v.wait_state()
        s = _json_status(url, capsys)
        assert s["armed"] is False and s["mode"] == "hold" and s["px4_mode"] == [4, 3]
        assert np.abs(s["position_m"]).max() < 0.05 and np.abs(s["attitude_deg"][:2]).max() < 1.0

        assert gcs(["--url", url, "arm"]) == 0
        assert gcs(["--url", url, "takeoff", "2.5"]) == 0            # waits on the telemetry: HOLD at 2.5 m
        s = _json_status(url, capsys)
        assert s["armed"] and s["mode"] == "hold"
        assert s["position_m"][2] == pytest.approx(-2.5, abs=0.1)
        assert np.abs(s["position_m"][:2]).max() < 0.1

        # rejections name the MAV_RESULT and carry the vehicle's STATUSTEXT
        assert gcs(["--url", url, "disarm"]) == 1
        assert re.search(r"disarm rejected: MAV_RESULT_DENIED.*not landed", capsys.readouterr().err)
        assert gcs(["--url", url, "mode", "offboard"]) == 1
        assert re.search(r"MAV_RESULT_TEMPORARILY_REJECTED.*no position setpoint stream", capsys.readouterr().err)

        # beyond the vehicle's attitude limit: one line naming it, exit 1, never in OFFBOARD (the
        # global --url after the command works too)
        rc = gcs(["goto", "0", "0", "-2.5", "--roll", "80", "--url", url])
        err = capsys.readouterr().err
        assert rc == 1, err
        assert err.count("\n") == 1 and "it holds" in err, err
        assert "roll 80 > 60 deg (the limit is its parameter TS_MAX_TILT)" in err, err
        s = _json_status(url, capsys)
        assert s["armed"] and s["mode"] == "hold"

        # position and attitude independently: 1 1 -2.5 with 10 deg of roll
        assert gcs(["--url", url, "goto", "1", "1", "-2.5", "--roll", "10"]) == 0
        assert "reached 1 1 -2.5" in capsys.readouterr().out
        with Vehicle.connect(url, timeout=10.0) as v:
            rows = []
            while len(rows) < 50:                               # 1 s of the vehicle's time in HOLD
                assert v.recv(["LOCAL_POSITION_NED"], 10.0) is not None
                if v.rotation is not None:
                    rows.append((v.position, np.degrees(rot_to_euler(v.rotation))))
            assert v.mode == "hold" and v.armed
        pos = np.array([r[0] for r in rows])
        att = np.array([r[1] for r in rows])
        assert np.linalg.norm(pos - [1.0, 1.0, -2.5], axis=1).max() <= 0.1
        assert np.abs(att[:, 0] - 10.0).max() <= 2.0 and np.abs(att[:, 1]).max() <= 2.0

        # parameters on the real vehicle: read, write, a refused write keeps the old value
        assert gcs(["--url", url, "param", "get", "MIS_TAKEOFF_ALT"]) == 0
        assert "2.5" in capsys.readouterr().out
        assert gcs(["--url", url, "param", "set", "MPC_XY_CRUISE", "1.5"]) == 0
        # the eight's offboard stream from a starved test process may pause past 1 s of vehicle time
        assert gcs(["--url", url, "param", "set", "COM_OF_LOSS_T", "5"]) == 0
        assert gcs(["--url", url, "param", "set", "GEO_KP", "9999"]) == 1
        assert re.search(r"out of range", capsys.readouterr().err)
        assert gcs(["--url", url, "param", "list"]) == 0
        listed = dict(line.split() for line in capsys.readouterr().out.strip().splitlines())
        from autopilot.control import load_law
        from autopilot.parameters import Parameters
        from params import load_airframe

        served = Parameters(load_law("geometric").parameters, load_airframe("tiltarm"))
        assert len(listed) == len(served) > 40 and float(listed["MPC_XY_CRUISE"]) == 1.5
        assert float(listed["GEO_KP"]) == 12.0 and listed["NAV_DLL_ACT"] == "0"       # an INT32 one, as an integer
        # a mission on the real vehicle: upload, download, start, completed where it ends
        mfile = tmp_path / "square.csv"
        mfile.write_text("n,e,d,yaw_deg\n1.5,1.0,-2.5,0\n1.0,1.0,-2.5,0\n")
        assert gcs(["--url", url, "mission", "upload", str(mfile)]) == 0
        assert gcs(["--url", url, "mission", "download"]) == 0
        assert "1.5" in capsys.readouterr().out
        assert gcs(["--url", url, "mission", "start"]) == 0
        with Vehicle.connect(url, timeout=10.0) as v:
            v.wait_until(lambda: v.mode == "mission", "mission mode", 10.0)
            v.wait_until(lambda: v.mode == "hold", "mission complete", 30.0)
            np.testing.assert_allclose(v.position, [1.0, 1.0, -2.5], atol=0.2)
        # a short live recording of the telemetry
        rrd = tmp_path / "live.rrd"
        assert gcs(["--url", url, "record", str(rrd), "--duration", "0.5"]) == 0
        assert rrd.stat().st_size > 0 and "LOCAL_POSITION_NED" in capsys.readouterr().out
        # the live viewer: a gRPC server and the web viewer, its URL printed (headless)
        ports = [free_port(), free_port()]
        assert gcs(["--url", url, "view", "--duration", "0.5", "--grpc-port", str(ports[0]),
                    "--web-port", str(ports[1])]) == 0
        out = capsys.readouterr().out
        assert f"web viewer http://127.0.0.1:{ports[1]}/" in out and f":{ports[0]}" in out, out

        # the lemniscate streamed at 50 Hz of the vehicle's time, from where the vehicle is
        assert gcs(["--url", url, "fly", "eight"]) == 0
        out = capsys.readouterr().out
        err_max = float(re.search(r"position error max ([0-9.]+) m", out).group(1))
        n = int(re.search(r"([0-9]+) samples", out).group(1))
        assert n >= 45 * 50 * 0.95 and err_max <= 0.12, out      # in-process the eight's max is ~0.08 m
        s = _json_status(url, capsys)
        assert np.linalg.norm(np.array(s["position_m"]) - [1.0, 1.0, -2.5]) <= 0.1   # the eight ends where it began

        assert gcs(["--url", url, "watch", "--duration", "0.3"]) == 0
        assert re.search(r"ARMED .* pos n", capsys.readouterr().out)

        assert gcs(["--url", url, "land"]) == 0                  # waits until the land detector disarms
        s = _json_status(url, capsys)
        assert s["armed"] is False
        assert s["position_m"][2] == pytest.approx(0.0, abs=0.1)
        np.testing.assert_allclose(s["position_m"][:2], [1.0, 1.0], atol=0.1)
        assert gcs(["--url", url, "disarm"]) == 0                # already disarmed: accepted
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert children_of_this_process() == [] and proc.returncode in (0, 130)


# -- a fake vehicle for the PARAM and MISSION microservices -------------------------------------------

def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _int_as_float(i: int) -> float:
    return struct.unpack("<f", struct.pack("<i", i))[0]          # PX4: INT32 byte-wise in the float


def _float_as_int(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", f))[0]


class FakeVehicle(threading.Thread):
    """System 1/1 sending to the GCS port: heartbeats, the PARAM protocol (REAL32 and INT32, the
    latter byte-wise as PX4 and its AUTOPILOT_VERSION say), PREFLIGHT_STORAGE, the mission
    protocol and DO_SET_MODE. It loses one PARAM_VALUE of the first list, the first
    MISSION_ITEM_INT 1 of the first upload (and re-requests it), its own first
    MISSION_REQUEST_INT 2 (and re-requests it), and the GCS's first download request of item 1."""

    RETRY_S = 0.3
    MAX_ITEMS = 5

    def __init__(self, gcs_port: int):
        super().__init__(daemon=True)
        self.dest = ("127.0.0.1", gcs_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        self.params = {"MPC_XY_VEL_MAX": [M.MAV_PARAM_TYPE_REAL32, 12.0, (0.0, 20.0)],
                       "COM_DISARM_PRFLT": [M.MAV_PARAM_TYPE_REAL32, 10.0, (-1.0, 100.0)],
                       "NAV_DLL_ACT": [M.MAV_PARAM_TYPE_INT32, 3, (0, 3)],
                       "MPC_Z_VEL_MAX_UP": [M.MAV_PARAM_TYPE_REAL32, 3.0, (0.5, 8.0)]}
        self.names = list(self.params)
        self.saved = 0
        self.mission: list = []
        self.mode = (4, 3)
        self.lost = {"param_value": 1, "item1": 1, "request2": 1, "download_request1": 1}
        self.ack_lost = 0            #: final MISSION_ACKs to lose
        self.late_request = False    #: re-request the item before the last once the upload is done
        self.item_receipts: dict[int, int] = {}
        self.requests_sent: dict[int, int] = {}
        self.download_acked = 0
        self.errors: list[str] = []
        self.handled = threading.Condition()
        self._up = None
        self._halt = threading.Event()
        self._next_hb = 0.0

    def wait_for(self, pred, timeout=5.0) -> bool:
        """Until ``pred()`` holds after a message the fake handled (what the GCS sent last may
        still be in flight when its command returns)."""
        with self.handled:
            return self.handled.wait_for(pred, timeout)

    def stop(self):
        self._halt.set()
        self.join(5)
        self.sock.close()

    def send(self, msg, addr=None):
        try:
            self.sock.sendto(msg.pack(self.mav), addr or self.dest)
        except OSError:
            pass                                        # no GCS listening yet

    def text(self, s, sev=M.MAV_SEVERITY_WARNING):
        self.send(self.mav.statustext_encode(sev, s.encode()[:50]))

    def run(self):
        while not self._halt.is_set():
            now = time.monotonic()
            if now >= self._next_hb:
                self._next_hb = now + 0.05
                custom = self.mode[0] << 16 | self.mode[1] << 24
                self.send(self.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom, M.MAV_STATE_STANDBY))
            u = self._up
            if u is not None and now - u["t"] > self.RETRY_S:
                self._request(u["next"])                  # the item did not come: ask again
            try:
                data, addr = self.sock.recvfrom(4096)
            except (socket.timeout, OSError):
                continue
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and getattr(m, "target_system", 1) in (0, 1):
                    with self.handled:
                        try:
                            getattr(self, "on_" + m.get_type().lower(), lambda m: None)(m)
                        except Exception as exc:            # a test failure, not a dead thread
                            self.errors.append(repr(exc))
                        self.handled.notify_all()

    # parameters
    def value(self, name):
        ptype, v, _ = self.params[name]
        wire = _int_as_float(v) if ptype == M.MAV_PARAM_TYPE_INT32 else v
        return self.mav.param_value_encode(name.encode(), wire, ptype, len(self.names), self.names.index(name))

    def on_param_request_list(self, m):
        for i, name in enumerate(self.names):
            if i == 2 and self.lost["param_value"]:
                self.lost["param_value"] -= 1            # lost on the way
                continue
            self.send(self.value(name))

    def on_param_request_read(self, m):
        name = self.names[m.param_index] if 0 <= m.param_index < len(self.names) else m.param_id
        if name not in self.params:
            self.text(f"param read: unknown {name!r}")
            return
        self.send(self.value(name))

    def on_param_set(self, m):
        name = m.param_id
        if name not in self.params:
            self.text(f"param set: unknown {name!r}")
            return
        ptype, old, (lo, hi) = self.params[name]
        new = _float_as_int(m.param_value) if ptype == M.MAV_PARAM_TYPE_INT32 else m.param_value
        if m.param_type != ptype or not lo <= new <= hi:
            self.send(self.value(name))                  # the stored (old) value ...
            self.text(f"param set {name}: {new:g} out of [{lo:g}, {hi:g}]")   # ... and why
            return
        self.params[name][1] = new
        self.send(self.value(name))

    # commands
    def ack(self, m, result):
        self.send(self.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def on_command_long(self, m):
        if m.command == M.MAV_CMD_PREFLIGHT_STORAGE and m.param1 == 1:
            self.saved += 1
            self.ack(m, M.MAV_RESULT_ACCEPTED)
        elif m.command == M.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.ack(m, M.MAV_RESULT_ACCEPTED)
            self.send(self.mav.autopilot_version_encode(
                M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1))
        elif m.command == M.MAV_CMD_DO_SET_MODE and (int(m.param2), int(m.param3)) == (4, 4):
            if not self.mission:
                self.ack(m, M.MAV_RESULT_DENIED)
                self.text("mission denied: no mission uploaded")
            else:
                self.mode = (4, 4)
                self.ack(m, M.MAV_RESULT_ACCEPTED)
        else:
            self.ack(m, M.MAV_RESULT_UNSUPPORTED)
            self.text(f"command {m.command} not supported")

    # mission upload: the vehicle asks for each item, and again when one does not come
    def _request(self, seq):
        u = self._up
        u["t"] = time.monotonic()
        if seq == 2 and self.lost["request2"]:
            self.lost["request2"] -= 1                   # our request is lost: the timer asks again
            return
        self.requests_sent[seq] = self.requests_sent.get(seq, 0) + 1
        self.send(self.mav.mission_request_int_encode(u["sys"], u["comp"], seq, M.MAV_MISSION_TYPE_MISSION))

    def on_mission_count(self, m):
        if m.count > self.MAX_ITEMS:
            self.send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_NO_SPACE,
                                                  M.MAV_MISSION_TYPE_MISSION))
            self.text(f"mission: at most {self.MAX_ITEMS} items")
            return
        if m.count == 0:
            self.mission = []
            self.send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_ACCEPTED,
                                                  M.MAV_MISSION_TYPE_MISSION))
            return
        self._up = {"sys": m.get_srcSystem(), "comp": m.get_srcComponent(), "items": [None] * m.count,
                    "next": 0, "t": 0.0}
        self._request(0)

    def on_mission_item_int(self, m):
        u = self._up
        self.item_receipts[m.seq] = self.item_receipts.get(m.seq, 0) + 1
        if u is None and self.mission and m.seq == len(self.mission) - 1:
            self._ack_upload(m.get_srcSystem(), m.get_srcComponent())   # a repeated last item: its ACK again
            return
        if u is None or m.seq != u["next"]:
            return
        if m.seq == 1 and self.lost["item1"]:
            self.lost["item1"] -= 1                      # the item is lost: the timer asks again
            return
        assert m.frame == M.MAV_FRAME_LOCAL_NED and m.mission_type == M.MAV_MISSION_TYPE_MISSION
        u["items"][m.seq] = (m.x * 1e-4, m.y * 1e-4, m.z, m.param4, m.command)
        u["next"] += 1
        if u["next"] < len(u["items"]):
            self._request(u["next"])
            return
        self.mission = u["items"]
        self._up = None
        if self.late_request:              # a re-request of an earlier item, arriving after the last one
            self.late_request = False
            self.send(self.mav.mission_request_int_encode(u["sys"], u["comp"], len(self.mission) - 2,
                                                          M.MAV_MISSION_TYPE_MISSION))
        self._ack_upload(u["sys"], u["comp"])

    def _ack_upload(self, system, component):
        if self.ack_lost:
            self.ack_lost -= 1                           # the ACK is lost on the way
            return
        self.send(self.mav.mission_ack_encode(system, component, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION))

    # mission download
    def on_mission_request_list(self, m):
        self.send(self.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), len(self.mission),
                                                M.MAV_MISSION_TYPE_MISSION))

    def on_mission_request_int(self, m):
        if m.seq == 1 and self.lost["download_request1"]:
            self.lost["download_request1"] -= 1          # the GCS's request is lost: it asks again
            return
        x, y, z, yaw, cmd = self.mission[m.seq]
        self.send(self.mav.mission_item_int_encode(m.get_srcSystem(), m.get_srcComponent(), m.seq,
                                                   M.MAV_FRAME_LOCAL_NED, cmd, 0, 1, 0, 0, 0, yaw,
                                                   int(round(x * 1e4)), int(round(y * 1e4)), z,
                                                   M.MAV_MISSION_TYPE_MISSION))

    def on_mission_ack(self, m):
        self.download_acked += 1

    def on_mission_clear_all(self, m):
        self.mission = []
        self.send(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_ACCEPTED,
                                              M.MAV_MISSION_TYPE_MISSION))


@pytest.fixture
def fake():
    port = free_port()
    v = FakeVehicle(port)
    v.start()
    v.url = f"udpin:127.0.0.1:{port}"
    yield v
    v.stop()
    assert v.errors == []


def test_params_list_get_set_rejected_save_load(fake, tmp_path, capsys):
    url = fake.url
    assert gcs(["--url", url, "param", "list"]) == 0             # index 2 was lost: re-read by index
    out = capsys.readouterr().out.split("\n")
    assert out[:4] == ["MPC_XY_VEL_MAX 12", "COM_DISARM_PRFLT 10", "NAV_DLL_ACT 3", "MPC_Z_VEL_MAX_UP 3"]
    assert gcs(["--url", url, "param", "get", "NAV_DLL_ACT"]) == 0
    assert capsys.readouterr().out == "NAV_DLL_ACT 3\n"
    assert gcs(["--url", url, "param", "set", "MPC_XY_VEL_MAX", "7.3"]) == 0
    assert capsys.readouterr().out == f"MPC_XY_VEL_MAX {_f32(7.3):.9g}\n"
    assert fake.params["MPC_XY_VEL_MAX"][1] == _f32(7.3)
    assert gcs(["--url", url, "param", "set", "NAV_DLL_ACT", "1"]) == 0   # INT32, byte-wise
    assert fake.params["NAV_DLL_ACT"][1] == 1
    # rejected: the vehicle echoes the old value and says why
    assert gcs(["--url", url, "param", "set", "MPC_XY_VEL_MAX", "99"]) == 1
    err = capsys.readouterr().err
    assert "MPC_XY_VEL_MAX = 99 rejected: the vehicle kept 7.3" in err and "99 out of [0, 20]" in err
    assert fake.params["MPC_XY_VEL_MAX"][1] == _f32(7.3)
    assert gcs(["--url", url, "param", "set", "NAV_DLL_ACT", "1.5"]) == 2       # not an integer
    assert gcs(["--url", url, "param", "get", "NO_SUCH"]) == 1
    assert "unknown 'NO_SUCH'" in capsys.readouterr().err
    assert gcs(["--url", url, "param", "save"]) == 0 and fake.saved == 1
    good = tmp_path / "good.params"
    good.write_text("# tuning\nMPC_XY_VEL_MAX 5.5\n1\t1\tCOM_DISARM_PRFLT\t4\t9\n")   # ours and QGC's lines
    assert gcs(["--url", url, "param", "load", str(good)]) == 0
    assert fake.params["MPC_XY_VEL_MAX"][1] == 5.5 and fake.params["COM_DISARM_PRFLT"][1] == 4.0
    partly = tmp_path / "partly.params"
    partly.write_text("MPC_Z_VEL_MAX_UP 2\nMPC_XY_VEL_MAX 50\n")
    assert gcs(["--url", url, "param", "load", str(partly)]) == 1
    assert "1 of 2 parameters not set: MPC_XY_VEL_MAX" in capsys.readouterr().err
    assert fake.params["MPC_Z_VEL_MAX_UP"][1] == 2.0 and fake.params["MPC_XY_VEL_MAX"][1] == 5.5
    bad = tmp_path / "bad.params"
    bad.write_text("MPC_XY_VEL_MAX 1\nCOM_DISARM_PRFLT lots\n")
    assert gcs(["--url", url, "param", "load", str(bad)]) == 2   # refused before anything is sent
    assert "bad.params:2" in capsys.readouterr().err and fake.params["MPC_XY_VEL_MAX"][1] == 5.5


def test_mission_upload_survives_a_late_re_request_and_a_lost_ack(fake):
    """The vehicle has every item and acknowledges, but the ACK is lost, and a late re-request of
    an earlier item arrives after the last one was sent: the GCS answers it, and on the silence
    that follows sends the last item again, which the vehicle acknowledges again."""
    from gcs.client import Vehicle, Waypoint

    fake.lost.update(item1=0, request2=0)
    fake.ack_lost, fake.late_request = 1, True
    with Vehicle.connect(fake.url, timeout=10.0) as v:
        v.mission_upload([Waypoint(1.0, 0.0, -2.0), Waypoint(1.0, 1.0, -2.0), Waypoint(0.0, 1.0, -2.0)])
    assert len(fake.mission) == 3 and fake.ack_lost == 0 and not fake.late_request
    assert fake.item_receipts == {0: 1, 1: 2, 2: 2}              # item 1 asked late, item 2 sent again


def test_mission_upload_with_lost_messages_download_clear_start(fake, tmp_path, capsys):
    url = fake.url
    plan = tmp_path / "square.csv"
    plan.write_text("n,e,d,yaw_deg\n0,0,-2.5,0\n2.5,0,-2.5,90\n2.5,-1.25,-3,\n0,0,-2.5,-90,land\n")
    assert gcs(["--url", url, "mission", "start"]) == 1          # nothing uploaded yet
    assert re.search(r"MAV_RESULT_DENIED.*no mission uploaded", capsys.readouterr().err)
    assert gcs(["--url", url, "mission", "upload", str(plan)]) == 0
    assert "uploaded 4 waypoint(s)" in capsys.readouterr().out
    assert fake.lost == {"param_value": 1, "item1": 0, "request2": 0, "download_request1": 1}
    assert fake.item_receipts[1] == 2                            # re-requested, answered again
    assert fake.requests_sent[2] == 1 and fake.item_receipts[2] == 1   # its lost request: asked again
    got = np.array([w[:3] for w in fake.mission])
    np.testing.assert_allclose(got, [[0, 0, -2.5], [2.5, 0, -2.5], [2.5, -1.25, -3], [0, 0, -2.5]], atol=1e-6)
    assert [w[3] for w in fake.mission][:2] == [0.0, 90.0] and math.isnan(fake.mission[2][3])
    assert [w[4] for w in fake.mission] == [M.MAV_CMD_NAV_WAYPOINT] * 3 + [M.MAV_CMD_NAV_LAND]

    out = tmp_path / "back.csv"
    assert gcs(["--url", url, "mission", "download", str(out)]) == 0   # our request of item 1 lost once
    assert fake.lost["download_request1"] == 0 and fake.wait_for(lambda: fake.download_acked == 1)
    assert out.read_text() == ("n,e,d,yaw_deg,kind\n0.0000,0.0000,-2.5,0,waypoint\n2.5000,0.0000,-2.5,90,waypoint\n"
                               "2.5000,-1.2500,-3,,waypoint\n0.0000,0.0000,-2.5,-90,land\n")
    capsys.readouterr()
    assert gcs(["--url", url, "mission", "start"]) == 0 and fake.mode == (4, 4)
    assert gcs(["--url", url, "mission", "clear"]) == 0 and fake.mission == []
    js = tmp_path / "m.json"
    js.write_text(json.dumps([{"n": 1, "e": 2, "d": -3, "yaw_deg": 45}, {"n": 0, "e": 0, "d": -3}]))
    assert gcs(["--url", url, "mission", "upload", str(js)]) == 0
    assert fake.mission[0][:4] == (1.0, 2.0, -3.0, 45.0)
    assert gcs(["--url", url, "mission", "download"]) == 0             # CSV to stdout
    assert capsys.readouterr().out.endswith("n,e,d,yaw_deg\n1.0000,2.0000,-3,45\n0.0000,0.0000,-3,\n")
    big = tmp_path / "big.csv"
    big.write_text("".join(f"{i},0,-2\n" for i in range(6)))
    assert gcs(["--url", url, "mission", "upload", str(big)]) == 1       # the vehicle has no room
    err = capsys.readouterr().err
    assert "MAV_MISSION_NO_SPACE" in err and "at most 5 items" in err


# -- bad input and no vehicle ---------------------------------------------------------------------

def test_bad_input_exits_2_and_no_vehicle_times_out(tmp_path, capsys):
    assert gcs(["goto", "nan", "0", "0"]) == 2
    assert "must be finite" in capsys.readouterr().err
    assert gcs(["goto", "-inf", "0", "0"]) == 2                     # a negative number, not an option
    assert gcs(["goto", "1", "0", "-2", "--roll", "120"]) == 2
    assert gcs(["param", "set", "X", "notanumber"]) == 2
    assert "not a number: 'notanumber'" in capsys.readouterr().err
    assert gcs(["takeoff", "-1"]) == 2
    assert gcs(["fly", "eight", "--speed", "0"]) == 2
    assert gcs(["mode", "acro"]) == 2
    assert gcs(["mission", "upload", str(tmp_path / "none.csv")]) == 2
    assert "cannot read mission" in capsys.readouterr().err
    (tmp_path / "nan.csv").write_text("0,0,nan\n")
    assert gcs(["mission", "upload", str(tmp_path / "nan.csv")]) == 2
    (tmp_path / "back.csv").write_text("0,0,0,-1\n1,1,0,-1\n0.5,1,0,-1\n")
    assert gcs(["fly", str(tmp_path / "back.csv")]) == 2
    assert "strictly increasing" in capsys.readouterr().err
    assert gcs(["fly", "nowhere"]) == 2
    assert "unknown reference 'nowhere'" in capsys.readouterr().err
    for text, says in (("t,x,y,z,r\n0,0,0,0.5,0\n1,1.5,0,0.5,0\n", ":3: x, y and r must be in [-1, 1]"),
                       ("0,0,0,0.5,0\n1,0,0,0.5\n", ":2: expected t,x,y,z,r, got 4 fields"),
                       ("1,0,0,0.5,0\n", ":1: t must start at 0"), ("0,0,0,0.5,0\n0,0,0,0.6,0\n", "increase"),
                       ("0,0,0,1.2,0\n", "z in [0, 1]"), ("# nothing\n", "no rows")):
        (tmp_path / "s.csv").write_text(text)
        assert gcs(["sticks", str(tmp_path / "s.csv")]) == 2            # before any link: no timeout
        err = capsys.readouterr().err
        assert says in err and "no vehicle" not in err, (text, err)
    port = free_port()
    t = time.monotonic()
    assert gcs(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "1", "status"]) == 3
    assert time.monotonic() - t < 6.0            # the 1 s timeout, with room for a loaded machine
    assert "no vehicle heartbeat" in capsys.readouterr().err
    assert gcs(["--url", "bogus", "status"]) == 2
    for cmd in (["status"], ["goto"], ["fly"], ["mission", "upload"], ["param", "set"], ["param", "load"], ["watch"],
                ["sticks"]):
        with pytest.raises(SystemExit) as info:
            gcs([*cmd, "--help"])
        assert info.value.code == 0


# -- pure helpers ---------------------------------------------------------------------------------

def test_rotation_helpers_match_the_flight_stack():
    from autopilot import rotation as R

    rng = np.random.default_rng(7)
    for roll, pitch, yaw in rng.uniform(-1.4, 1.4, (20, 3)):
        r = euler_to_rot(roll, pitch, yaw)
        np.testing.assert_allclose(r, R.euler_to_rot(roll, pitch, yaw), atol=1e-12)
        np.testing.assert_allclose(rot_to_euler(r), R.rot_to_euler(r), atol=1e-12)
        np.testing.assert_allclose(rot_to_quat(r), R.rot_to_quat(r), atol=1e-12)
        np.testing.assert_allclose(quat_to_rot(rot_to_quat(r)), r, atol=1e-12)


def test_csv_plan_interpolates_with_velocity_and_body_rates():
    rows = np.array([[10.0, 0, 0, -2, 0, 0, 0], [12.0, 2, 0, -2, math.pi / 2, 0, 0],
                     [14.0, 2, 2, -2, math.pi / 2, 0.2, 0]])
    plan = CsvPlan(rows)
    assert plan.duration == 4.0
    s = plan(1.0)
    np.testing.assert_allclose(s.position, [1, 0, -2])
    np.testing.assert_allclose(s.velocity, [1, 0, 0])
    np.testing.assert_allclose(s.angular_velocity, [0, 0, math.pi / 4])        # level: yaw rate = body z rate
    np.testing.assert_allclose(s.rotation, euler_to_rot(0, 0, math.pi / 4), atol=1e-12)
    end = plan(9.0)
    np.testing.assert_allclose(end.position, [2, 2, -2])
    np.testing.assert_allclose(end.velocity, 0)
