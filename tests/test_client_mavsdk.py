"""MAVSDK-Python 4.x flies the SITL: parameters, arm, take-off, offboard, a mission, landing.

MAVSDK 4.x is the native binding (``mavsdk.asyncio`` over libcmavsdk through ctypes; no
mavsdk_server, no gRPC). The SITL runs in real time x2 (MAVSDK's timeouts are wall clock) and
sends its MAVLink to the API port, PX4 style; MAVSDK listens there and answers the sender.
Every wait is on MAVSDK's telemetry with a wall-clock bound that fails the test.

Two things MAVSDK and this vehicle do differently, checked here as they are (not hidden):

- MAVSDK's offboard plugin streams one setpoint type only, the last one set (20 Hz); the
  vehicle's OFFBOARD needs a position target stream (COM_OF_LOSS_T, 1 s of simulated time) and
  takes SET_ATTITUDE_TARGET as the attitude only, flown independently of the position (thrust
  ignored). Position and roll together therefore take both setters, called in turn.
- GNSS (the default ``--position both``): the home comes from the receiver's first good fix,
  before arming, so it sits within the receiver's error (~0.4 m) of the physics' home; the
  local frame (motion capture) is the physics' exactly.
"""

import asyncio
import math
import signal
import subprocess
import sys
import time

import pytest

from sitl_helpers import children_of_this_process, free_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.realtime]

mavsdk = pytest.importorskip("mavsdk")
if not mavsdk.__version__[:1].isdigit() or int(mavsdk.__version__.split(".")[0]) < 4:
    pytest.skip(f"needs MAVSDK-Python >= 4 (the native binding), found {mavsdk.__version__}",
                allow_module_level=True)

from mavsdk import Autopilot, LogLevel, log_subscribe, log_unsubscribe  # noqa: E402
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

SPEED = 2                                  # real time x2
ORIGIN = (47.397742, 8.545594, 488.0)      # the SITL's geodetic origin (lat, lon deg, AMSL m)
MAV_FRAME_LOCAL_NED = 1
MAV_CMD_NAV_WAYPOINT = 16
TAKEOFF_ALT = 2.5
OFFBOARD_TARGET = (1.0, 0.5, -2.5)
ROLL_DEG = 10.0
WAYPOINTS = [(2.0, 0.5, -2.5), (2.0, -0.5, -3.0), (0.5, 0.0, -2.5)]


class Flight:
    """MAVSDK's plugins on one system, the MAVSDK log (the vehicle's STATUSTEXTs come through it
    as "MAVLink: <severity>: <text>") and the wall-clock waits."""

    def __init__(self, system, log):
        self.system = system
        self.tel = TelemetryAsync(system)
        self.param = ParamAsync(system)
        self.action = ActionAsync(system)
        self.offboard = OffboardAsync(system)
        self.mission = MissionRawAsync(system)
        self.log = log

    def said(self, n: int = 12) -> str:
        return "\n  ".join(self.log[-n:]) or "(nothing)"

    async def call(self, what: str, coro, timeout: float = 15.0):
        """A MAVSDK request; its failure (or a hang) fails the test with what the vehicle said."""
        try:
            return await asyncio.wait_for(coro, timeout)
        except asyncio.TimeoutError:
            pytest.fail(f"{what}: no answer in {timeout} s; MAVSDK log:\n  {self.said()}")
        except mavsdk.MavsdkError as e:
            pytest.fail(f"{what} failed: {e!r}; MAVSDK log:\n  {self.said()}")

    async def until(self, what: str, timeout: float, probe, ok, period: float = 0.05):
        """Poll ``probe()`` (a coroutine function) until ``ok(value)``; the value, or a failure
        naming the last value after ``timeout`` wall seconds."""
        t0 = time.monotonic()
        while True:
            v = await asyncio.wait_for(probe(), 10.0)
            if ok(v):
                return v
            if time.monotonic() - t0 > timeout:
                pytest.fail(f"timed out after {timeout} s waiting for {what}; last: {v}; MAVSDK log:\n  "
                            f"{self.said()}")
            await asyncio.sleep(period)

    async def pose(self):
        pv = await self.tel.position_velocity_ned()
        e = await self.tel.attitude_euler()
        p, v = pv.position, pv.velocity
        return ((p.north_m, p.east_m, p.down_m), (v.north_m_s, v.east_m_s, v.down_m_s),
                (e.roll_deg, e.pitch_deg, e.yaw_deg), await self.tel.flight_mode())


def _speed(v) -> float:
    return math.sqrt(sum(c * c for c in v))


def local_ned_mission(points) -> list:
    """MISSION_ITEM_INTs in MAV_FRAME_LOCAL_NED (x, y in 1e-4 m, z m), heading north (param4 0)."""
    return [MissionItem(seq=i, frame=MAV_FRAME_LOCAL_NED, command=MAV_CMD_NAV_WAYPOINT, current=int(i == 0),
                        autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                        x=int(round(n * 1e4)), y=int(round(e * 1e4)), z=float(d), mission_type=0)
            for i, (n, e, d) in enumerate(points)]


async def _fly(api_port: int, log: list, fig: dict) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await sdk.first_autopilot(timeout_s=60.0)       # the SITL's start-up: a generous bound
        assert system is not None, "no autopilot heard on the API port in 60 s:\n  " + "\n  ".join(log[-12:])
        f = Flight(system, log)
        tel = f.tel
        autopilot = await system.autopilot_type()
        fig["autopilot"] = autopilot.name
        assert autopilot == Autopilot.PX4                          # HEARTBEAT autopilot MAV_AUTOPILOT_PX4

        # -- connected and armable (SYS_STATUS prearm bit, local position from the vision source)
        health = await f.until("health: armable with a local position", 30.0, tel.health,
                               lambda h: h.is_armable and h.is_local_position_ok)
        health = await f.until("health: global position and home", 30.0, tel.health,
                               lambda h: h.is_global_position_ok and h.is_home_position_ok)
        fig["health_before_arming"] = {k: getattr(health, k) for k in (
            "is_local_position_ok", "is_global_position_ok", "is_home_position_ok", "is_armable")}
        p0, _, att0, _ = await f.until("a first LOCAL_POSITION_NED", 10.0, f.pose,
                                           lambda s: not math.isnan(s[0][2]))
        assert not await tel.armed()
        assert max(abs(c) for c in p0) < 0.05 and max(abs(a) for a in att0[:2]) < 1.0, (p0, att0)

        # -- parameters
        fig["MIS_TAKEOFF_ALT"] = await f.call("get MIS_TAKEOFF_ALT", f.param.get_param_float("MIS_TAKEOFF_ALT"))
        assert fig["MIS_TAKEOFF_ALT"] == pytest.approx(2.5, abs=1e-6)
        await f.call("set MPC_XY_CRUISE", f.param.set_param_float("MPC_XY_CRUISE", 1.5))
        fig["MPC_XY_CRUISE"] = await f.call("get MPC_XY_CRUISE", f.param.get_param_float("MPC_XY_CRUISE"))
        assert fig["MPC_XY_CRUISE"] == pytest.approx(1.5, abs=1e-6)
        all_params = await f.call("get all params", f.param.get_all_params())
        floats = {p.name: p.value for p in all_params.float_params}
        fig["param_count"] = len(floats) + len(all_params.int_params)
        assert floats.get("MPC_XY_CRUISE") == pytest.approx(1.5) and "GEO_KP" in floats, sorted(floats)
        ints = {p.name: p.value for p in all_params.int_params}        # PX4's INT32 ones, bytewise
        assert ints.get("NAV_DLL_ACT") == 0 and ints.get("SYS_FAILURE_EN") == 0 and "MPC_XY_CRUISE" not in ints
        await f.call("set_param_int NAV_DLL_ACT", f.param.set_param_int("NAV_DLL_ACT", 1))
        fig["NAV_DLL_ACT"] = await f.call("get NAV_DLL_ACT", f.param.get_param_int("NAV_DLL_ACT"))
        assert fig["NAV_DLL_ACT"] == 1
        await f.call("set_param_int NAV_DLL_ACT back", f.param.set_param_int("NAV_DLL_ACT", 0))

        # -- arm, take off to 2.5 m (MAVSDK sets MIS_TAKEOFF_ALT, then NAV_TAKEOFF with NaN altitude)
        await f.call("set_takeoff_altitude", f.action.set_takeoff_altitude(TAKEOFF_ALT))
        assert await f.call("get_takeoff_altitude", f.action.get_takeoff_altitude()) == pytest.approx(TAKEOFF_ALT)
        await f.call("arm", f.action.arm())
        await f.until("armed", 5.0, tel.armed, bool)
        home = await f.until("HOME_POSITION", 5.0, tel.home, lambda h: not math.isnan(h.latitude_deg))
        fig["home"] = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        assert home.latitude_deg == pytest.approx(ORIGIN[0], abs=2e-5)          # ~2 m: the receiver's error
        assert home.longitude_deg == pytest.approx(ORIGIN[1], abs=3e-5)
        assert home.absolute_altitude_m == pytest.approx(ORIGIN[2], abs=3.0)
        t = time.monotonic()
        await f.call("takeoff", f.action.takeoff())
        await f.until("flight mode TAKEOFF", 5.0, tel.flight_mode, lambda m: m == FlightMode.TAKEOFF)
        s = await f.until(f"take-off complete (HOLD) within 0.1 m of {TAKEOFF_ALT} m, in air", 20.0, f.pose,
                          lambda s: s[3] == FlightMode.HOLD and abs(-s[0][2] - TAKEOFF_ALT) <= 0.1)
        assert await tel.in_air()
        fig["takeoff_s"] = round(time.monotonic() - t, 2)
        fig["takeoff_alt_m"] = round(-s[0][2], 3)
        assert max(abs(c) for c in s[0][:2]) < 0.1, s

        # -- offboard: a position target set before start; MAVSDK streams it at 20 Hz
        target = PositionNedYaw(*OFFBOARD_TARGET, 0.0)
        await f.call("set_position_ned", f.offboard.set_position_ned(target))
        t = time.monotonic()
        await f.call("offboard start", f.offboard.start())
        s = await f.until(f"offboard within 0.1 m of {OFFBOARD_TARGET}, at rest", 20.0, f.pose,
                          lambda s: math.dist(s[0], OFFBOARD_TARGET) <= 0.1 and _speed(s[1]) < 0.1)
        assert s[3] == FlightMode.OFFBOARD, s
        fig["offboard_goto_s"] = round(time.monotonic() - t, 2)
        fig["offboard_err_m"] = round(math.dist(s[0], OFFBOARD_TARGET), 3)

        # roll 10 deg at the same position: SET_ATTITUDE_TARGET (type_mask 7: the quaternion, no
        # rates; thrust 0.5, which this vehicle ignores) and the position target, in turn, since
        # the plugin streams only the last one set (see the module docstring)
        tilted = Attitude(ROLL_DEG, 0.0, 0.0, 0.5)

        async def both():
            while True:
                await f.offboard.set_attitude(tilted)
                await asyncio.sleep(0.05)
                await f.offboard.set_position_ned(target)
                await asyncio.sleep(0.05)

        keeper = asyncio.create_task(both())
        try:
            t = time.monotonic()
            await f.until(f"roll {ROLL_DEG} deg within 2 deg", 15.0, f.pose,
                          lambda s: abs(s[2][0] - ROLL_DEG) <= 2.0)
            fig["roll_reached_s"] = round(time.monotonic() - t, 2)
            rows = []
            t_end = time.monotonic() + 1.5                          # 3 s of the vehicle's time
            while time.monotonic() < t_end:
                rows.append(await f.pose())
                await asyncio.sleep(0.02)
        finally:
            keeper.cancel()
            await asyncio.gather(keeper, return_exceptions=True)
        modes = {r[3] for r in rows}
        assert modes == {FlightMode.OFFBOARD}, (f"left OFFBOARD while rolled: {modes}; MAVSDK log:\n  "
                                                + f.said())
        roll_err = max(abs(r[2][0] - ROLL_DEG) for r in rows)
        pitch = max(abs(r[2][1]) for r in rows)
        pos_err = max(math.dist(r[0], OFFBOARD_TARGET) for r in rows)
        settled = rows[len(rows) // 2:]                            # the last 1.5 s of the vehicle's time
        fig["rolled"] = {"samples": len(rows), "roll_err_deg": round(roll_err, 2), "pitch_deg": round(pitch, 2),
                         "pos_err_m": round(pos_err, 3),
                         "settled_roll_err_deg": round(max(abs(r[2][0] - ROLL_DEG) for r in settled), 2)}
        assert roll_err <= 2.0 and pitch <= 2.0 and pos_err <= 0.1, fig["rolled"]
        # level again: the position stream alone; the attitude target expires after COM_OF_LOSS_T
        await f.call("set_position_ned", f.offboard.set_position_ned(target))
        s = await f.until("level again at the offboard target", 15.0, f.pose,
                          lambda s: abs(s[2][0]) <= 1.0 and math.dist(s[0], OFFBOARD_TARGET) <= 0.1)
        assert s[3] == FlightMode.OFFBOARD, s
        await f.call("offboard stop", f.offboard.stop())
        await f.until("HOLD after offboard stop", 5.0, tel.flight_mode, lambda m: m == FlightMode.HOLD)

        # -- a mission of three LOCAL_NED waypoints (mission_raw: MISSION_ITEM_INT as given)
        progress = []

        async def watch_progress():
            async for p in f.mission.subscribe_mission_progress():
                if not progress or (p.current, p.total) != progress[-1]:
                    progress.append((p.current, p.total))

        watcher = asyncio.create_task(watch_progress())
        try:
            await f.call("upload mission", f.mission.upload_mission(local_ned_mission(WAYPOINTS)))
            t = time.monotonic()
            await f.call("start mission", f.mission.start_mission())
            await f.until("flight mode MISSION", 5.0, tel.flight_mode, lambda m: m == FlightMode.MISSION)
            last = WAYPOINTS[-1]
            await f.until("mission progress current == total", 40.0, f.mission.mission_progress,
                          lambda p: p.total == len(WAYPOINTS) and p.current == p.total)
            s = await f.until(f"within 0.2 m of the last waypoint {last}", 10.0, f.pose,
                              lambda s: math.dist(s[0], last) <= 0.2)
            fig["mission_s"] = round(time.monotonic() - t, 2)
            fig["mission_final_err_m"] = round(math.dist(s[0], last), 3)
            assert await f.call("is_mission_finished", f.mission.is_mission_finished()) is True

            async def last_recorded():
                return progress[-1] if progress else None

            # the watcher's own subscription may hand over the last item after the probe saw it
            # (one fresh-clone run of four stopped at (2, 3)): wait for it on that stream
            await f.until("the watcher's mission progress at its end", 5.0, last_recorded,
                          lambda p: p == (len(WAYPOINTS), len(WAYPOINTS)))
        finally:
            watcher.cancel()
            await asyncio.gather(watcher, return_exceptions=True)
        fig["mission_progress"] = progress
        seen = [c for c, n in progress if n == len(WAYPOINTS)]
        assert seen[-4:] == [0, 1, 2, 3], progress                # each item reached in turn

        # -- land: LAND, the land detector disarms
        t = time.monotonic()
        await f.call("land", f.action.land())
        await f.until("flight mode LAND", 5.0, tel.flight_mode, lambda m: m == FlightMode.LAND)
        s = await f.until("on the ground at rest", 30.0, f.pose,
                          lambda s: abs(s[0][2]) < 0.05 and _speed(s[1]) < 0.1)
        await f.until("disarmed (HEARTBEAT)", 10.0, tel.armed, lambda a: not a)
        fig["land_s"] = round(time.monotonic() - t, 2)
        s = await f.pose()
        fig["landed_z_m"] = round(s[0][2], 3)
        assert abs(s[0][2]) < 0.05, s
        assert not await tel.in_air() and await tel.landed_state() == LandedState.ON_GROUND


@pytest.mark.seconds(27)
def test_mavsdk4_flies_the_sitl_params_arm_takeoff_offboard_roll_mission_land():
    hil_port, api_port = free_port(), free_port()
    log: list[str] = []

    def on_log(level, message, file, line):
        log.append(f"[{level.name}] {message}")
        return level < LogLevel.WARN                              # keep warnings and errors on stderr

    log_subscribe(on_log)
    fig: dict = {}
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil_port), "--no-gcs",
                             "--api", f"udpout:127.0.0.1:{api_port}", "--speed", str(SPEED), "--duration", "600"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = ""
    t0 = time.monotonic()
    try:
        asyncio.run(asyncio.wait_for(_fly(api_port, log, fig), 240.0))
    finally:
        log_unsubscribe()
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        fig["wall_s"] = round(time.monotonic() - t0, 1)
        # MAVSDK asks for HOME_POSITION (REQUEST_MESSAGE 242) from the start; the vehicle has none before
        # its first fix and says TEMPORARILY_REJECTED in the ACK alone, as PX4: no STATUSTEXT
        fig["request_message_texts"] = sum("request message" in m for m in log)
        print("MAVSDK flight:", fig)
        print("SITL:", out[-2000:])
    assert children_of_this_process() == []
    assert "Traceback" not in out, out[-4000:]
    assert fig["request_message_texts"] == 0
