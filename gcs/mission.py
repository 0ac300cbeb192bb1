"""The mission microservice: upload, download, clear (the mission, the fence, the rally points:
MAV_MISSION_TYPE_MISSION / _FENCE / _RALLY), start.

Items are :class:`gcs.plans.RawItem` on the wire (MISSION_ITEM_INT: in a global frame x / y =
degrees * 1e7, in MAV_FRAME_LOCAL_NED metres * 1e4; z metres); this client's own waypoints
(:class:`Waypoint`, local NED, param4 yaw in degrees, NaN: keep the heading) are items in
MAV_FRAME_LOCAL_NED.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.mavlink.dialect import mavlink
from gcs.commands import Commands
from gcs.plans import GLOBAL_FRAMES, RawItem
from gcs.link import GCS_SYSTEM, RESEND_PERIODS, RETRIES, BadInput, VehicleError, VehicleTimeout, enum_name, finite

#: mission item kinds and their MAV_CMD
MISSION_KINDS = {"waypoint": mavlink.MAV_CMD_NAV_WAYPOINT, "takeoff": mavlink.MAV_CMD_NAV_TAKEOFF,
                 "land": mavlink.MAV_CMD_NAV_LAND}
_KIND_OF = {v: k for k, v in MISSION_KINDS.items()}
_MISSION = mavlink.MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class Waypoint:
    """A mission item in local NED (m); ``yaw`` in rad, None = keep the heading; ``kind``
    waypoint (NAV_WAYPOINT), takeoff (NAV_TAKEOFF: to -d above home) or land (NAV_LAND)."""

    n: float
    e: float
    d: float
    yaw: float | None = None
    kind: str = "waypoint"


def _checked_items(items: Sequence[Waypoint]) -> list[Waypoint]:
    """The waypoints with finite, in-range coordinates and known kinds, else :class:`BadInput`."""
    wps = [Waypoint(finite("north", w.n, -2e5, 2e5), finite("east", w.e, -2e5, 2e5),
                    finite("down", w.d, -1e4, 1e4), None if w.yaw is None else finite("yaw", w.yaw), w.kind)
           for w in items]
    for k, w in enumerate(wps):
        if w.kind not in MISSION_KINDS:
            raise BadInput(f"mission item {k}: kind must be one of {', '.join(MISSION_KINDS)}, got {w.kind!r}")
    if len(wps) > 65535:
        raise BadInput("at most 65535 mission items")
    return wps


def local_item(w: Waypoint) -> RawItem:
    """A waypoint as the item on the wire (MAV_FRAME_LOCAL_NED, param4 yaw in degrees)."""
    yaw_deg = math.nan if w.yaw is None else math.degrees(w.yaw)
    return RawItem(MISSION_KINDS[w.kind], mavlink.MAV_FRAME_LOCAL_NED, (0.0, 0.0, 0.0, yaw_deg), w.n, w.e, w.d)


#: what each mission type is called in a message
_TYPE_NAME = {mavlink.MAV_MISSION_TYPE_MISSION: "mission", mavlink.MAV_MISSION_TYPE_FENCE: "fence",
              mavlink.MAV_MISSION_TYPE_RALLY: "rally"}


class Mission(Commands):
    """A :class:`~gcs.commands.Commands` that uploads, downloads, clears and starts missions,
    fences and rally points."""

    def _mission_msg(self, types, timeout, cond=None, mission_type: int = _MISSION):
        def ok(m):
            return (getattr(m, "mission_type", 0) == mission_type
                    and m.target_system in (0, GCS_SYSTEM) and (cond is None or cond(m)))
        return self.recv(types, timeout, ok)

    def _send_item(self, seq: int, it: RawItem, mission_type: int) -> None:
        ts, tc = self._target()
        scale = 1e7 if it.frame in GLOBAL_FRAMES else 1e4
        self.mav.mission_item_int_send(ts, tc, seq, it.frame, it.command, int(seq == 0), int(it.autocontinue),
                                       *it.params, round(it.x * scale), round(it.y * scale), float(it.z),
                                       mission_type)

    def mission_upload(self, items: Sequence[Waypoint]) -> None:
        """Upload this client's waypoints (local NED) as the mission (:meth:`upload_items`)."""
        self.upload_items([local_item(w) for w in _checked_items(items)])

    def upload_items(self, wps: Sequence[RawItem], mission_type: int = _MISSION) -> None:
        """MISSION_COUNT, then answer every MISSION_REQUEST_INT (repeats included: the vehicle
        re-requests what it lost) until the MISSION_ACK. Lost messages are re-sent with back-off
        (:data:`~gcs.link.RESEND_PERIODS`): the count until the first request, the last item
        until the ACK (the vehicle acknowledges a repeated last item again). Once the last item has
        been sent, a silence is a lost ACK, whatever was asked since (a late or repeated request
        of an earlier item answered after it): the last item is sent again."""
        if len(wps) > 65535:
            raise BadInput("at most 65535 mission items")
        what = _TYPE_NAME.get(mission_type, "mission")
        ts, tc = self._target()
        n_texts = len(self.texts)
        self.mav.mission_count_send(ts, tc, len(wps), mission_type)
        sends = 1                             # of the count, then of the last item
        last = None                           # the seq last sent
        top = -1                              # the highest seq sent
        while True:
            if last is None or top == len(wps) - 1:
                wait = RESEND_PERIODS[min(sends - 1, RETRIES)]
            else:
                wait = self.timeout           # between items the vehicle drives (and re-requests)
            m = self._mission_msg(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], wait,
                                  mission_type=mission_type)
            if m is None:
                if last is not None and top < len(wps) - 1:
                    raise VehicleTimeout(f"{what} upload: the vehicle stopped asking for items after item {last}",
                                         self.texts[n_texts:])
                if sends > RETRIES:
                    sent = "MISSION_COUNT" if last is None else f"the last item ({len(wps) - 1})"
                    raise VehicleTimeout(f"{what} upload: no answer to {sent} after {sends} sends",
                                         self.texts[n_texts:])
                sends += 1
                if last is None:
                    self.mav.mission_count_send(ts, tc, len(wps), mission_type)
                else:
                    last = len(wps) - 1
                    self._send_item(last, wps[last], mission_type)
                continue
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"{what} upload rejected: {enum_name('MAV_MISSION_RESULT', m.type)}",
                                       self.texts[n_texts:])
                return
            if not 0 <= m.seq < len(wps):
                continue                      # the vehicle will fail the transfer and say so
            if m.seq != last:
                sends = 1
            last, top = m.seq, max(top, m.seq)
            self._send_item(m.seq, wps[m.seq], mission_type)

    def _download_item(self, seq: int, n_texts: int, mission_type: int) -> RawItem:
        """MISSION_REQUEST_INT item ``seq`` (re-asked with back-off)."""
        ts, tc = self._target()
        item = None
        for wait in RESEND_PERIODS:
            self.mav.mission_request_int_send(ts, tc, seq, mission_type)
            item = self._mission_msg(["MISSION_ITEM_INT", "MISSION_ACK"], wait,
                                     lambda m: m.get_type() == "MISSION_ACK" or m.seq == seq, mission_type)
            if item is not None:
                break
        what = _TYPE_NAME.get(mission_type, "mission")
        if item is None:
            raise VehicleTimeout(f"{what} download: item {seq} never arrived", self.texts[n_texts:])
        if item.get_type() == "MISSION_ACK":
            raise VehicleError(f"{what} download failed: {enum_name('MAV_MISSION_RESULT', item.type)}",
                               self.texts[n_texts:])
        scale = 1e-7 if item.frame in GLOBAL_FRAMES else 1e-4
        return RawItem(int(item.command), int(item.frame), (item.param1, item.param2, item.param3, item.param4),
                       item.x * scale, item.y * scale, float(item.z), bool(item.autocontinue))

    def download_items(self, mission_type: int = _MISSION) -> list[RawItem]:
        """MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT each item (re-asked
        with back-off), then MISSION_ACK."""
        ts, tc = self._target()
        n_texts = len(self.texts)
        count = None
        for wait in RESEND_PERIODS:
            self.mav.mission_request_list_send(ts, tc, mission_type)
            count = self._mission_msg(["MISSION_COUNT"], wait, mission_type=mission_type)
            if count is not None:
                break
        if count is None:
            raise VehicleTimeout(f"{_TYPE_NAME.get(mission_type, 'mission')} download: no MISSION_COUNT",
                                 self.texts[n_texts:])
        out = [self._download_item(seq, n_texts, mission_type) for seq in range(count.count)]
        self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        return out

    def mission_download(self) -> list[Waypoint]:
        """The mission as this client's waypoints (local NED waypoint, takeoff and land items;
        VehicleError for another item: a plan file keeps them, ``download_items``)."""
        out = []
        for seq, it in enumerate(self.download_items()):
            if it.frame != mavlink.MAV_FRAME_LOCAL_NED or it.command not in _KIND_OF:
                raise VehicleError(f"mission item {seq}: {enum_name('MAV_FRAME', it.frame)} "
                                   f"{enum_name('MAV_CMD', it.command)}: a CSV or JSON mission holds local NED "
                                   "waypoint, takeoff and land items only (download it as a .plan or .waypoints)")
            yaw = it.params[3]
            out.append(Waypoint(it.x, it.y, it.z, None if not math.isfinite(yaw) else math.radians(yaw),
                                _KIND_OF[it.command]))
        return out

    def home_position(self) -> tuple[float, float, float] | None:
        """The vehicle's home (lat, lon deg, alt m AMSL): the last HOME_POSITION, or one asked for
        (MAV_CMD_REQUEST_MESSAGE); None when the vehicle has none (no GNSS fix yet)."""
        if self.home is None:
            ts, tc = self._target()
            for wait in RESEND_PERIODS[:3]:
                self.mav.command_long_send(ts, tc, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                           mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
                if self.recv(["HOME_POSITION"], wait) is not None:
                    break
        h = self.home
        return None if h is None else (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3)

    def mission_clear(self, mission_type: int = _MISSION) -> None:
        ts, tc = self._target()
        n_texts = len(self.texts)
        what = _TYPE_NAME.get(mission_type, "mission")
        for wait in RESEND_PERIODS:
            self.mav.mission_clear_all_send(ts, tc, mission_type)
            ack = self._mission_msg(["MISSION_ACK"], wait, mission_type=mission_type)
            if ack is not None:
                if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"{what} clear rejected: {enum_name('MAV_MISSION_RESULT', ack.type)}",
                                       self.texts[n_texts:])
                return
        raise VehicleTimeout(f"{what} clear: no MISSION_ACK", self.texts[n_texts:])

    def mission_start(self, wait: bool = False, max_time: float | None = None) -> list[str]:
        """DO_SET_MODE AUTO.MISSION (4/4); with ``wait``, until MISSION_CURRENT says the
        mission is complete (``mission_state`` 5, as PX4 and MAVSDK read it) - a single lost
        MISSION_ITEM_REACHED does not hide the end: MISSION_CURRENT comes every second."""
        texts = self.set_mode("mission")
        if wait:
            seq = self._rx_seq

            def done():
                m = self.mission_current
                if self._hb_seq > seq and not self.armed:
                    raise VehicleError("mission: the vehicle disarmed", self.texts[-5:])
                return (m is not None and self._rx_seq > seq
                        and getattr(m, "mission_state", 0) == mavlink.MISSION_STATE_COMPLETE)
            self.mission_current = None
            self.wait_until(done, "mission", max_time)
        return texts
