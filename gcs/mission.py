"""The mission microservice (MAV_MISSION_TYPE_MISSION): upload, download, clear, start.

MISSION_ITEM_INT waypoints in MAV_FRAME_LOCAL_NED, x / y = metres * 1e4 (int), z metres,
param4 yaw in degrees (NaN: keep the heading).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.mavlink.dialect import mavlink
from gcs.commands import Commands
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


class Mission(Commands):
    """A :class:`~gcs.commands.Commands` that uploads, downloads, clears and starts missions."""

    def _mission_msg(self, types, timeout, cond=None):
        def ok(m):
            return (getattr(m, "mission_type", 0) == _MISSION
                    and m.target_system in (0, GCS_SYSTEM) and (cond is None or cond(m)))
        return self.recv(types, timeout, ok)

    def _send_item(self, seq: int, w: Waypoint) -> None:
        ts, tc = self._target()
        yaw_deg = math.nan if w.yaw is None else math.degrees(w.yaw)
        self.mav.mission_item_int_send(ts, tc, seq, mavlink.MAV_FRAME_LOCAL_NED, MISSION_KINDS[w.kind],
                                       int(seq == 0), 1, 0.0, 0.0, 0.0, yaw_deg,
                                       round(w.n * 1e4), round(w.e * 1e4), float(w.d), _MISSION)

    def mission_upload(self, items: Sequence[Waypoint]) -> None:
        """MISSION_COUNT, then answer every MISSION_REQUEST_INT (repeats included: the vehicle
        re-requests what it lost) until the MISSION_ACK. Lost messages are re-sent with back-off
        (:data:`~gcs.link.RESEND_PERIODS`): the count until the first request, the last item
        until the ACK (the vehicle acknowledges a repeated last item again). Once the last item has
        been sent, a silence is a lost ACK, whatever was asked since (a late or repeated request
        of an earlier item answered after it): the last item is sent again."""
        wps = _checked_items(items)
        ts, tc = self._target()
        n_texts = len(self.texts)
        self.mav.mission_count_send(ts, tc, len(wps), _MISSION)
        sends = 1                             # of the count, then of the last item
        last = None                           # the seq last sent
        top = -1                              # the highest seq sent
        while True:
            if last is None or top == len(wps) - 1:
                wait = RESEND_PERIODS[min(sends - 1, RETRIES)]
            else:
                wait = self.timeout           # between items the vehicle drives (and re-requests)
            m = self._mission_msg(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], wait)
            if m is None:
                if last is not None and top < len(wps) - 1:
                    raise VehicleTimeout(f"mission upload: the vehicle stopped asking for items after item {last}",
                                         self.texts[n_texts:])
                if sends > RETRIES:
                    what = "MISSION_COUNT" if last is None else f"the last item ({len(wps) - 1})"
                    raise VehicleTimeout(f"mission upload: no answer to {what} after {sends} sends",
                                         self.texts[n_texts:])
                sends += 1
                if last is None:
                    self.mav.mission_count_send(ts, tc, len(wps), _MISSION)
                else:
                    last = len(wps) - 1
                    self._send_item(last, wps[last])
                continue
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"mission upload rejected: {enum_name('MAV_MISSION_RESULT', m.type)}",
                                       self.texts[n_texts:])
                return
            if not 0 <= m.seq < len(wps):
                continue                      # the vehicle will fail the transfer and say so
            if m.seq != last:
                sends = 1
            last, top = m.seq, max(top, m.seq)
            self._send_item(m.seq, wps[m.seq])

    def _download_item(self, seq: int, n_texts: int) -> Waypoint:
        """MISSION_REQUEST_INT item ``seq`` (re-asked with back-off) as a :class:`Waypoint`."""
        ts, tc = self._target()
        item = None
        for wait in RESEND_PERIODS:
            self.mav.mission_request_int_send(ts, tc, seq, _MISSION)
            item = self._mission_msg(["MISSION_ITEM_INT", "MISSION_ACK"], wait,
                                     lambda m: m.get_type() == "MISSION_ACK" or m.seq == seq)
            if item is not None:
                break
        if item is None:
            raise VehicleTimeout(f"mission download: item {seq} never arrived", self.texts[n_texts:])
        if item.get_type() == "MISSION_ACK":
            raise VehicleError(f"mission download failed: {enum_name('MAV_MISSION_RESULT', item.type)}",
                               self.texts[n_texts:])
        if item.frame != mavlink.MAV_FRAME_LOCAL_NED or item.command not in _KIND_OF:
            self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_UNSUPPORTED, _MISSION)
            raise VehicleError(f"mission item {seq}: {enum_name('MAV_FRAME', item.frame)} "
                               f"{enum_name('MAV_CMD', item.command)}: this client reads local NED waypoint, "
                               "takeoff and land items only")
        return Waypoint(item.x * 1e-4, item.y * 1e-4, float(item.z),
                        None if not math.isfinite(item.param4) else math.radians(item.param4),
                        _KIND_OF[item.command])

    def mission_download(self) -> list[Waypoint]:
        """MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT each item (re-asked
        with back-off), then MISSION_ACK."""
        ts, tc = self._target()
        n_texts = len(self.texts)
        count = None
        for wait in RESEND_PERIODS:
            self.mav.mission_request_list_send(ts, tc, _MISSION)
            count = self._mission_msg(["MISSION_COUNT"], wait)
            if count is not None:
                break
        if count is None:
            raise VehicleTimeout("mission download: no MISSION_COUNT", self.texts[n_texts:])
        out = [self._download_item(seq, n_texts) for seq in range(count.count)]
        self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, _MISSION)
        return out

    def mission_clear(self) -> None:
        ts, tc = self._target()
        n_texts = len(self.texts)
        for wait in RESEND_PERIODS:
            self.mav.mission_clear_all_send(ts, tc, _MISSION)
            ack = self._mission_msg(["MISSION_ACK"], wait)
            if ack is not None:
                if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"mission clear rejected: {enum_name('MAV_MISSION_RESULT', ack.type)}",
                                       self.texts[n_texts:])
                return
        raise VehicleTimeout("mission clear: no MISSION_ACK", self.texts[n_texts:])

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
