"""The geofence and rally points: the shapes and limits (``autopilot.geofence``), a breach that
acts once by GF_ACTION (``autopilot.modes.Commander``), a return to the nearest rally point, and
the FENCE / RALLY lists over the mission protocol (``autopilot.mavlink.missions``), refused when
they are not a fence or do not contain home."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.geofence import FenceShape, Geofence
from autopilot.mavlink.dialect import mavlink as M
from autopilot.modes import CommanderConfig, Mode
from test_gcs_link import Bench, _texts
from test_modes import Sim, airborne

SQUARE = FenceShape(True, vertices=((-5.0, -5.0), (-5.0, 5.0), (5.0, 5.0), (5.0, -5.0)))


def test_inside_is_inside_an_inclusion_outside_every_exclusion_and_within_the_limits():
    hole = FenceShape(False, center=(2.0, 2.0), radius=1.0)
    f = Geofence((SQUARE, hole), max_horizontal_m=6.0, max_vertical_m=4.0)
    home = np.zeros(3)
    assert f.violation((0.0, 0.0, -2.0), home) is None
    assert f.violation((6.0, 0.0, -2.0), home) == "outside the fence's inclusion polygon of 4 vertices"
    assert f.violation((2.5, 2.5, -2.0), home) == "inside the fence's exclusion circle of 1 m"
    assert f.violation((0.0, 0.0, -4.5), home) == "4.5 m above home, over GF_MAX_VER_DIST 4 m"
    assert f.violation((4.9, 4.9, -1.0), np.array([-2.0, 0.0, 0.0])) == \
        "8.5 m from home, over GF_MAX_HOR_DIST 6 m"
    concave = FenceShape(True, vertices=((0, 0), (0, 10), (10, 10), (10, 8), (2, 8), (2, 0)))   # an L
    assert concave.contains(1.0, 5.0) and concave.contains(5.0, 9.0) and not concave.contains(5.0, 5.0)
    assert Geofence().violation((1e4, 0, -1e3), home) is None                      # nothing set: no fence


@pytest.mark.parametrize("action, mode, then", [
    (1, Mode.TAKEOFF, ""), (2, Mode.HOLD, ", holding"), (3, Mode.RTL, ", returning"), (5, Mode.LAND, ", landing"),
    (4, Mode.DISARMED, ", flight terminated"),
])
def test_a_breach_acts_once_by_gf_action(action, mode, then):
    from autopilot.modes import Commander

    from test_modes import ground_state

    com = Commander(CommanderConfig(fence_action=action, fence_max_vertical_m=5.0))
    sim = Sim(com, ground_state())
    sim.run(0.1)
    assert com.arm(sim.t, sim.state).ok and com.takeoff(sim.t, 8.0).ok       # up through the 5 m ceiling
    for _ in range(2000):
        sim.run(0.01)
        if any("geofence" in t for _, t in com.messages):
            break
    assert com.mode is mode
    assert -float(sim.state.position[2]) == pytest.approx(5.0, abs=0.02)      # at the ceiling
    sim.run(3.0)
    said = [t for _, t in com.messages if "geofence" in t]
    assert said == [f"geofence breached: 5.0 m above home, over GF_MAX_VER_DIST 5 m{then}"]   # once


def test_a_return_goes_to_the_nearest_rally_point_and_lands_there():
    com, sim = airborne(2.5)
    target = (5.0, 5.0, -2.5)                          # 7 m from home, 2.2 m from the rally point
    assert com.offboard_position(sim.t, target).ok and com.set_mode(sim.t, Mode.OFFBOARD).ok
    for _ in range(150):
        com.offboard_position(sim.t, target)
        sim.run(0.1)
    np.testing.assert_allclose(sim.state.position, target, atol=1e-6)
    assert com.set_rally([np.array([3.0, 4.0, -2.0]), np.array([-30.0, 0.0, -2.0])]).ok
    assert com.set_mode(sim.t, Mode.RTL).ok
    sim.run(40.0)
    assert com.mode is Mode.DISARMED
    np.testing.assert_allclose(sim.state.position[:2], [3.0, 4.0], atol=0.05)
    assert "rally point reached: landing" in [t for _, t in com.messages]
    point, what = com.return_point(np.array([-1.0, 0.0, -2.0]))
    assert what == "home" and np.allclose(point, com.home)          # home nearer than any rally point


def _upload(b: Bench, items, kind):
    """Items (command, frame, param1, x, y, z) as MISSION_ITEM_INT of list ``kind``: the link's answers."""
    out = b.send(b.gcs.mission_count_encode(1, 1, len(items), kind))
    for seq, (cmd, frame, p1, x, y, z) in enumerate(items):
        out += b.send(b.gcs.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, x, y, z, kind))
    return out


def _local(n, e):
    return int(round(n * 1e4)), int(round(e * 1e4))


def test_a_fence_and_rally_points_upload_download_and_are_refused_when_they_are_not_one():
    b = Bench()
    b.fly(1.0)
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED   # home: the origin
    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    poly = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    square = [(poly, M.MAV_FRAME_LOCAL_NED, 4, *_local(n, e), 0.0) for n, e in ((-5, -5), (-5, 5), (5, 5), (5, -5))]
    circle = [(M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_FRAME_LOCAL_NED, 1.5, *_local(3, 3), 0.0)]
    out = _upload(b, square + circle, M.MAV_MISSION_TYPE_FENCE)
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_FENCE)
    assert all(m.mission_type == M.MAV_MISSION_TYPE_FENCE for m in out if m.get_type() == "MISSION_REQUEST_INT")
    fence = b.core.commander.fence
    assert [s.describe() for s in fence.shapes] == ["inclusion polygon of 4 vertices", "exclusion circle of 1.5 m"]
    (count,) = b.send(b.gcs.mission_request_list_encode(1, 1, M.MAV_MISSION_TYPE_FENCE))
    assert (count.count, count.mission_type) == (5, M.MAV_MISSION_TYPE_FENCE)
    (item,) = b.send(b.gcs.mission_request_int_encode(1, 1, 4, M.MAV_MISSION_TYPE_FENCE))
    assert (item.command, item.param1, item.x, item.y, item.mission_type) == (
        M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 1.5, 30000, 30000, M.MAV_MISSION_TYPE_FENCE)
    assert len(b.core.commander.mission) == 0                       # the mission untouched

    away = [(poly, M.MAV_FRAME_LOCAL_NED, 3, *_local(n, e), 0.0) for n, e in ((10, 10), (10, 20), (20, 20))]
    out = _upload(b, away, M.MAV_MISSION_TYPE_FENCE)
    assert [m.type for m in out if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_DENIED]
    assert "fence refused: home is outside the fence's inclusion polygon of 3 vertices" in _texts(
        out + b.fly(0.01))
    assert len(b.core.commander.fence.shapes) == 2                  # the old fence stands
    out = _upload(b, square[:3], M.MAV_MISSION_TYPE_FENCE)          # 3 items of a 4-vertex polygon
    assert [m.type for m in out if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_INVALID]

    rally = [(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_LOCAL_NED, 0, *_local(3, 4), -2.0)]
    out = _upload(b, rally, M.MAV_MISSION_TYPE_RALLY)
    assert [(m.type, m.mission_type) for m in out if m.get_type() == "MISSION_ACK"] == [
        (M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_RALLY)]
    np.testing.assert_allclose(b.core.commander.rally[0], [3.0, 4.0, -2.0])
    out = b.send(b.gcs.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_FENCE))
    assert [m.type for m in out if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ACCEPTED]
    assert b.core.commander.fence.shapes == () and len(b.core.commander.rally) == 1
    assert math.isclose(CommanderConfig().fence_action, 2)          # PX4's GF_ACTION default: hold


def test_a_vehicle_held_at_the_edge_breaches_once_not_at_each_crossing():
    """Held at the fence (its estimate's noise crossing the edge back and forth, for seconds at a
    time): one breach; a second only after FENCE_REARM_S back inside and FENCE_REARM_M from where
    it breached."""
    from autopilot.messages import VehicleState
    from autopilot.modes.commander import FENCE_REARM_S

    com, sim = airborne(2.5)
    assert com.set_fence([FenceShape(True, center=(0.0, 0.0), radius=5.0)]).ok
    com.messages.clear()

    def at(n, t):
        s = VehicleState(t=t, position=np.array([n, 0.0, -2.5]), velocity=np.zeros(3),
                         quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3))
        com.position_received(t)
        com.step(t, s)
    t = sim.t
    for k in range(200):                                        # 2 s across the edge, 1 cm each way
        t += 0.01
        at(5.0 + (0.01 if k % 2 else -0.01), t)
    assert [x for _, x in com.messages if "geofence" in x] == ["geofence breached: outside the fence's inclusion "
                                                              "circle of 5 m, holding"]
    for k in range(600):                                        # 3 s just inside, 3 s just outside, 2 cm off
        t += 0.01
        at(4.99 if k < 300 else 5.01, t)
    assert len([x for _, x in com.messages if "geofence" in x]) == 1      # still the one breach
    for _ in range(int(FENCE_REARM_S / 0.01) + 2):               # back inside long enough, 1 m in: re-armed
        t += 0.01
        at(4.0, t)
    t += 0.01
    at(5.5, t)
    assert len([x for _, x in com.messages if "geofence" in x]) == 2
