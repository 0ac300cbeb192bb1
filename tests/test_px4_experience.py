"""A PX4 user's habits, end to end over loopback: MAVSDK's example scripts against a plain
`tiltsitl run` (PX4's ports, GNSS, home before arming), the run folder's telemetry logs, and
several vehicles sharing the GCS port (PX4's `-i N` numbering).

The SITL runs without a scenario, as PX4's, paced on the wall clock (MAVSDK's timeouts are wall
clock) at twice real time (PX4's PX4_SIM_SPEED_FACTOR 2; the examples' own sleeps are then worth
twice the flight); every wait has a wall-clock bound that fails the test, the figures come from
the logs."""

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_helpers import children_of_this_process, descendants_of_this_process, mavsdk_plugins

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.realtime]

mavsdk = pytest.importorskip("mavsdk")
if not mavsdk.__version__[:1].isdigit() or int(mavsdk.__version__.split(".")[0]) < 4:
    pytest.skip(f"needs MAVSDK-Python >= 4 (the native binding), found {mavsdk.__version__}",
                allow_module_level=True)

from pymavlink import mavutil  # noqa: E402

from autopilot.geodesy import geodetic_to_local  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples" / "mavsdk"
HOME = (47.397742, 8.545594, 488.0)


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _need_px4_ports(*ports):
    busy = [p for p in ports if not _port_free(p)]
    if busy:
        pytest.fail(f"PX4's default ports {busy} are in use on 127.0.0.1: a plain `tiltsitl run` needs them")


class Listener(threading.Thread):
    """A ground station on udp 14550 that only listens: every message, in arrival order."""

    def __init__(self, port: int = 14550):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
        # room for seconds of telemetry while this Python thread is starved on a loaded machine
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.msgs: list = []
        self.stop = threading.Event()
        self.drain = True

    def run(self):
        # once told to stop, it reads what its socket still holds (a listener behind on a
        # loaded machine), and ends at the first 0.2 s of silence
        while True:
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if self.stop.is_set() and (m is None or not self.drain):
                break
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def close(self, drain: bool = True):
        """Stop listening; with ``drain``, after reading what the socket holds (the vehicle
        has stopped sending)."""
        self.drain = drain
        self.stop.set()
        self.join(timeout=60)
        self.conn.close()


def _stop(proc, timeout=60):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out or ""


def _tlog(path) -> list:
    conn = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            out.append(m)
    conn.close()
    return out


def _run_folder(logs: Path) -> Path:
    folders = [p for p in logs.glob("????-??-??/*") if p.is_dir()]
    assert len(folders) == 1, folders
    return folders[0]


def _entities(rrd) -> set[str]:
    from rerun.chunk import RrdReader

    return {str(c.entity_path) for c in RrdReader(str(rrd)).stream()}


@pytest.mark.seconds(95)
def test_mavsdk_examples_fly_a_plain_tiltsitl_run_and_its_tlogs_replay(tmp_path):
    _need_px4_ports(4560, 14540, 14550)
    logs = tmp_path / "logs"
    env = dict(os.environ, TILTSITL_LOG_DIR=str(logs), PYTHONUNBUFFERED="1")
    gcs = Listener()
    gcs.start()
    sitl = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--speed", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    results = {}
    try:
        for script in ("takeoff_and_land.py", "mission.py", "offboard_position_ned.py"):
            t0 = time.monotonic()
            p = subprocess.run([sys.executable, str(EXAMPLES / script), "udpin://127.0.0.1:14540"],
                               capture_output=True, text=True, timeout=240)
            results[script] = (p.returncode, round(time.monotonic() - t0, 1))
            assert p.returncode == 0, f"{script} exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
            assert "Landed" in p.stdout or "Disarmed" in p.stdout, p.stdout[-2000:]
    finally:
        out = _stop(sitl)
        gcs.close()
        print("scripts (exit, wall s):", results)
        print("SITL:", out[-1500:])
    assert sitl.returncode == 130 and "Traceback" not in out, out[-3000:]
    assert children_of_this_process() == []

    folder = _run_folder(logs)
    run = json.loads((folder / "run.json").read_text())
    assert (run["sysid"], run["speed"], run["links"]) == (1, 2.0, ["udpout:127.0.0.1:14550",
                                                                  "udpout:127.0.0.1:14540"])
    names = {p.name for p in folder.iterdir()}
    assert {"gcs.tlog", "api.tlog", "flight.ulg", "run.json"} <= names and not any(n.endswith(".npz") for n in names)

    # -- what the API link carried: the three flights, in numbers
    api = _tlog(folder / "api.tlog")
    vehicle = [m for m in api if m.get_srcSystem() == 1]
    stamps = [m._timestamp for m in api]
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))             # simulation time, in order
    armed = [bool(m.base_mode & 128) for m in vehicle if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]
    arm_cycles = sum(1 for a, b in zip(armed, armed[1:]) if b and not a)
    assert arm_cycles == 3 and not armed[-1]
    homes = [m for m in vehicle if m.get_type() == "HOME_POSITION"]
    first_arm = next(m._timestamp for m in vehicle if m.get_type() == "HEARTBEAT" and m.base_mode & 128)
    assert homes and homes[0]._timestamp < first_arm                    # home before arming, as PX4
    glob = [(m._timestamp, *geodetic_to_local(m.lat, m.lon, m.alt, HOME), m.relative_alt * 1e-3)
            for m in vehicle if m.get_type() == "GLOBAL_POSITION_INT"]
    g = np.array(glob)
    assert g[:, 4].max() == pytest.approx(5.0, abs=0.15)                 # the return climbs to RTL_RETURN_ALT
    for lat, lon, alt in ((47.3977870, 8.5455940, 3.0), (47.3977870, 8.5456600, 3.0), (47.3977420, 8.5456600, 2.5)):
        wp = geodetic_to_local(int(round(lat * 1e7)), int(round(lon * 1e7)), 0, HOME)
        d = np.hypot(g[:, 1] - wp[0], g[:, 2] - wp[1]) + np.abs(g[:, 4] - alt)
        assert d.min() < 0.3, (lat, lon, alt, d.min())                   # each waypoint flown through
    texts = [m.text for m in vehicle if m.get_type() == "STATUSTEXT"]
    assert "mission complete: returning" in texts and texts.count("landed: disarmed") == 3
    local = np.array([(m.x, m.y, m.z) for m in vehicle if m.get_type() == "LOCAL_POSITION_NED"])
    assert np.min(np.linalg.norm(local - [2.0, 1.5, -3.0], axis=1)) < 0.1      # the offboard target
    assert any(m.get_type() == "MISSION_CURRENT" and m.mission_state == 5 for m in vehicle)

    # -- the GCS link's log: every message the ground station saw, in the order it saw them (the
    # log is what the vehicle sent: a starved listener may miss some, never see one it lacks)
    logged = [m for m in _tlog(folder / "gcs.tlog") if m.get_srcSystem() == 1]
    seen = [(m.get_type(), m.get_seq()) for m in gcs.msgs if m.get_srcSystem() == 1]
    keyed = [(m.get_type(), m.get_seq()) for m in logged]
    rest = iter(keyed)
    assert all(m in rest for m in seen), "the listener saw a message the log lacks, or out of order"
    assert len(seen) > 10_000 and len(seen) >= 0.99 * len(keyed), (len(seen), len(keyed))

    # -- tiltgcs replay turns it into a recording with the live recorder's entities
    from gcs.telemetry import record_messages

    live = tmp_path / "live.rrd"
    record_messages(gcs.msgs, "tiltarm", live)
    replay = tmp_path / "replay.rrd"
    p = subprocess.run([sys.executable, "-m", "gcs", "replay", str(folder / "gcs.tlog"), "--rrd", str(replay)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    ents = _entities(replay)
    assert ents == _entities(live)
    assert {"/world/vehicle", "/telemetry/position/n", "/telemetry/rotor_speed_rad_s/m1", "/events"} <= ents


async def _two_vehicles(fig: dict) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    targets = {14540: (1.0, 0.0, -2.0), 14541: (0.0, 1.0, -3.0)}

    async def fly(port: int, sdk) -> None:
        drone = await sdk.first_autopilot(timeout_s=60.0)
        assert drone is not None, f"no autopilot on {port}"
        plugins = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)
        with mavsdk_plugins(drone, *plugins) as (tel, action, offboard):
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok:
                    break
            await action.arm()
            await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
            await offboard.start()
            await offboard.set_position_ned(PositionNedYaw(*targets[port], 0.0))
            t0 = time.monotonic()
            while True:
                pv = await tel.position_velocity_ned()
                p = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
                if math.dist(p, targets[port]) < 0.1:
                    break
                assert time.monotonic() - t0 < 40, (port, p)
                await asyncio.sleep(0.1)
            fig[port] = {"reached_s": round(time.monotonic() - t0, 1)}

    sdks = []
    for port in targets:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await sdk.__aenter__()
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        sdks.append(sdk)
    try:
        await asyncio.gather(*(fly(port, sdk) for port, sdk in zip(targets, sdks)))
    finally:
        for sdk in sdks:
            await sdk.__aexit__(None, None, None)


@pytest.mark.seconds(27)
def test_two_instances_share_the_gcs_port_and_hold_different_points(tmp_path):
    _need_px4_ports(4560, 4561, 14540, 14541, 14550)
    env = dict(os.environ, TILTSITL_LOG_DIR=str(tmp_path / "logs"), PYTHONUNBUFFERED="1")
    gcs = Listener()
    gcs.start()
    sitl = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--count", "2", "--spacing", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    fig: dict = {}
    try:
        asyncio.run(asyncio.wait_for(_two_vehicles(fig), 180.0))
        # both hold their points at once: the GCS sees both systems at their targets now
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            time.sleep(0.1)
        last = {}
        for m in reversed(gcs.msgs):
            if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() not in last:
                last[m.get_srcSystem()] = (m.x, m.y, m.z)
            if m.get_type() == "GLOBAL_POSITION_INT" and ("g", m.get_srcSystem()) not in last:
                last[("g", m.get_srcSystem())] = geodetic_to_local(m.lat, m.lon, m.alt, HOME)
            if len(last) == 4:
                break
        # `tiltgcs --sysid 2` talks to the second vehicle on the shared port (the listener above
        # has closed its socket on 14550 first: one process per port)
        gcs.close(drain=False)
        p = subprocess.run([sys.executable, "-m", "gcs", "--url", "udpin:127.0.0.1:14550", "--sysid", "2",
                            "status", "--json"], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stdout + p.stderr
        status = json.loads(p.stdout)
        assert math.dist(status["position_m"], (0.0, 1.0, -3.0)) < 0.1 and status["armed"], status
    finally:
        os.killpg(sitl.pid, signal.SIGINT)                      # Ctrl-C in the terminal: the whole group
        out = _stop(sitl, timeout=60) if sitl.poll() is None else sitl.communicate()[0]
        if not gcs.stop.is_set():
            gcs.close(drain=False)
        print("two vehicles:", fig, "\nSITL:", out[-2000:])
    systems = {m.get_srcSystem() for m in gcs.msgs if m.get_type() == "HEARTBEAT" and m.autopilot == 12}
    assert systems == {1, 2}
    assert math.dist(last[1], (1.0, 0.0, -2.0)) < 0.1 and math.dist(last[2], (0.0, 1.0, -3.0)) < 0.1, last
    # their homes are --spacing 3 m apart to the east: the global positions say so
    # (each origin placed by its own receiver's first fix: ~0.4 m horizontal error each)
    g1, g2 = np.array(last[("g", 1)]), np.array(last[("g", 2)])
    np.testing.assert_allclose((g2 - g1)[:2], [-1.0, 4.0], atol=1.5)
    assert sitl.returncode == 130 and "Traceback" not in out, out[-3000:]
    assert descendants_of_this_process() == []
    folders = sorted(p.name for p in (tmp_path / "logs").glob("????-??-??/*"))
    assert len(folders) == 2 and folders[0].endswith("-i0") and folders[1].endswith("-i1"), folders
    # `tiltsitl logs` lists them: both instances, their system ids, their tlogs
    p = subprocess.run([sys.executable, "-m", "sim.cli", "logs", "--log-dir", str(tmp_path / "logs"), "--json"],
                       capture_output=True, text=True, timeout=60)
    runs = json.loads(p.stdout)["runs"]
    assert [(r["instance"], r["sysid"], r["exit_code"]) for r in runs] == [(0, 1, 130), (1, 2, 130)]
    assert all(r["files"]["gcs.tlog"] > 10_000 and r["files"]["api.tlog"] > 10_000 for r in runs), runs
