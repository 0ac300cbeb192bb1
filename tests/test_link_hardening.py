"""Bad links, hostile input and signing, end to end over loopback: real clients
(MAVSDK, tiltgcs, pymavlink) fly the SITL through the seeded impairment proxy
(``sim.linkproxy``), the lockstep HIL link under ``--hil-fault``, the data-link-loss failsafe
through a GCS blackout, and MAVLink 2 signing with and without a proxy in between.

The SITL runs in real time (sped up where the client's wall-clock timers allow it); every wait
has a wall-clock bound that fails the test, the figures come from the messages and the logs."""

import asyncio
import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_helpers import children_of_this_process, free_port, mavsdk_plugins
from sitl_helpers import start_sitl as _sitl, stop_sitl as _stop

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
HOME = (47.397742, 8.545594, 488.0)


def _ports(n: int) -> list[int]:
    """``n`` free ports of this worker's block, below the ephemeral range (so a socket bound to
    port 0 later, e.g. a proxy's, cannot take one of them): ``sitl_helpers.free_port``."""
    return [free_port() for _ in range(n)]


class Proxy:
    """A seeded impairment proxy pumped by a thread (the one ``tiltsitl run --api-fault`` uses)."""

    def __init__(self, listen: int, target: int, spec, seed: int):
        from sim.linkproxy import LinkProxy, ProxyThread

        self.thread = ProxyThread(LinkProxy(listen, ("127.0.0.1", target), spec, spec, seed), f"seed {seed}")

    def close(self) -> dict:
        return self.thread.stop()


# -- MAVSDK through lossy30 -----------------------------------------------------------------------

def _mission_items(mission_mod):
    """Three waypoints 2 m apart, 1.5 m up, 2 m/s: a short global-frame mission."""
    lat0, lon0, _ = HOME
    dlat, dlon = 2.0 / 111_195.0, 2.0 / (111_195.0 * math.cos(math.radians(lat0)))
    pts = [(lat0 + dlat, lon0), (lat0 + dlat, lon0 + dlon), (lat0, lon0 + dlon)]
    nan = float("nan")
    MI = mission_mod.MissionItem
    return [MI(latitude_deg=la, longitude_deg=lo, relative_altitude_m=1.5, speed_m_s=2.0, is_fly_through=False,
               gimbal_pitch_deg=nan, gimbal_yaw_deg=nan, camera_action=MI.CameraAction.NONE, loiter_time_s=nan,
               camera_photo_interval_s=nan, acceptance_radius_m=nan, yaw_deg=nan, camera_photo_distance_m=nan,
               vehicle_action=MI.VehicleAction.NONE) for la, lo in pts]


#: MAVSDK's results that a script for a lossy link tries again: its own re-sends exhausted, or a
#: transfer the vehicle cancelled or that a reordered message upset
RETRYABLE = ("TIMEOUT", "TRANSFER_CANCELLED", "PROTOCOL_ERROR")


async def _retry(what: str, call, fig: dict, attempts: int = 6, also: tuple[str, ...] = ()):
    """``await call()``, again when MAVSDK gives up with TIMEOUT (its own re-sends are fixed: 3
    for a command, 5 for a mission item; a round trip through lossy30 fails one time in two, so
    a script for a lossy link retries, as one for a real radio does), or with one of ``also``.
    Other errors fail."""
    for k in range(attempts):
        try:
            return await call()
        except Exception as exc:                   # ActionError / MissionError / ParamError
            result = getattr(exc, "_result", None) or getattr(exc, "result", None)
            if not any(w in f"{result} {exc}" for w in RETRYABLE + also) or k == attempts - 1:
                raise
            fig["retries"] = fig.get("retries", 0) + 1
            fig.setdefault("retried", []).append(what)


async def _mavsdk_try(port: int, wall_limit: float, phase: dict) -> dict:
    """Arm, take off, upload the mission, start it, see it finished, land, disarm."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins import mission as mission_mod
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionPlan
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    t0 = time.monotonic()
    fig = phase
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        fig["phase"] = "connect"
        drone = await sdk.first_autopilot(timeout_s=30.0)
        assert drone is not None
        plugins = TelemetryAsync(drone), ActionAsync(drone), MissionAsync(drone)
        with mavsdk_plugins(drone, *plugins) as (tel, action, mission):
            fig["phase"] = "health"
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok:
                    break
            # MAVSDK reports its own PARAM_SET timeout (six sends lost, 2 % through lossy30) as
            # PARAMETER_ERROR ("Retrying failed set param timeout"); 1.5 m is within MIS_TAKEOFF_ALT's
            # range, so the vehicle never refuses it: a script tries again
            await _retry("takeoff altitude", lambda: action.set_takeoff_altitude(1.5), fig, also=("PARAMETER_ERROR",))
            for attempt in range(3):
                # sped up, the vehicle's auto-disarm (10 s of its time without a take-off) comes
                # sooner in wall time than MAVSDK's re-sends of a lost arm or take-off: arm again
                await _retry("arm", action.arm, fig)
                try:
                    await _retry("takeoff", action.takeoff, fig)
                    break
                except Exception as exc:
                    if "COMMAND_DENIED" not in str(exc) or attempt == 2:
                        raise
                    fig.setdefault("retried", []).append("arm+takeoff after auto-disarm")
            async for pos in tel.subscribe_position():
                if pos.relative_altitude_m > 1.3:
                    break
            fig["airborne_s"] = round(time.monotonic() - t0, 1)
            fig["phase"] = "mission"
            plan = MissionPlan(_mission_items(mission_mod))
            await _retry("upload", lambda: mission.upload_mission(plan), fig)
            await _retry("start", mission.start_mission, fig)
            # MAVSDK reports current == total exactly when it holds the mission finished (the last
            # item's MISSION_ITEM_REACHED, mission_impl.cpp); asking is_mission_finished() afterwards
            # can say no through lossy30: a reordered, older MISSION_ITEM_REACHED that arrives later
            # moves its "last reached" back (1 try in 50 of the final tree's soak runs). The progress
            # event is the finish MAVSDK saw: the vehicle reported the last item reached
            async for progress in mission.subscribe_mission_progress():
                if progress.total and progress.current == progress.total:
                    break
                assert time.monotonic() - t0 < wall_limit
            fig["finished_s"] = round(time.monotonic() - t0, 1)
            fig["phase"] = "land"
            await _retry("land", action.land, fig)
            async for armed in tel.subscribe_armed():
                if not armed:
                    break
            fig["disarmed_s"] = round(time.monotonic() - t0, 1)
            fig["phase"] = "done"
    return fig


def _mavsdk_through_lossy30(tmp_path, seeds) -> dict:
    pytest.importorskip("mavsdk")
    from autopilot.mavlink.linkfault import PRESETS

    spec = PRESETS["lossy30"]
    assert (spec.drop, spec.jitter_s) == (0.30, 0.10)
    hil, listen, *clients = _ports(2 + len(seeds))
    sitl = _sitl("--hil-port", str(hil), "--no-gcs", "--api", f"udpout:127.0.0.1:{listen}", "--speed", "4",
                 "--log-dir", str(tmp_path / "logs"))
    figures, counts = {}, {}
    try:
        for seed, port in zip(seeds, clients):
            proxy = Proxy(listen, port, spec, seed)
            figures[seed] = {}
            try:
                asyncio.run(asyncio.wait_for(_mavsdk_try(port, 60.0, figures[seed]), 90.0))
                print(seed, figures[seed], flush=True)
            finally:
                counts[seed] = proxy.close()
    finally:
        out = _stop(sitl)
        print("tries (wall s):", figures)
        print("SITL:", out[-2000:])
    assert [f["phase"] for f in figures.values()] == ["done"] * len(seeds)
    for way in ("up", "down"):               # the link really was that bad, both ways (4 sigma)
        n = sum(c[way]["in"] for c in counts.values())
        lost = sum(c[way]["dropped"] for c in counts.values()) / n
        assert abs(lost - 0.30) < 4 * math.sqrt(0.21 / n), (way, n, lost)
    assert "Traceback" not in out
    assert children_of_this_process() == []
    return figures


@pytest.mark.realtime
@pytest.mark.soak
def test_mavsdk_flies_a_global_mission_through_lossy30_ten_seeds_of_ten(tmp_path):
    """Ten proxy seeds, about two minutes: ``pytest -m soak`` (CI's 15 minutes do not hold it;
    tiltgcs flies the same mission through lossy30 in the default run)."""
    _mavsdk_through_lossy30(tmp_path, list(range(10, 20)))


# -- tiltgcs through `tiltsitl run --gcs-fault lossy30` ----------------------------------------------

def _run_folder(logs: Path) -> Path:
    (folder,) = [p for p in logs.glob("????-??-??/*") if p.is_dir()]
    return folder


def _again(step, fig: dict, attempts: int = 3):
    """``step()`` once more after a :class:`gcs.link.VehicleTimeout`, as a script on a lossy link
    does: through 30 % loss each way a command and its ACK get through with p = 0.49, so all
    seven sends of one command fail with p = 0.51**7 = 0.9 %, a few per cent over a flight's
    commands. Each step is idempotent (arm when armed, a mode when in it: ACCEPTED). The retries
    are counted in ``fig``."""
    from gcs.link import VehicleTimeout

    for k in range(attempts):
        try:
            return step()
        except VehicleTimeout as exc:
            fig.setdefault("retried", []).append(str(exc))
            if k == attempts - 1:
                raise


@pytest.mark.seconds(16)
@pytest.mark.realtime
def test_tiltgcs_flies_the_mission_through_the_launchers_lossy30_proxy(tmp_path):
    from gcs.client import Vehicle, Waypoint

    hil, gcs_port = _ports(2)
    logs = tmp_path / "logs"
    sitl = _sitl("--hil-port", str(hil), "--no-api", "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--gcs-fault", "lossy30",
                 "--fault-seed", "7", "--speed", "4", "--log-dir", str(logs))
    fig = {}
    try:
        with Vehicle.connect(f"udpin:127.0.0.1:{gcs_port}", timeout=20.0) as v:
            _again(lambda: v.param_set("COM_DISARM_PRFLT", 60.0), fig)   # a starved worker's slow take-off
            v.wait_ready()
            z0 = float(v.position[2])                                  # on the ground, before the take-off

            def take_off():
                # an earlier send flies it, all of its ACKs lost: wait for its hold at 1.5 m (a second
                # NAV_TAKEOFF is a repeat, accepted, and would measure 1.5 m from where it is now)
                if v.mode == "takeoff" or (v.mode == "hold" and v.position[2] < z0 - 0.3):
                    v.wait_until(lambda: v.mode == "hold" and abs(v.position[2] - (z0 - 1.5)) <= 0.1, "take-off",
                                 30.0)
                else:
                    v.takeoff(1.5, max_time=30.0)
            _again(v.arm, fig)
            _again(take_off, fig)
            _again(lambda: v.mission_upload([Waypoint(2.0, 0.0, -1.5), Waypoint(2.0, 2.0, -1.5),
                                             Waypoint(0.0, 2.0, -1.5)]), fig)
            _again(lambda: v.mission_start(wait=True, max_time=60.0), fig)
            fig["end"] = [round(float(x), 2) for x in v.position]
            _again(lambda: v.land(max_time=60.0), fig)
            fig["armed"] = v.armed
    finally:
        out = _stop(sitl)
        print(fig, out[-1500:])
    assert fig["armed"] is False
    assert math.dist(fig["end"], (0.0, 2.0, -1.5)) < 0.3, fig
    run = json.loads((_run_folder(logs) / "run.json").read_text())
    faults = run["link_faults"]["gcs"]
    for way in ("up", "down"):                                # 30 % lost each way (4 sigma)
        c = faults[way]
        assert c["in"] > 30 and abs(c["dropped"] / c["in"] - 0.30) < 4 * math.sqrt(0.21 / c["in"]), (way, c)
    assert "Traceback" not in out and children_of_this_process() == []


# -- the data-link-loss failsafe through a 12 s blackout ---------------------------------------------

def _tlog_texts_and_modes(path: Path, src: int = 1):
    """(time s, STATUSTEXT) sent by the vehicle and (time s, custom_mode) of its HEARTBEATs, the
    times of the GCS heartbeats it received, and its LOCAL_POSITION_NED by send time (us), from a
    run's tlog."""
    from autopilot.mavlink.dialect import mavlink as M

    raw = path.read_bytes()
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    texts, modes, gcs_hb, local = [], [], [], {}
    i = 0
    while i + 8 < len(raw):
        t = int.from_bytes(raw[i:i + 8], "big") * 1e-6
        n = raw[i + 9] + 12 if raw[i + 8] == 0xFD else raw[i + 9] + 8
        for m in rx.parse_buffer(raw[i + 8:i + 8 + n]) or []:
            kind = m.get_type()
            if kind == "STATUSTEXT" and m.get_srcSystem() == src:
                texts.append((t, m.text))
            elif kind == "HEARTBEAT" and m.get_srcSystem() == src:
                modes.append((t, m.custom_mode))
            elif kind == "HEARTBEAT" and m.get_srcSystem() == 255:
                gcs_hb.append(t)
            elif kind == "LOCAL_POSITION_NED" and m.get_srcSystem() == src:
                local[int.from_bytes(raw[i:i + 8], "big")] = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
        i += 8 + n
    return texts, modes, gcs_hb, local


def _check_the_ulog_against_the_tlog(folder: Path, texts, local: dict) -> None:
    """The run's flight.ulg: its estimate equals the tlog's LOCAL_POSITION_NED sent on the same
    sample (both float32), its logged texts are the STATUSTEXTs at the same times, its parameter
    changes and navigation states are the flight's."""
    from pyulog import ULog

    u = ULog(str(folder / "flight.ulg"))
    assert not u.file_corruption
    lp = u.get_dataset("vehicle_local_position").data
    at = {int(t): k for k, t in enumerate(lp["timestamp"])}
    common = sorted(set(at) & set(local))
    assert len(common) > 100, (len(common), len(local))
    for t in common:
        k = at[t]
        got = tuple(float(lp[f][k]) for f in ("x", "y", "z", "vx", "vy", "vz"))
        assert got == tuple(float(v) for v in local[t]), (t, got, local[t])
    logged = [(m.timestamp * 1e-6, m.message) for m in u.logged_messages]
    for t, text in texts:
        if len(text) < 50:                                   # a long one is chunked on the wire
            assert any(abs(t - tl) < 1e-3 and tl_text == text for tl, tl_text in logged), (t, text)
    assert ("NAV_DLL_ACT", 2) in [(n, v) for _, n, v in u.changed_parameters]
    nav = list(u.get_dataset("vehicle_status").data["nav_state"])
    k_takeoff = nav.index(17)
    k_hold = nav.index(4, k_takeoff)
    assert 5 in nav[k_hold:]                                  # disarmed (loiter), take-off, hold, return
    rates = np.diff(u.get_dataset("vehicle_attitude").data["timestamp"]) * 1e-6
    assert np.median(rates) == pytest.approx(0.02, abs=1e-6)                          # 50 Hz of simulated time


class _Sniffer:
    """What the vehicle sends through ``impairment``, delivered or not (the proxy thread parses
    each datagram before the impairment sees it): its time (s, the newest ``time_boot_ms``) and
    its STATUSTEXTs."""

    def __init__(self, impairment):
        from autopilot.mavlink.dialect import parser

        self.rx, self.time, self.texts, self._push = parser(), 0.0, [], impairment.push
        impairment.push = self._sniffing_push

    def _sniffing_push(self, t, data, *args, **kw):
        for m in self.rx.parse_buffer(data) or []:
            ms = getattr(m, "time_boot_ms", None)
            if ms is not None:
                self.time = max(self.time, ms * 1e-3)
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
        return self._push(t, data, *args, **kw)


@pytest.mark.seconds(15)
@pytest.mark.realtime
def test_a_12_s_gcs_blackout_holds_then_returns_and_the_gcs_takes_over_again(tmp_path):
    import dataclasses

    from autopilot.mavlink import px4
    from autopilot.mavlink.linkfault import FaultSpec
    from gcs.client import Vehicle

    hil, listen, gcs_port = _ports(3)
    logs = tmp_path / "logs"
    speed = 4.0
    sitl = _sitl("--hil-port", str(hil), "--no-api", "--gcs", f"udpout:127.0.0.1:{listen}", "--speed", str(speed),
                 "--log-dir", str(logs))
    proxy = Proxy(listen, gcs_port, FaultSpec(), 0)
    vehicle = _Sniffer(proxy.thread.proxy.up)                           # up: from the vehicle
    fig = {}
    try:
        with Vehicle.connect(f"udpin:127.0.0.1:{gcs_port}", timeout=20.0) as v:
            assert v.param_set("NAV_DLL_ACT", 2) == 2            # hold, then return
            assert v.param_set("TS_DLL_LAND_T", 1.0) == 1.0      # the hold lasts 1 s
            assert v.param_set("COM_DISARM_PRFLT", 60.0) == 60.0  # a starved worker's slow take-off: no disarm,
            assert v.param_set("COM_OF_LOSS_T", 5.0) == 5.0       # and its gotos' streams late by 0.25 s wall: no hold
            v.wait_ready()
            v.arm()
            v.takeoff(2.0, max_time=30.0)
            v.goto(2.0, 0.0, -2.0, max_time=30.0)
            p = proxy.thread.proxy
            t0, s0 = p.now(), vehicle.time
            for imp in (p.up, p.down):                           # both ways, until the vehicle's 12 s are over
                imp.spec = dataclasses.replace(imp.spec, blackouts=((t0, t0 + 1e6),))
            t_end = time.monotonic() + 120.0
            # 12 s of the vehicle's clock (not the wall's), and its return said (in the dark): a
            # late last heartbeat moves the failsafe's times later by the link's latency
            while vehicle.time < s0 + 12.0 or "ground station link lost: returning" not in vehicle.texts:
                assert time.monotonic() < t_end, ("no return said within 120 s of wall time", vehicle.time - s0,
                                                  vehicle.texts[-3:])
                v.pump(0.02)
            t1 = p.now()
            for imp in (p.up, p.down):
                imp.spec = dataclasses.replace(imp.spec, blackouts=((t0, t1),))
            v.wait_heartbeat(5.0)
            fig["mode_after"] = v.mode
            v.goto(0.0, 1.0, -2.0, max_time=30.0)                # the GCS flies it again
            fig["recovered"] = [round(float(x), 2) for x in v.position]
            v.land(max_time=60.0)
    finally:
        counts = proxy.close()
        out = _stop(sitl)
        print(fig, counts, out[-1500:])
    assert counts["up"]["blackout_dropped"] > 50 and counts["down"]["blackout_dropped"] >= 2   # GCS: 1 Hz wall
    assert math.dist(fig["recovered"], (0.0, 1.0, -2.0)) < 0.15
    texts, modes, gcs_hb, local = _tlog_texts_and_modes(_run_folder(logs) / "gcs.tlog")
    (t_hold,) = [t for t, s in texts if s == "ground station link lost: holding"]
    (t_rtl,) = [t for t, s in texts if s == "ground station link lost: returning"]
    last_hb = max(t for t in gcs_hb if t < t_hold)
    assert 10.0 <= t_hold - last_hb <= 10.5                     # COM_DL_LOSS_T
    assert 1.0 <= t_rtl - t_hold <= 1.2                         # TS_DLL_LAND_T
    first_back = min(t for t in gcs_hb if t > t_hold)
    assert 10.5 <= first_back - last_hb <= 14.5                 # the blackout: 12 s of simulated time (or
    #                                                             until the return, a late heartbeat's latency)
    rtl = px4.custom_mode(*px4.PX4_MODES["AUTO.RTL"])
    assert any(m == rtl for t, m in modes if t_rtl <= t < first_back)
    assert any(s == "ground station link regained" for t, s in texts if t >= first_back)
    assert fig["mode_after"] == "rtl"                            # still returning when the link came back
    _check_the_ulog_against_the_tlog(_run_folder(logs), texts, local)
    assert "Traceback" not in out and children_of_this_process() == []


# -- the lockstep HIL link under --hil-fault ---------------------------------------------------------

@pytest.mark.waits
@pytest.mark.seconds(49)
def test_lockstep_eight_through_hil_loss_duplicates_and_reordering_is_bounded_and_repeatable(tmp_path):
    fault = "drop=0.05,dup=0.02,reorder=0.02"
    runs = []
    for k in range(2):
        sim, ap = tmp_path / f"s{k}.npz", tmp_path / f"a{k}.npz"
        hil, = _ports(1)
        p = subprocess.run([sys.executable, "-m", "sim.cli", "run", "--scenario", "eight", "--duration", "5",
                            "--hil-port", str(hil), "--hil-fault", fault, "--seed", "3", "--no-logs",
                            "--log", str(sim), "--autopilot-log", str(ap), "--metrics", "--json"],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
        runs.append((json.loads(p.stdout), np.load(sim), np.load(ap)))
    (m, s0, a0), (_, s1, a1) = runs
    hil_counts = json.loads(str(s0["hil_fault"]))
    print(m, hil_counts, int(s0["resends"]), int(s0["stale"]))
    n = hil_counts["in"]
    assert abs(hil_counts["dropped"] / n - 0.05) < 4 * math.sqrt(0.05 * 0.95 / n)
    assert hil_counts["duplicated"] > 0 and hil_counts["reordered"] > 0
    assert int(s0["resends"]) >= hil_counts["dropped"]          # every lost sample was sent again
    assert int(s0["stale"]) > 0                                 # late and duplicated answers, dropped
    assert m["pos_err_max_m"] <= 0.08 * 1.5 and m["att_err_max_deg"] <= 6.0 * 1.5, m   # the SITL bounds
    assert np.array_equal(s0["x"], s1["x"])                     # the same seed: the same flight
    for key in ("position", "quaternion", "throttle_pct"):
        assert np.array_equal(a0[key], a1[key], equal_nan=True), key
    # (the counters may differ by a re-send that a slow wall clock caused: those draw on keys of
    # their own, so they change no delivery of the first sends, and no flight)


# -- MAVLink 2 signing, direct and through a proxy ----------------------------------------------------

class SignedClient:
    """A pymavlink ground station on a raw socket (system 255): signed with ``key`` or not."""

    def __init__(self, port: int, key: bytes | None):
        from autopilot.mavlink.dialect import packer, parser
        from autopilot.mavlink.signing import sign_with, timestamp_of

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)   # a starved worker drops no ACK
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.mav = packer(255, 190)
        if key is not None:
            sign_with(self.mav, key, timestamp_of(time.time()))
        self.rx = parser()
        self.peer = None
        self.texts: list[str] = []
        self.sent: list[bytes] = []

    def wait_peer(self, timeout: float = 20.0) -> None:
        t_end = time.monotonic() + timeout
        while self.peer is None and time.monotonic() < t_end:
            self.recv(0.2)
        assert self.peer is not None

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Until SYS_STATUS says the pre-arm checks pass (the estimator is ready), as a ground
        station waits before it arms: the vehicle's time to get there, whatever the wall clock."""
        from autopilot.mavlink.dialect import mavlink as M

        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if any(m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
                   for m in self.recv(0.2)):
                return
        raise AssertionError(f"the vehicle's pre-arm checks did not pass within {timeout:g} s")

    def recv(self, duration: float) -> list:
        out = []
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            self.peer = addr
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() == "STATUSTEXT":
                    self.texts.append(m.text)
                out.append(m)
        return out

    def wait_for(self, match, timeout: float = 20.0):
        """The first message ``match`` accepts, whatever the wall clock takes to bring it (a loaded
        machine slows the vehicle's time): an AssertionError after ``timeout`` seconds."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for m in self.recv(0.2):
                if match(m):
                    return m
        raise AssertionError(f"no matching message within {timeout:g} s")

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)

    def command(self, msg, wait: float = 6.0):
        """Send a COMMAND_LONG (up to 4 times, each packed anew: a new signature, as a ground
        station re-sends) or the same packed bytes (``bytes``: a replay); the COMMAND_ACK or None."""
        for _ in range(4):
            data = msg if isinstance(msg, bytes) else msg.pack(self.mav)
            self.sent.append(data)
            self.send(data)
            acks = [m for m in self.recv(wait / 4) if m.get_type() == "COMMAND_ACK"]
            if acks:
                return acks[0]
        return None

    def close(self):
        self.sock.close()


@pytest.mark.seconds(29)
@pytest.mark.realtime
def test_signing_accepts_signed_commands_and_refuses_unsigned_other_key_and_replays(tmp_path):
    from autopilot.mavlink.dialect import mavlink as M
    from params.signing import write_key

    key, other = bytes(range(32)), bytes(range(100, 132))
    key_file = tmp_path / "vehicle.key"
    write_key(str(key_file), key)
    hil, gcs_port, api_port = _ports(3)
    logs = tmp_path / "logs"
    sitl = _sitl("--hil-port", str(hil), "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--api",
                 f"udpout:127.0.0.1:{api_port}", "--api-fault", "delay=2ms,jitter=2ms", "--signing-key",
                 str(key_file), "--speed", "4", "--log-dir", str(logs))
    results = {}
    try:
        for name, port in (("direct", gcs_port), ("proxy", api_port)):
            good, plain, wrong = SignedClient(port, key), None, None
            try:
                good.wait_peer()
                good.wait_ready()
                arm = good.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                disarm = good.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
                r = {"signed arm": good.command(arm)}
                signed_arm = good.sent[0]
                r["signed disarm"] = good.command(disarm)
                r["replayed arm"] = good.command(signed_arm, wait=1.0)          # bytes it accepted, again
                good.sock.close()
                plain = SignedClient(port, None)
                plain.peer = good.peer
                r["unsigned arm"] = plain.command(arm, wait=2.0)
                plain.sock.close()
                wrong = SignedClient(port, other)
                wrong.peer = good.peer
                r["other-key arm"] = wrong.command(arm, wait=2.0)
                wrong.sock.close()
                check = SignedClient(port, key)
                check.wait_peer()
                said = good.texts + plain.texts + wrong.texts + check.texts       # to every client
                if not any(t.startswith("signing refused") for t in said):
                    check.wait_for(lambda m: m.get_type() == "STATUSTEXT" and m.text.startswith("signing refused"))
                    said += check.texts
                r["texts"] = [t for t in said if t.startswith("signing refused")]
                heartbeat = check.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1)
                r["armed"] = bool(heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                check.close()
                results[name] = r
            finally:
                for c in (good, plain, wrong):
                    if c is not None:
                        c.sock.close()
        gcs = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{gcs_port}", "--timeout", "10"]
        signed = subprocess.run(gcs + ["--signing-key", str(key_file), "param", "get", "COM_DL_LOSS_T"],
                                capture_output=True, text=True, timeout=60)
        results["tiltgcs"] = (signed.returncode, signed.stdout.strip())
    finally:
        out = _stop(sitl)
        print(results, out[-1500:])
    assert results.pop("tiltgcs") == (0, "COM_DL_LOSS_T 10")       # tiltgcs --signing-key: answered
    for name, r in results.items():
        assert r["signed arm"] is not None and r["signed arm"].result == M.MAV_RESULT_ACCEPTED, name
        assert r["signed disarm"] is not None and r["signed disarm"].result == M.MAV_RESULT_ACCEPTED, name
        for refused in ("replayed arm", "unsigned arm", "other-key arm"):
            assert r[refused] is None, (name, refused)            # not even read: no ACK
        assert r["armed"] is False, name
        assert r["texts"], name
    # the counts the vehicle said: at least 1 replay, 1 unsigned, 1 other key per link (re-sends add)
    last = results["proxy"]["texts"][-1]
    nums = [int(w) for w in last.replace(",", " ").split() if w.isdigit()]
    assert len(nums) == 3 and all(n >= 1 for n in nums), last
    folder = _run_folder(logs)
    for tlog in ("gcs.tlog", "api.tlog"):
        raw = (folder / tlog).read_bytes()
        assert key not in raw and key.hex().encode() not in raw
    assert "Traceback" not in out and children_of_this_process() == []
