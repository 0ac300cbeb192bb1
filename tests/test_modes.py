"""Flight modes (pure state machines): commands, results, and the setpoints they produce.

The vehicle is emulated as a perfect tracker that cannot go below the ground: the state is the
last setpoint (clamped at z = 0). Time is simulation time at 100 Hz.
"""

import math

import numpy as np
import pytest

from autopilot.messages import VehicleState
from autopilot.mavlink import px4
from autopilot.modes import Commander, CommanderConfig, Mode, Outcome
from autopilot.references import build_reference
from autopilot.rotation import euler_to_quat, quat_to_rot, rot_to_euler, rot_to_quat

DT = 0.01


def ground_state(t=0.0, p=(0.0, 0.0, 0.0)):
    return VehicleState(t=t, position=np.array(p, float), velocity=np.zeros(3),
                        quaternion=euler_to_quat(0.0, 0.0, 0.3), angular_velocity=np.zeros(3))


class Sim:
    """Perfect tracking of the commander's setpoints, with a ground."""

    def __init__(self, com: Commander, state: VehicleState):
        self.com, self.state, self.t = com, state, state.t
        self.log = []

    def run(self, seconds: float, position_source: bool = True):
        for _ in range(int(round(seconds / DT))):
            self.t = round(self.t + DT, 9)
            if position_source:
                self.com.position_received(self.t)
            out = self.com.step(self.t, self.state)
            sp = out.setpoint
            p = sp.position.copy()
            v = sp.velocity.copy()
            if p[2] > 0.0:
                p[2], v[2] = 0.0, 0.0
            if not out.armed or out.idle:
                p, v = self.state.position, np.zeros(3)
            self.state = VehicleState(t=self.t, position=p, velocity=v, quaternion=rot_to_quat(sp.rotation),
                                      angular_velocity=np.zeros(3))
            self.log.append((self.t, self.com.mode, p, v, rot_to_euler(sp.rotation), out.armed, out.idle))
        return self


def airborne(alt=2.5):
    com = Commander()
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.arm(sim.t, sim.state).ok
    assert com.takeoff(sim.t, alt).ok
    sim.run(8.0)
    assert com.mode is Mode.HOLD
    return com, sim


def test_arm_is_checked_idempotent_and_sets_home():
    com = Commander()
    assert com.arm(0.0, None).outcome is Outcome.TEMPORARILY_REJECTED          # no estimate yet
    flying = VehicleState(t=0.0, position=np.array([0, 0, -3.0]), velocity=np.array([1.0, 0, 0]),
                          quaternion=np.array([1.0, 0, 0, 0]), angular_velocity=np.zeros(3))
    assert com.arm(0.0, flying).outcome is Outcome.DENIED and com.mode is Mode.DISARMED
    s = ground_state(p=(1.0, 2.0, 0.0))
    assert com.arm(0.0, s).outcome is Outcome.ACCEPTED and com.mode is Mode.IDLE
    np.testing.assert_array_equal(com.home, [1.0, 2.0, 0.0])
    assert com.arm(0.5, s).outcome is Outcome.ACCEPTED and com.arming_count == 1   # a re-send changes nothing
    out = com.step(0.5, s)
    assert out.armed and out.idle
    assert com.disarm(0.6).ok and com.mode is Mode.DISARMED
    assert com.disarm(0.7).ok                                       # already disarmed: accepted


def test_takeoff_climbs_smoothly_to_the_default_altitude_then_holds():
    com = Commander(CommanderConfig(takeoff_alt_m=2.5))
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.takeoff(sim.t, float("nan")).outcome is Outcome.DENIED          # not armed
    assert com.arm(sim.t, sim.state).ok
    assert com.takeoff(sim.t, float("nan")).ok                      # all-NaN -> the parameter
    assert com.takeoff(sim.t + 0.5, float("nan")).ok                # re-send: same take-off
    sim.run(6.0)
    z = np.array([r[2][2] for r in sim.log])
    vz = np.array([r[3][2] for r in sim.log])
    assert com.mode is Mode.HOLD
    assert z[-1] == pytest.approx(-2.5, abs=1e-9)
    assert -vz.min() == pytest.approx(1.0, rel=1e-3)                # peak climb speed = takeoff_speed
    assert np.all(np.diff(z) <= 1e-12)                              # monotonic climb
    yaw = np.array([r[4][2] for r in sim.log])
    np.testing.assert_allclose(yaw, 0.3, atol=1e-9)                 # keeps the heading
    assert com.takeoff(sim.t, 3.0).outcome is Outcome.DENIED                   # already flying
    # a re-send arriving after the take-off ended (its ACK was lost on a lossy link): done
    res = com.takeoff(sim.t, float("nan"))
    assert (res.outcome, res.reason) == (Outcome.ACCEPTED, "already at take-off altitude") and com.mode is Mode.HOLD
    assert com.takeoff(sim.t, 2.2).outcome is Outcome.DENIED                   # 0.3 m off: a new take-off, denied
    assert px4.custom_mode_of(Mode.HOLD) == (4 << 16) | (3 << 24)
    assert px4.custom_mode_of(Mode.OFFBOARD) == 6 << 16


def test_offboard_needs_a_stream_goes_smoothly_and_keeps_position_and_attitude_independent():
    com, sim = airborne()
    assert com.set_mode(sim.t, Mode.OFFBOARD).outcome is Outcome.TEMPORARILY_REJECTED
    target = (3.0, -1.0, -2.5)
    assert com.offboard_position(sim.t, target, yaw=0.3).ok
    assert com.set_mode(sim.t, Mode.OFFBOARD).ok
    n0 = len(sim.log)
    for _ in range(60):                                              # a 10 Hz stream for 6 s
        com.offboard_position(sim.t, target, yaw=0.3)
        sim.run(0.1)
    pos = np.array([r[2] for r in sim.log[n0:]])
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / DT
    assert speed.max() <= 1.0 + 1e-3                                 # goto_speed peak, no step
    np.testing.assert_allclose(pos[-1], target, atol=1e-9)
    # now roll 15 deg, pitch 0, same yaw, while keeping the position
    q = euler_to_quat(math.radians(15.0), 0.0, 0.3)
    n1 = len(sim.log)
    for _ in range(40):
        com.offboard_position(sim.t, target, yaw=0.3)
        com.offboard_attitude(sim.t, q)
        sim.run(0.1)
    eul = np.array([r[4] for r in sim.log[n1:]])
    np.testing.assert_allclose(np.degrees(eul[-1]), [15.0, 0.0, math.degrees(0.3)], atol=1e-6)
    pos = np.array([r[2] for r in sim.log[n1:]])
    np.testing.assert_allclose(pos, np.tile(target, (len(pos), 1)), atol=1e-12)
    rate = np.abs(np.diff(eul[:, 0])) / DT
    assert rate.max() <= 0.5 + 1e-3                                  # goto_rate peak
    # setpoint loss: 1 s after the last target -> HOLD where it is
    sim.run(1.2)
    assert com.mode is Mode.HOLD
    np.testing.assert_allclose(sim.state.position, target, atol=1e-9)


def test_bad_targets_are_rejected_and_change_nothing():
    com, sim = airborne()
    com.offboard_position(sim.t, (1.0, 0.0, -2.0))
    before = com._ob_pos
    for bad in [(float("nan"), 0.0, -2.0), (0.0, 0.0, 1.0)]:
        assert com.offboard_position(sim.t, bad).outcome is Outcome.DENIED
    assert com.offboard_position(sim.t, (0.0, 0.0, -2.0), velocity=(float("inf"), 0, 0)).outcome is Outcome.DENIED
    assert com.offboard_attitude(sim.t, (2.0, 0.0, 0.0, 0.0)).outcome is Outcome.DENIED
    assert com.offboard_attitude(sim.t, euler_to_quat(math.radians(85), 0, 0)).outcome is Outcome.DENIED
    assert com._ob_pos is before and com._ob_att is None
    texts = [m for _, m in com.messages]
    assert any("non-finite" in m for m in texts) and any("below the ground" in m for m in texts)


def test_land_descends_at_land_speed_detects_landing_and_disarms():
    com, sim = airborne()
    assert com.disarm(sim.t).outcome is Outcome.DENIED                          # in the air
    assert com.land(sim.t).ok and com.mode is Mode.LAND
    assert com.land(sim.t + 0.1).ok                                  # re-send
    n0 = len(sim.log)
    sim.run(9.0)
    rows = sim.log[n0:]
    vz = np.array([r[3][2] for r in rows])
    assert vz.max() == pytest.approx(0.5, rel=1e-6)
    assert com.mode is Mode.DISARMED
    t_ground = next(r[0] for r in rows if r[2][2] >= 0.0)
    t_disarm = next(r[0] for r in rows if r[1] is Mode.DISARMED)
    assert 1.0 <= t_disarm - t_ground <= 1.5                         # land_disarm_s after touching down
    # a re-sent land (its ACK lost on a lossy link) after the landing ended: done, not denied
    res = com.land(t_disarm + 2.0)
    assert (res.outcome, res.reason) == (Outcome.ACCEPTED, "already landed") and com.mode is Mode.DISARMED
    assert com.land(t_disarm + 11.0).outcome is Outcome.DENIED                  # long after: not flying


def test_forced_disarm_and_position_loss_failsafe():
    com, sim = airborne()
    sim.run(1.0, position_source=False)                              # position source silent
    assert com.mode is Mode.FAILSAFE
    assert any("position source lost" in m for _, m in com.messages)
    assert com.set_mode(sim.t, Mode.HOLD).outcome is Outcome.DENIED
    assert com.disarm(sim.t, force=True).ok and com.mode is Mode.DISARMED


def test_idle_auto_disarm_and_trajectory_mode():
    com = Commander()
    sim = Sim(com, ground_state())
    sim.run(0.1)
    com.arm(sim.t, sim.state)
    sim.run(10.5)
    assert com.mode is Mode.DISARMED                                  # COM_DISARM_PRFLT
    ref = build_reference("hover")
    com = Commander(trajectory=ref)
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.start_trajectory(sim.t).outcome is Outcome.DENIED                 # not armed
    assert com.start_trajectory(sim.t, arm=True).ok
    sim.run(20.0)
    np.testing.assert_allclose(sim.state.position, [0.0, 0.0, -2.5], atol=1e-9)
    sim.run(20.0)
    assert com.mode is Mode.DISARMED                                   # the reference disarms at 39 s


def test_mission_flies_its_items_with_yaw_and_reports_them():
    from autopilot.modes import Waypoint
    com = Commander()
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.start_mission(sim.t).outcome is Outcome.DENIED                      # nothing uploaded
    items = [Waypoint("takeoff", (0, 0, -2.0)), Waypoint("waypoint", (1.5, 0, -2.0), 0.0),
             Waypoint("waypoint", (1.5, 1.0, -2.5), math.radians(90.0))]
    assert com.set_mission(sim.t, [Waypoint("waypoint", (0, 0, 1.0))]).outcome is Outcome.DENIED   # below the ground
    assert com.set_mission(sim.t, items).ok
    assert com.start_mission(sim.t).outcome is Outcome.DENIED                      # not armed
    com.arm(sim.t, sim.state)
    assert com.set_mode(sim.t, Mode.MISSION).ok
    for _ in range(40):
        sim.run(0.5)
        if com.mode is Mode.HOLD:
            break
    assert com.mode is Mode.HOLD
    assert [seq for kind, seq, _ in com.events] == [0, 1, 2]
    np.testing.assert_allclose(sim.state.position, [1.5, 1.0, -2.5], atol=1e-9)
    assert math.degrees(rot_to_euler(sim.state.rotation)[2]) == pytest.approx(90.0, abs=1e-6)  # yaw done too


def test_items_passed_in_one_step_are_each_reported_once_in_order():
    """Reaching waypoint 0 passes the command items 1 (speed) and 2 (a camera no-op) on the way to
    waypoint 3 in the same step: each is announced, once, in order, and each is the current item
    (MISSION_CURRENT) before it is reached (before, items 1 and 2 were never announced)."""
    from autopilot.modes import Waypoint
    com, sim = airborne()
    items = [Waypoint("waypoint", (1.0, 0, -2.5), 0.0), Waypoint("speed", (0, 0, 0), None, 2.0),
             Waypoint("noop", (0, 0, 0), None, 2000.0), Waypoint("waypoint", (1.0, 1.0, -2.5), 0.0),
             Waypoint("speed", (0, 0, 0), None, 1.0)]
    assert com.set_mission(sim.t, items).ok
    assert com.set_mode(sim.t, Mode.MISSION).ok
    seen = []
    for _ in range(4000):
        sim.run(DT)
        if com.events:
            seen.append((round(sim.t, 2), list(com.events)))
            com.events.clear()
        if com.mode is Mode.HOLD:
            break
    assert com.mode is Mode.HOLD
    (t0, first), (t1, second) = seen                       # two steps announce, nothing in between
    assert first == [("item_reached", 0, 1), ("item_reached", 1, 2), ("item_reached", 2, 3)]
    assert second == [("item_reached", 3, 4), ("item_reached", 4, 4)]       # the trailing command too
    assert t1 > t0 + 0.5


def test_a_mission_started_in_the_air_whose_first_item_lands_lands():
    """[take-off, land] started in the air: the take-off is skipped and the land item flown
    (it entered MISSION without a plan and the next tick raised, before)."""
    from autopilot.modes import Waypoint
    com, sim = airborne()
    assert com.set_mission(sim.t, [Waypoint("takeoff", (0, 0, -2.5)), Waypoint("land", (0, 0, 0.0))]).ok
    assert com.set_mode(sim.t, Mode.MISSION).ok
    assert com.mode is Mode.LAND and com.mission_seq == 1
    sim.run(10.0)
    assert com.mode is Mode.DISARMED and sim.state.position[2] == pytest.approx(0.0, abs=1e-9)


def test_offboard_streams_are_tracked_and_carried_forward():
    """A 50 Hz stream of position + velocity and of slowly turning attitudes (a trajectory a
    GCS streams) is flown as given between samples; a big attitude step is still smoothed."""
    com, sim = airborne()
    w = 1.0

    def target(t):
        return (0.5 * math.sin(w * t), 0.0, -2.5), (0.5 * w * math.cos(w * t), 0.0, 0.0)

    p, v = target(sim.t)
    com.offboard_position(sim.t, p, v)
    assert com.set_mode(sim.t, Mode.OFFBOARD).ok
    errs, roll_errs = [], []
    for k in range(300):                               # 6 s: one sample every 0.02 s, ticks at 0.01 s
        t = sim.t
        if k % 2 == 0:
            p, v = target(t)
            com.offboard_position(t, p, v)
            com.offboard_attitude(t, euler_to_quat(math.radians(10.0) * math.sin(w * t), 0.0, 0.3))
        sim.run(DT)
        if k > 150:
            errs.append(abs(sim.state.position[0] - target(sim.t)[0][0]))
            roll_errs.append(abs(math.degrees(rot_to_euler(quat_to_rot(sim.state.quaternion))[0])
                                 - 10.0 * math.sin(w * (sim.t - DT))))
    assert max(errs) < 2e-4          # carried forward with the velocity: no 20 ms lag (1 cm at 0.5 m/s)
    assert max(roll_errs) < 0.2      # tracked: at most one 20 ms sample behind
    com.offboard_attitude(sim.t, euler_to_quat(math.radians(40.0), 0.0, 0.3))  # a step: smoothed
    com.offboard_position(sim.t, *target(sim.t))
    sim.run(DT * 2)
    assert abs(math.degrees(rot_to_euler(quat_to_rot(sim.state.quaternion))[0])) < 15.0


def test_a_position_target_without_yaw_is_reached_from_any_heading():
    """A position-only target without a yaw is reached from any heading, and the heading is kept.
    (The heading is taken once per OFFBOARD entry: re-deriving it from the last setpoint each tick
    moved it by an ulp for some headings in the MAVProxy session, which re-planned the transition
    every tick; that test streams without a yaw and is the regression test.)"""
    stuck = []
    for k in range(64):
        yaw0 = -math.pi + 2 * math.pi * k / 64
        com = Commander()
        sim = Sim(com, VehicleState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),
                                    quaternion=euler_to_quat(0.0, 0.0, yaw0), angular_velocity=np.zeros(3)))
        sim.run(0.1)
        com.arm(sim.t, sim.state)
        com.takeoff(sim.t, 2.5)
        sim.run(6.0)
        # the heading as an estimate carries it: through a quaternion (rotation -> Euler ->
        # rotation is then not idempotent to the last bit for every heading)
        com._last_sp = None
        sim.state = VehicleState(t=sim.t, position=sim.state.position, velocity=np.zeros(3),
                                 quaternion=euler_to_quat(0.0, 0.0, yaw0), angular_velocity=np.zeros(3))
        com.offboard_position(sim.t, (1.5, -1.0, -2.5))
        com.set_mode(sim.t, Mode.OFFBOARD)
        for _ in range(40):
            com.offboard_position(sim.t, (1.5, -1.0, -2.5))
            sim.run(0.1)
        if np.linalg.norm(sim.state.position - [1.5, -1.0, -2.5]) > 1e-6:
            stuck.append(round(math.degrees(yaw0), 1))
        assert abs(rot_to_euler(quat_to_rot(sim.state.quaternion))[2] - yaw0) < 1e-6 or abs(
            abs(rot_to_euler(quat_to_rot(sim.state.quaternion))[2] - yaw0) - 2 * math.pi) < 1e-6   # heading kept
    assert stuck == []


@pytest.mark.parametrize("last", ["rtl", "land"])
def test_a_mission_ending_in_rtl_or_land_reports_every_item_reached(last):
    """MAVSDK's mission progress reaches total / total only on the last item's
    MISSION_ITEM_REACHED: PX4 reports a return item as it is taken, a final land when landed."""
    from autopilot.modes import Waypoint

    com = Commander()
    sim = Sim(com, ground_state())
    sim.run(0.1)
    items = (Waypoint("takeoff", (0.0, 0.0, -2.5)), Waypoint("waypoint", (2.0, 0.0, -2.5)),
             Waypoint(last, (3.0, 0.0, -2.5) if last == "land" else (0.0, 0.0, 0.0)))
    assert com.set_mission(sim.t, items).ok and com.arm(sim.t, sim.state).ok and com.start_mission(sim.t).ok
    reached = []
    for _ in range(600):
        sim.run(0.1)
        reached += [(seq, cur) for kind, seq, cur in com.events if kind == "item_reached"]
        com.events.clear()
        if com.mode is Mode.DISARMED:
            break
    assert reached == [(0, 1), (1, 2), (2, 2)] and com.mission_state == 5 and com.mode is Mode.DISARMED


def _sticks(com, sim, seconds, x=0.0, y=0.0, z=0.5, r=0.0):
    for _ in range(int(round(seconds / 0.05))):             # a 20 Hz stick stream
        assert com.manual_input(sim.t, x, y, z, r).ok
        sim.run(0.05)


def test_position_control_flies_the_sticks_brakes_and_holds():
    com, sim = airborne(2.5)
    assert com.set_mode(sim.t, Mode.POSCTL).outcome is Outcome.TEMPORARILY_REJECTED     # no sticks heard yet
    assert com.manual_input(sim.t, 0.0, 0.0, 0.5, 0.0).ok and com.set_mode(sim.t, Mode.POSCTL).ok
    yaw = rot_to_euler(quat_to_rot(sim.state.quaternion))[2]
    p0 = sim.state.position.copy()
    _sticks(com, sim, 4.0, x=1.0)                            # full forward: MPC_VEL_MANUAL along the heading
    v = sim.state.velocity
    assert np.linalg.norm(v) == pytest.approx(2.0, abs=1e-6) and math.atan2(v[1], v[0]) == pytest.approx(yaw)
    _sticks(com, sim, 3.0)                                   # centred: brake at MPC_ACC_HOR, then hold
    p1 = sim.state.position.copy()
    _sticks(com, sim, 2.0, x=0.05, y=-0.08)                  # inside the dead zone: still held
    np.testing.assert_allclose(sim.state.position, p1, atol=1e-9)
    travel = np.linalg.norm((p1 - p0)[:2])
    assert travel == pytest.approx(1.0 + 2.0 * 3.0 + 1.0, abs=0.05)    # 1 m ramp up, 6 m cruise, 1 m braking
    assert p1[2] == pytest.approx(p0[2], abs=1e-9)                    # altitude held
    _sticks(com, sim, 2.0, z=1.0, r=1.0)                     # full throttle and yaw: 1 m/s up, 45 deg/s
    assert sim.state.position[2] - p1[2] == pytest.approx(-(2.0 - 0.25), abs=0.01)   # after its 0.5 s ramp
    assert rot_to_euler(quat_to_rot(sim.state.quaternion))[2] == pytest.approx(yaw + math.radians(90), abs=0.03)
    assert not com.manual_input(sim.t, 1.5, 0.0, 0.5, 0.0).ok and not com.manual_input(sim.t, 0, 0, math.nan, 0).ok
    assert com.sticks == (0.0, 0.0, 1.0, 1.0)                           # a refused input changes nothing


def test_position_control_lands_and_disarms_and_a_stick_loss_returns():
    com, sim = airborne(2.5)
    assert com.manual_input(sim.t, 0.0, 0.0, 0.5, 0.0).ok and com.set_mode(sim.t, Mode.POSCTL).ok
    _sticks(com, sim, 12.0, z=0.0)                            # full down: sink at 1 m/s, land, disarm
    assert com.mode is Mode.DISARMED and sim.state.position[2] == pytest.approx(0.0, abs=1e-9)
    assert "landed: disarmed" in [t for _, t in com.messages]
    com, sim = airborne(2.5)
    assert com.manual_input(sim.t, 0.0, 0.0, 0.5, 0.0).ok and com.set_mode(sim.t, Mode.POSCTL).ok
    _sticks(com, sim, 1.0)
    sim.run(0.45)
    assert com.mode is Mode.POSCTL                            # within COM_RC_LOSS_T 0.5 s
    sim.run(0.1)
    assert com.mode is Mode.RTL and com.messages[-1][1] == "manual control lost: returning"   # NAV_RCL_ACT 2


def test_altitude_control_does_not_hold_the_horizontal_position():
    com, sim = airborne(2.5)
    assert com.manual_input(sim.t, 0.0, 0.0, 0.5, 0.0).ok and com.set_mode(sim.t, Mode.ALTCTL).ok
    _sticks(com, sim, 0.5)
    out = com.step(sim.t + 0.01, sim.state)
    assert np.allclose(out.setpoint.position[:2], sim.state.position[:2])     # the estimate itself
    assert px4.mode_name(px4.custom_mode_of(Mode.ALTCTL)) == "ALTCTL"
    assert px4.mode_name(px4.custom_mode_of(Mode.POSCTL)) == "POSCTL"


def test_a_reposition_flies_there_and_holds_and_is_refused_on_the_ground():
    com = Commander()
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.reposition(sim.t, (1.0, 0.0, -2.0)).outcome is Outcome.DENIED          # not flying
    com, sim = airborne(2.5)
    assert com.reposition(sim.t, (3.0, -2.0, -4.0), yaw=math.radians(90)).ok
    assert com.mode is Mode.HOLD
    sim.run(15.0)
    np.testing.assert_allclose(sim.state.position, (3.0, -2.0, -4.0), atol=1e-9)
    assert rot_to_euler(quat_to_rot(sim.state.quaternion))[2] == pytest.approx(math.radians(90))
    assert com.messages[-1][1] == "repositioning to 3.0 m N, -2.0 m E, 4.0 m up"
    assert com.reposition(sim.t, (math.nan, 0.0, -2.0)).outcome is Outcome.DENIED
