"""GNSS, home, the global position and the PX4 conventions around them, in memory: a real
FlightCore fed a vehicle at rest (IMU, motion capture at 50 Hz, the physics' GNSS receiver at
10 Hz through the HIL_GPS codec), its GcsLink's datagrams captured. Also RTL, mission_state,
the low-battery levels, the battery codec and the telemetry log writer."""

import math
import struct

import numpy as np
import pytest

from autopilot.core import FlightCore
from autopilot.estimator import MAG_NED, ImuSample, PositionSample
from autopilot.mavlink import hil
from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.geodesy import ORIGIN, geodetic_to_local, local_to_geodetic
from autopilot.mavlink.tlog import TlogWriter, strip_signature
from autopilot.messages import VehicleState
from autopilot.rotation import rot_to_quat
from autopilot.modes import Mode
from autopilot.navigation import GPS_TIMEOUT_S, GlobalPosition, good_fix
from params import load_airframe
from sim.gnss import Gnss, GnssSpec

M = mavlink
GCS = ("127.0.0.1", 14550)
HOME = (47.397742, 8.545594, 488.0)


def gps_frame(t_us: int, fix) -> hil.GpsFrame:
    """A receiver fix through the HIL_GPS codec, as the flight stack decodes it."""
    mav = packer(1, 200)
    raw = hil.encode_gps(mav, t_us, fix.fix_type, fix.lat_e7, fix.lon_e7, fix.alt_mm, fix.vel_ned_m_s, fix.eph_m,
                         fix.epv_m, fix.satellites).pack(mav)
    return hil.decode_gps(parse_datagram(parser(), raw)[0][0])


class Bench:
    """A core at rest, its GCS link, the physics' receiver and a ground station's packer."""

    def __init__(self, source="both", noise="default", seed=3, home=HOME, sysid=1, track=False):
        """``track``: a perfect tracker (the core flies on a truth that is its last setpoint),
        for the mode tests; else a vehicle at rest seen through the estimator."""
        self.track = track
        self.core = FlightCore(load_airframe("tiltarm"), "geometric", position_source=source,
                               feedback="truth" if track else "estimator")
        self.sent = []
        self.link = GcsLink(self.core, [GCS], lambda b, a: self.sent.append(b), packer(sysid, 1))
        self.gcs = packer(255, 190)
        self.rx = parser()
        self.gnss = Gnss(GnssSpec.named(noise), np.random.default_rng(seed), home)
        self.truth = np.zeros(13)
        self.truth[6] = 1.0
        self.t_us = 0
        self.mocap = source != "gps"
        self.gps_on = source != "mocap"

    def fly(self, seconds, battery=None):
        got = []
        g = self.core.g
        for _ in range(int(round(seconds * 250))):
            t = self.t_us * 1e-6
            imu = ImuSample(t, np.array([0.0, 0.0, -g]), np.zeros(3), np.array(MAG_NED))
            pos = PositionSample(t, np.zeros(3), np.zeros(3)) if self.mocap and self.t_us % 20_000 == 0 else None
            sp = self.core.last_setpoint
            if self.track and sp is not None:
                self.truth[0:3], self.truth[3:6] = sp.position, sp.velocity
            fix = gps_frame(self.t_us, self.gnss.fix(t, self.truth)) if self.gps_on and self.gnss.due(t) else None
            truth = None
            if self.track:
                q = np.array([1.0, 0.0, 0.0, 0.0]) if sp is None else rot_to_quat(sp.rotation)
                truth = VehicleState(t=t, position=self.truth[0:3].copy(), velocity=self.truth[3:6].copy(),
                                     quaternion=q, angular_velocity=np.zeros(3))
            self.core.step(self.t_us, imu, pos, truth, fix, battery)
            self.link.telemetry(self.t_us)
            for b in self.sent:
                got += parse_datagram(self.rx, b)[0]
            self.sent.clear()
            self.t_us += 4000
        return got

    def send(self, msg):
        self.link.handle(parse_datagram(parser(), msg.pack(self.gcs))[0], GCS)
        out = []
        for b in self.sent:
            out += parse_datagram(self.rx, b)[0]
        self.sent.clear()
        return out


def of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


# -- the receiver's fixes and the checks -------------------------------------------------------

def test_good_fix_follows_px4s_ekf2_checks():
    base = hil.GpsFrame(0, 3, 0, 0, 0, np.zeros(3), 0.6, 1.0, 12)
    assert good_fix(base)
    for bad in (base._replace(fix_type=2), base._replace(satellites=5), base._replace(eph_m=3.01),
                base._replace(epv_m=5.5), base._replace(eph_m=math.nan)):
        assert not good_fix(bad)


def test_both_places_the_origin_so_the_global_position_agrees_with_the_fix():
    nav = GlobalPosition("both")
    assert nav.origin is None and not nav.healthy(0.0)
    fix = gps_frame(0, Gnss(GnssSpec.named("off"), np.random.default_rng(0), HOME).fix(0.0, _at((3.0, -2.0, -1.0))))
    assert nav.fix(0.0, fix, estimate_position=np.array([3.0, -2.0, -1.0])) is None     # mocap flies
    # the origin is the home: a fix of (3, -2, -1) m seen where the estimate says (3, -2, -1)
    assert nav.origin == pytest.approx(HOME, abs=2e-7)
    np.testing.assert_allclose(nav.to_local(fix.lat_e7, fix.lon_e7, fix.alt_mm), [3.0, -2.0, -1.0], atol=0.02)
    assert nav.healthy(GPS_TIMEOUT_S) and not nav.healthy(GPS_TIMEOUT_S + 0.01)


def test_gps_alone_takes_the_first_good_fix_as_origin_and_feeds_the_estimator():
    nav = GlobalPosition("gps")
    rx = Gnss(GnssSpec.named("off"), np.random.default_rng(0), HOME)
    first = nav.fix(0.0, gps_frame(0, rx.fix(0.0, _at((1.0, 1.0, 0.0)))))
    assert nav.origin == pytest.approx((*local_deg((1.0, 1.0, 0.0)),), abs=2e-7)
    np.testing.assert_allclose(first.position, 0.0, atol=0.01)
    later = nav.fix(0.1, gps_frame(100_000, rx.fix(0.1, _at((3.0, 0.0, -2.0), (0.5, 0.0, 0.0)))))
    np.testing.assert_allclose(later.position, [2.0, -1.0, -2.0], atol=0.02)
    np.testing.assert_allclose(later.velocity, [0.5, 0.0, 0.0], atol=0.01)
    bad = gps_frame(200_000, rx.fix(0.2, _at((3.0, 0.0, -2.0))))._replace(satellites=4)
    assert nav.fix(0.2, bad) is None and nav.rejected == 1


def test_mocap_alone_has_no_gnss_and_keeps_the_conventional_origin():
    nav = GlobalPosition("mocap")
    assert not nav.has_gps and nav.origin == ORIGIN and not nav.healthy(0.0)
    with pytest.raises(ValueError, match="unknown position source 'lidar'"):
        GlobalPosition("lidar")


def _at(p, v=(0.0, 0.0, 0.0)):
    x = np.zeros(13)
    x[0:3], x[3:6], x[6] = p, v, 1.0
    return x


def local_deg(ned):
    lat, lon, alt = local_to_geodetic(*ned, HOME)
    return lat * 1e-7, lon * 1e-7, alt * 1e-3


# -- what the ground station sees -----------------------------------------------------------------

def test_home_global_position_and_gps_health_before_arming():
    b = Bench()
    early = b.fly(0.08)                                     # one fix, before the estimate exists
    assert not of(early, "HOME_POSITION")
    got = b.fly(2.0)
    homes = of(got, "HOME_POSITION")
    assert homes and not b.core.commander.armed             # PX4: home from the first good fix, disarmed
    h = homes[-1]
    # the home is where the vehicle stands: the local origin about the GNSS-placed origin, whose
    # error is the receiver's at its first fix (bias ~0.4 m horizontal, ~0.8 m vertical)
    n, e, d = geodetic_to_local(h.latitude, h.longitude, h.altitude, HOME)
    assert math.hypot(n, e) < 2.0 and abs(d) < 3.0
    gp = of(got, "GLOBAL_POSITION_INT")[-1]
    assert (gp.lat, gp.lon) == pytest.approx((h.latitude, h.longitude), abs=2)      # at rest at home: 1e-7 deg
    assert abs(gp.relative_alt) <= 5 and abs(gp.alt - h.altitude) <= 5               # mm
    raw = of(got, "GPS_RAW_INT")[-1]
    assert (raw.fix_type, raw.satellites_visible, raw.eph, raw.epv) == (3, 12, 60, 100)
    st = of(got, "SYS_STATUS")[-1]
    gps = M.MAV_SYS_STATUS_SENSOR_GPS
    assert st.onboard_control_sensors_present & gps and st.onboard_control_sensors_enabled & gps
    assert st.onboard_control_sensors_health & gps
    # 20 Hz global position, 5 Hz raw fixes
    got = b.fly(2.0)
    assert len(of(got, "GLOBAL_POSITION_INT")) == 40 and len(of(got, "GPS_RAW_INT")) == 10


def test_gps_health_drops_when_the_fixes_stop():
    b = Bench()
    b.fly(1.2)
    b.gps_on = False
    got = b.fly(1.2)
    st = of(got, "SYS_STATUS")[-1]
    assert st.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_GPS
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS


def test_mocap_only_sends_no_global_position_and_no_gps_bit():
    b = Bench(source="mocap")
    got = b.fly(1.5)
    assert not of(got, "GLOBAL_POSITION_INT") and not of(got, "GPS_RAW_INT")
    assert not of(got, "SYS_STATUS")[-1].onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_GPS
    h = of(got, "HOME_POSITION")[-1]                       # about the conventional origin
    assert (h.latitude, h.longitude) == pytest.approx(local_to_geodetic(0, 0, 0)[:2], abs=2)


def test_a_mission_in_latitude_longitude_lands_on_the_right_local_points():
    b = Bench(noise="off")
    b.fly(1.2)
    origin = b.core.nav.origin
    pts = [(5.0, 0.0, 3.0), (5.0, 5.0, 3.0), (0.0, 5.0, 2.5)]                # N, E m, relative alt m
    b.send(b.gcs.mission_count_encode(1, 1, len(pts)))
    for seq, (n, e, alt) in enumerate(pts):
        lat, lon, _ = local_to_geodetic(n, e, 0.0, origin)
        got = b.send(b.gcs.mission_item_int_encode(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                   M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan, lat, lon, alt))
    assert of(got, "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED
    home_d = float(b.core.commander.home[2])
    for w, (n, e, alt) in zip(b.core.commander.mission, pts):
        np.testing.assert_allclose(w.position, [n, e, home_d - alt], atol=0.01)


def test_a_global_item_before_the_first_fix_is_denied():
    b = Bench()
    b.gps_on = False
    b.fly(0.5)
    b.send(b.gcs.mission_count_encode(1, 1, 1))
    got = b.send(b.gcs.mission_item_int_encode(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                                               0, 1, 0, 0, 0, 0, 473977420, 85455940, 3.0))
    assert of(got, "MISSION_ACK")[0].type == M.MAV_MISSION_DENIED
    assert any("no global position yet" in m.text for m in of(got, "STATUSTEXT"))


def test_another_system_id_answers_only_to_its_own_target():
    b = Bench(sysid=3)
    b.fly(1.0)
    assert {m.get_srcSystem() for m in b.fly(0.2)} == {3}
    assert not b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    ack = of(b.send(b.gcs.command_long_encode(3, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)),
             "COMMAND_ACK")
    assert ack and ack[0].result == M.MAV_RESULT_ACCEPTED and b.core.commander.armed


# -- missions: mission_state, speed and return items -------------------------------------------------

def _upload(b, items):
    b.send(b.gcs.mission_count_encode(1, 1, len(items)))
    for seq, (cmd, n, e, d, p2) in enumerate(items):
        got = b.send(b.gcs.mission_item_int_encode(1, 1, seq, M.MAV_FRAME_LOCAL_NED, cmd, 0, 1, 0, p2, 0, math.nan,
                                                   int(n * 1e4), int(e * 1e4), d))
    return of(got, "MISSION_ACK")[0].type


def test_mission_current_carries_mission_state_and_speed_rtl_items_fly():
    b = Bench(noise="off", track=True)
    b.fly(1.2)
    cur = of(b.fly(1.0), "MISSION_CURRENT")[-1]
    assert (cur.mission_state, cur.total) == (1, 0)                         # MISSION_STATE_NO_MISSION
    W, S, R = M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    gimbal = M.MAV_CMD_DO_MOUNT_CONTROL
    assert _upload(b, [(W, 0.0, 0.0, -2.0, 0.0), (S, 0, 0, 0, 2.0), (gimbal, 0, 0, 0, 0), (W, 2.0, 0.0, -2.0, 0.0),
                       (R, 0, 0, 0, 0)]) == M.MAV_MISSION_ACCEPTED
    assert of(b.fly(1.0), "MISSION_CURRENT")[-1].mission_state == 2          # NOT_STARTED
    b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0))
    com = b.core.commander
    assert com.mode is Mode.MISSION and com.mission_state == 3               # ACTIVE: climbing to item 0 first
    reached, modes, current = [], set(), []
    for _ in range(60):
        got = b.fly(0.5)
        reached += [m.seq for m in of(got, "MISSION_ITEM_REACHED")]
        current += [m.seq for m in of(got, "MISSION_CURRENT")]
        modes.add(com.mode)
        if com.mode is Mode.RTL:
            break
    assert reached == [0, 1, 2, 3, 4] and com.mode is Mode.RTL      # the do-items too, passed in one step; the
    #                                                                 return item reached as it is taken (PX4's)
    assert [s for k, s in enumerate(current) if k == 0 or s != current[k - 1]] == [0, 1, 2, 3, 4]   # every item
    assert of(got, "MISSION_CURRENT")[-1].mission_state == 5                  # COMPLETE once returning
    assert b.core.commander._mission.speed == 2.0
    heartbeat = of(got, "HEARTBEAT")[-1] if of(got, "HEARTBEAT") else of(b.fly(1.0), "HEARTBEAT")[-1]
    assert ((heartbeat.custom_mode >> 16) & 0xFF, heartbeat.custom_mode >> 24) == (4, 5)    # AUTO.RTL
    back = of(b.send(b.gcs.mission_request_int_encode(1, 1, 1)), "MISSION_ITEM_INT")[0]
    assert (back.command, back.param2) == (S, 2.0)


# -- RTL and the low-battery levels (on simulated time) ----------------------------------------

def _hovering(b):
    b.fly(1.2)
    b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 2.5))
    while b.core.commander.mode is not Mode.HOLD:
        b.fly(0.2)


def test_rtl_selected_by_do_set_mode_climbs_flies_home_and_lands():
    b = Bench(noise="off", track=True)
    _hovering(b)
    com = b.core.commander
    acks = of(b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 5, 0, 0, 0, 0)), "COMMAND_ACK")
    assert acks[0].result == M.MAV_RESULT_ACCEPTED and com.mode is Mode.RTL
    seen_z = []
    for _ in range(100):
        b.fly(0.1)
        seen_z.append(float(b.core.last_setpoint.position[2]) if b.core.last_setpoint is not None else 0.0)
        if com.mode is not Mode.RTL:
            break
    assert min(seen_z) == pytest.approx(float(com.home[2]) - com.cfg.rtl_alt_m, abs=1e-6)   # RTL_RETURN_ALT
    assert com.mode is Mode.LAND


def test_every_px4_mode_name_of_mavproxy_and_qgc_is_flown_or_refused_by_name():
    """Each PX4 mode a ground station offers by name (pymavlink's ``px4_map``, MAVProxy's list;
    QGroundControl sends the same main/sub with base mode 1) selected from a hover: the modes
    this vehicle flies are ACCEPTED and flown (POSCTL and ALTCTL only with sticks heard), the others
    UNSUPPORTED with a STATUSTEXT that names them, and nothing changes."""
    from pymavlink import mavutil

    b = Bench(noise="off", track=True)
    _hovering(b)
    com = b.core.commander
    flown = {"LOITER": Mode.HOLD, "RTL": Mode.RTL, "LAND": Mode.LAND}
    for name, mode in flown.items():
        for base in (mavutil.px4_map[name][0], M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):          # MAVProxy, QGC
            main, sub = mavutil.px4_map[name][1:]
            if com.mode is Mode.LAND:                       # still in the air: back to hold, then again
                b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))
            acks = of(b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, main, sub, 0, 0, 0,
                                                       0)), "COMMAND_ACK")
            assert acks[0].result == M.MAV_RESULT_ACCEPTED and com.mode is mode, (name, base, com.mode)
            b.fly(0.2)
    b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))          # hold again
    for name in ("ALTCTL", "POSCTL"):                       # flown from the sticks: none heard, none flown
        base, main, sub = mavutil.px4_map[name]
        got = b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, main, sub, 0, 0, 0, 0))
        (ack,) = of(got, "COMMAND_ACK")
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED and com.mode is Mode.HOLD, name
        assert [m.text for m in of(got, "STATUSTEXT")][-1].endswith("denied: no manual control input")
    for name in ("MANUAL", "STABILIZED", "ACRO", "RATTITUDE", "RTGS", "FOLLOWME"):
        base, main, sub = mavutil.px4_map[name]
        before = com.mode
        got = b.send(b.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, main, sub, 0, 0, 0, 0))
        (ack,) = of(got, "COMMAND_ACK")
        texts = [m.text for m in of(got, "STATUSTEXT")]
        assert ack.result == M.MAV_RESULT_UNSUPPORTED and com.mode is before, name
        assert texts == [f"set mode: PX4 mode {main}/{sub if main == 4 else 0} not supported"], (name, texts)


@pytest.mark.parametrize("action, modes", [(3, (Mode.RTL, Mode.LAND)), (2, (Mode.LAND, Mode.LAND)),
                                           (0, (Mode.HOLD, Mode.HOLD))])
def test_low_battery_levels_act_as_com_low_bat_act(action, modes):
    b = Bench(noise="off", track=True)
    assert b.core.set_parameter("COM_LOW_BAT_ACT", action) == ""
    _hovering(b)
    com = b.core.commander

    def battery(remaining):
        return hil.BatteryFrame(11.1, 12.0, 100.0, 1.0, remaining)
    got = b.fly(0.2, battery(0.5))
    assert com.mode is Mode.HOLD and com.battery_level == 0
    got = b.fly(0.2, battery(0.14))                                          # BAT_LOW_THR 0.15: a warning
    assert com.mode is Mode.HOLD and any("battery low: 14%" in m.text for m in of(got, "STATUSTEXT"))
    got = b.fly(0.2, battery(0.06))                                          # BAT_CRIT_THR 0.07
    assert com.mode is modes[0]
    b.fly(0.2, battery(0.04))                                                # BAT_EMERGEN_THR 0.05
    assert com.mode is modes[1]
    status = of(b.fly(1.0, battery(0.04)), "BATTERY_STATUS")[-1]
    assert (status.battery_remaining, status.voltages[0], status.current_battery) == (4, 11100, 1200)
    assert status.charge_state == M.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    st = of(b.fly(1.0, battery(0.04)), "SYS_STATUS")[-1]
    assert (st.voltage_battery, st.battery_remaining) == (11100, 4)
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_battery_codec_round_trip_and_refusals():
    mav = packer(1, 200)
    raw = hil.encode_battery(mav, 11.432, 13.27, 812.4, 9.31, 0.731).pack(mav)
    f = hil.decode_battery(parse_datagram(parser(), raw)[0][0])
    assert f == pytest.approx(hil.BatteryFrame(11.432, 13.27, 812.0, 9.31, 0.73), abs=0.014)
    bad = mav.battery_status_encode(0, 0, 0, 0, [65535] * 10, 100, 0, 0, 50)
    with pytest.raises(hil.HilError, match="voltage 65535 mV"):
        hil.decode_battery(parse_datagram(parser(), bad.pack(mav))[0][0])


# -- the telemetry log ----------------------------------------------------------------------------

def test_tlog_writer_stamps_frames_with_simulation_time_and_strips_signatures(tmp_path):
    from pymavlink import mavutil

    mav = packer(1, 1)
    frames = [mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav),
              mav.attitude_encode(1000, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav)]
    signed = bytearray(frames[1])
    signed[2] |= 0x01
    signed += bytes(13)
    assert strip_signature(bytes(signed)) == frames[1]
    log = TlogWriter(str(tmp_path / "x.tlog"))
    log.write(0, frames[0])
    log.write(1_004_000, bytes(signed))
    assert not (tmp_path / "x.tlog").exists() and (tmp_path / "x.tlog.part").exists()
    log.close()
    raw = (tmp_path / "x.tlog").read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] == 0 and raw[8:8 + len(frames[0])] == frames[0]
    conn = mavutil.mavlink_connection(str(tmp_path / "x.tlog"))
    got = [conn.recv_msg(), conn.recv_msg()]
    assert [m.get_type() for m in got] == ["HEARTBEAT", "ATTITUDE"]
    assert got[1]._timestamp == pytest.approx(1.004) and got[1].roll == pytest.approx(0.1)
    with pytest.raises(ValueError, match="must end with .tlog"):
        TlogWriter(str(tmp_path / "x.log"))


@pytest.mark.parametrize("source, rate, kinds", [("both", 10.0, {"ODOMETRY", "HIL_GPS"}), ("gps", 5.0, {"HIL_GPS"}),
                                                 ("mocap", 10.0, {"ODOMETRY"})])
def test_the_physics_sends_the_chosen_position_sources_at_their_rates(source, rate, kinds):
    from sim.app import PhysicsServer
    from sim.config import LinkConfig
    from sim.world import WorldConfig
    from sitl_helpers import free_port

    srv = PhysicsServer(WorldConfig(position_source=source, gnss_rate_hz=rate, home=(-33.8688, 151.2093, 58.0)),
                        LinkConfig(f"udpin:127.0.0.1:{free_port()}"))
    try:
        counts: dict = {}
        fixes = []
        for k in range(250):                                    # 1 s of samples at 250 Hz, on the ground
            data = srv.sample_bytes()
            srv.world.fly(srv.commands, False)
            for m in parse_datagram(parser(), data)[0]:
                counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
                if m.get_type() == "HIL_GPS":
                    fixes.append(m)
    finally:
        srv.close()
    assert {"ODOMETRY", "HIL_GPS"} & set(counts) == kinds
    assert counts.get("HIL_GPS", 0) == (int(rate) if "HIL_GPS" in kinds else 0)
    assert counts["BATTERY_STATUS"] == 10 and counts["HIL_SENSOR"] == 250
    if fixes:                                                  # about the home given, within the receiver's error
        n, e, d = geodetic_to_local(fixes[0].lat, fixes[0].lon, fixes[0].alt, (-33.8688, 151.2093, 58.0))
        assert math.hypot(n, e) < 2.5 and abs(d) < 4.0
