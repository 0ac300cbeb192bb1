"""The mission protocol on the vehicle's side, for its three lists (MAV_MISSION_TYPE): the
mission, the geofence, the rally points. Upload: MISSION_COUNT -> MISSION_REQUEST_INT per item
(re-requested every :data:`MISSION_RETRY_S` of simulated time, :data:`MISSION_RETRIES` times) ->
MISSION_ACK; download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT ->
MISSION_ITEM_INT; MISSION_CLEAR_ALL. Every answer carries the list's ``mission_type``.

- **Mission** items: MAV_CMD_NAV_WAYPOINT / NAV_TAKEOFF / NAV_LAND / NAV_RETURN_TO_LAUNCH /
  DO_CHANGE_SPEED (param2 m/s; the gimbal and camera DO commands are accepted and kept, with
  nothing to do) in MAV_FRAME_LOCAL_NED (x, y in 1e-4 m as the INT encoding has it, z m) or in a
  global frame (lat/lon 1e-7 deg read about the local frame's geodetic origin,
  ``autopilot.navigation``; altitude relative to home or AMSL; DENIED before the first good
  fix); param4 = yaw in degrees (NaN keeps the heading). Downloads return them in LOCAL_NED.
- **Fence** items (PX4's): MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION (param1 the
  polygon's vertex count, its vertices in order), MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION
  (param1 the radius, m; 0 is a circle that holds nothing, as MAVSDK's geofence plugin sends
  one beside a polygon), latitude / longitude in a global frame or north / east in
  MAV_FRAME_LOCAL_NED. The fence is checked whole at the last item: a polygon of fewer than 3
  vertices, or with counts that disagree, is INVALID; a fence that does not contain home is
  DENIED with the reason in a STATUSTEXT (``autopilot.modes.Commander.set_fence``).
- **Rally** points: MAV_CMD_NAV_RALLY_POINT, positions as the mission's; a return goes to the
  nearest of them and home.
- Fence and rally downloads return the items as they were uploaded.

:class:`MissionServer` is pure: the link's ``send(msg, addr)``, the flight core (commander and
navigation) and simulated time are all it knows.
"""

from __future__ import annotations

import math
from typing import Callable

from autopilot.geofence import FenceShape
from autopilot.mavlink.dialect import mavlink
from autopilot.modes import LAND_ITEM, TAKEOFF_ITEM, WAYPOINT, Severity, Waypoint
from autopilot.modes.base import NOOP_ITEM, RTL_ITEM, SPEED_ITEM

M = mavlink
MISSION, FENCE, RALLY = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
_GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_ITEM_KINDS = {M.MAV_CMD_NAV_WAYPOINT: WAYPOINT, M.MAV_CMD_NAV_TAKEOFF: TAKEOFF_ITEM, M.MAV_CMD_NAV_LAND: LAND_ITEM,
               M.MAV_CMD_NAV_RETURN_TO_LAUNCH: RTL_ITEM, M.MAV_CMD_DO_CHANGE_SPEED: SPEED_ITEM}
_KIND_CMDS = {v: k for k, v in _ITEM_KINDS.items()}
#: mission commands accepted and kept but with nothing to do on this vehicle (gimbal, camera),
#: as MAVSDK's mission plugin may send them beside each waypoint
_NOOP_CMDS = frozenset((M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_DO_DIGICAM_CONTROL,
                        M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
                        M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE, M.MAV_CMD_SET_CAMERA_MODE,
                        M.MAV_CMD_SET_CAMERA_ZOOM, M.MAV_CMD_SET_CAMERA_FOCUS))
_POLYGONS = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLES = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}
MISSION_RETRY_S = 0.5          # simulation seconds before an item is requested again
MISSION_RETRIES = 30          # a request lost on a lossy link is asked again: 15 s in all (PX4: 5 s)
MAX_ITEMS = 1000


class MissionServer:
    """The three lists' transfers (module docstring). ``fs``: the flight core (its commander and
    navigation); ``send(msg, addr)``."""

    def __init__(self, fs, mav, send: Callable):
        self.fs = fs
        self.mav = mav
        self._to = send
        self._upload: dict | None = None           # the upload in progress (one at a time, as PX4)
        self._uploaded: tuple | None = None        # (addr, type, count, result) of the last one completed
        self.stored = {FENCE: [], RALLY: []}       #: the fence and rally items as uploaded (downloads)

    def _say(self, text: str) -> None:
        self.fs.commander.say(Severity.WARNING, text)

    def _ack(self, m, addr, result: int, mission_type: int) -> None:
        self._to(self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), result, mission_type), addr)

    # -- upload --------------------------------------------------------------------------------------
    def count(self, t: float, m, addr) -> None:
        kind = int(getattr(m, "mission_type", MISSION))
        if kind not in _NAMES:
            self._ack(m, addr, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        if m.count == 0:
            self._ack(m, addr, self._replace(t, kind, [], []), kind)
            return
        if m.count > MAX_ITEMS:
            self._ack(m, addr, M.MAV_MISSION_NO_SPACE, kind)
            return
        u = self._upload
        if u is not None and u["addr"] == addr and u["type"] == kind and len(u["items"]) == m.count:
            # a repeated count (our request was lost, or a late duplicate): the transfer goes on,
            # asking for the item it needs (restarting it would confuse the sender)
            self._request_item()
            return
        self._upload = {"addr": addr, "sys": m.get_srcSystem(), "comp": m.get_srcComponent(), "type": kind,
                        "items": [None] * m.count, "raw": [None] * m.count, "next": 0, "t": t, "tries": 0}
        self._request_item()

    def _request_item(self) -> None:
        u = self._upload
        self._to(self.mav.mission_request_int_encode(u["sys"], u["comp"], u["next"], u["type"]), u["addr"])

    def retry(self, t: float) -> None:
        """Ask again for the item an upload waits for, on simulated time; give up after the retries."""
        u = self._upload
        if u is None or t - u["t"] < MISSION_RETRY_S:
            return
        if u["tries"] >= MISSION_RETRIES:
            self._to(self.mav.mission_ack_encode(u["sys"], u["comp"], M.MAV_MISSION_OPERATION_CANCELLED, u["type"]),
                     u["addr"])
            self._say(f"{_NAMES[u['type']]} upload timed out")
            self._upload = None
            return
        u["tries"] += 1
        u["t"] = t
        self._request_item()

    def item(self, t: float, m, addr) -> None:
        kind = int(getattr(m, "mission_type", MISSION))
        u = self._upload
        done = self._uploaded
        if u is None and done is not None and done[:2] == (addr, kind) and m.seq == done[2] - 1:
            self._ack(m, addr, done[3], kind)        # the last item again: our ACK was lost, say it again
            return
        if u is None or addr != u["addr"] or kind != u["type"] or m.seq != u["next"]:
            return                                   # a stray or repeated item: the request stands
        item = self._decode(m, kind)
        if isinstance(item, int):                    # a MAV_MISSION_RESULT error
            self._ack(m, addr, item, kind)
            self._upload = None
            return
        u["items"][m.seq] = item
        u["raw"][m.seq] = _raw(m)
        u["next"] += 1
        u["t"], u["tries"] = t, 0
        if u["next"] < len(u["items"]):
            self._request_item()
            return
        self._upload = None
        result = self._replace(t, kind, u["items"], u["raw"])
        self._uploaded = (addr, kind, len(u["items"]), result)
        self._ack(m, addr, result, kind)
        if result == M.MAV_MISSION_ACCEPTED:
            what = {MISSION: "mission of {} items", FENCE: "fence of {} items", RALLY: "{} rally points"}[kind]
            self.fs.commander.say(Severity.INFO, what.format(len(u["items"])) + " uploaded")

    def _replace(self, t: float, kind: int, items: list, raw: list) -> int:
        """The new list of ``kind`` in place (a MAV_MISSION_RESULT)."""
        com = self.fs.commander
        if kind == MISSION:
            return M.MAV_MISSION_ACCEPTED if com.set_mission(t, items).ok else M.MAV_MISSION_DENIED
        if kind == RALLY:
            com.set_rally(items)
            self.stored[RALLY] = list(raw)
            return M.MAV_MISSION_ACCEPTED
        shapes = _fence_shapes(items)
        if isinstance(shapes, str):
            self._say(f"fence refused: {shapes}")
            return M.MAV_MISSION_INVALID
        if not com.set_fence(shapes).ok:
            return M.MAV_MISSION_DENIED
        self.stored[FENCE] = list(raw)
        return M.MAV_MISSION_ACCEPTED

    def _position(self, m) -> tuple[float, float, float] | int:
        """An item's NED position (m), or a MAV_MISSION_RESULT error (said in a STATUSTEXT)."""
        if m.frame == M.MAV_FRAME_LOCAL_NED:
            return (m.x * 1e-4, m.y * 1e-4, float(m.z))
        if m.frame not in _GLOBAL_FRAMES:
            self._say(f"mission item {m.seq}: frame {m.frame} unsupported")
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        nav = self.fs.nav
        if nav.origin is None:
            self._say(f"mission item {m.seq}: no global position yet")
            return M.MAV_MISSION_DENIED
        ned = nav.to_local(m.x, m.y, 0)
        home = self.fs.commander.home
        home_d = 0.0 if home is None else float(home[2])
        d = home_d - float(m.z) if m.frame in _RELATIVE_FRAMES else nav.origin[2] - float(m.z)
        return (float(ned[0]), float(ned[1]), d)

    def _decode(self, m, kind: int):
        """A mission item as a Waypoint, a fence item as (command, param1, north, east), a rally
        point as its NED position; or a MAV_MISSION_RESULT error."""
        if kind == MISSION:
            if m.command in _NOOP_CMDS:
                return Waypoint(NOOP_ITEM, (0.0, 0.0, 0.0), None, float(m.command))
            mk = _ITEM_KINDS.get(m.command)
            if mk == SPEED_ITEM:
                return Waypoint(SPEED_ITEM, (0.0, 0.0, 0.0), None, float(m.param2))
            if mk == RTL_ITEM:
                return Waypoint(RTL_ITEM, (0.0, 0.0, 0.0))
        elif kind == FENCE and m.command not in _POLYGONS and m.command not in _CIRCLES:
            mk = None
        elif kind == RALLY and m.command != M.MAV_CMD_NAV_RALLY_POINT:
            mk = None
        else:
            mk = kind
        if mk is None:
            self._say(f"{_NAMES[kind]} item {m.seq}: command {m.command} unsupported")
            return M.MAV_MISSION_UNSUPPORTED
        pos = self._position(m)
        if isinstance(pos, int):
            return pos
        if not all(math.isfinite(v) for v in pos):
            return M.MAV_MISSION_INVALID
        if kind == FENCE:
            return (int(m.command), float(m.param1), pos[0], pos[1])
        if kind == RALLY:
            return pos
        yaw = None if not math.isfinite(m.param4) else math.radians(m.param4)
        return Waypoint(mk, pos, yaw)

    # -- download, clear -----------------------------------------------------------------------------
    def request_list(self, t: float, m, addr) -> None:
        kind = int(getattr(m, "mission_type", MISSION))
        if kind not in _NAMES:
            self._ack(m, addr, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        n = len(self.fs.commander.mission) if kind == MISSION else len(self.stored[kind])
        self._to(self.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), n, kind), addr)

    def request_item(self, t: float, m, addr) -> None:
        kind = int(getattr(m, "mission_type", MISSION))
        if kind not in _NAMES:
            self._ack(m, addr, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        items = self.fs.commander.mission if kind == MISSION else self.stored[kind]
        if not 0 <= m.seq < len(items):
            self._ack(m, addr, M.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        ts, tc = m.get_srcSystem(), m.get_srcComponent()
        if kind != MISSION:
            frame, cmd, p1, p2, p3, p4, x, y, z = items[m.seq]
            self._to(self.mav.mission_item_int_encode(ts, tc, m.seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, kind),
                     addr)
            return
        w = items[m.seq]
        yaw = math.nan if w.yaw is None else math.degrees(w.yaw)
        cmd = int(w.value) if w.kind == NOOP_ITEM else _KIND_CMDS[w.kind]
        p2 = float(w.value) if w.kind == SPEED_ITEM else 0.0
        self._to(self.mav.mission_item_int_encode(
            ts, tc, m.seq, M.MAV_FRAME_LOCAL_NED, cmd, int(m.seq == self.fs.commander.mission_seq), 1, 0.0, p2, 0.0,
            yaw, int(round(w.position[0] * 1e4)), int(round(w.position[1] * 1e4)), w.position[2]), addr)

    def clear_all(self, t: float, m, addr) -> None:
        kind = int(getattr(m, "mission_type", MISSION))
        if kind not in _NAMES and kind != M.MAV_MISSION_TYPE_ALL:
            self._ack(m, addr, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        results = [self._replace(t, k, [], []) for k in ((MISSION, FENCE, RALLY) if kind not in _NAMES else (kind,))]
        bad = [r for r in results if r != M.MAV_MISSION_ACCEPTED]
        self._ack(m, addr, bad[0] if bad else M.MAV_MISSION_ACCEPTED, kind)


def _raw(m) -> tuple:
    """The fields of a MISSION_ITEM_INT a download returns."""
    return (int(m.frame), int(m.command), float(m.param1), float(m.param2), float(m.param3), float(m.param4),
            int(m.x), int(m.y), float(m.z))


def _fence_shapes(items) -> list[FenceShape] | str:
    """The fence's shapes from its decoded items (command, param1, north, east), or why they are
    not a fence."""
    shapes, k = [], 0
    while k < len(items):
        cmd, p1, n, e = items[k]
        if cmd in _CIRCLES:
            if not (math.isfinite(p1) and p1 >= 0):
                return f"item {k}: a circle's radius (param1) must be 0 or more, got {p1:g}"
            shapes.append(FenceShape(_CIRCLES[cmd], center=(n, e), radius=p1))
            k += 1
            continue
        count = int(p1) if math.isfinite(p1) else 0
        if count < 3 or k + count > len(items):
            return f"item {k}: a polygon of {count} vertices (param1; at least 3, within the {len(items)} items)"
        vertices = items[k:k + count]
        if any(v[0] != cmd or int(v[1]) != count for v in vertices):
            return f"items {k}..{k + count - 1}: the polygon's vertices disagree on its kind or count"
        shapes.append(FenceShape(_POLYGONS[cmd], vertices=tuple((v[2], v[3]) for v in vertices)))
        k += count
    return shapes
