"""PX4's events protocol (libevents over MAVLink) and its health-and-arming-check report.

The protocol (<https://mavlink.io/en/services/events.html>): each EVENT (410) carries an id (the
component id in the top byte, a 24-bit sub id), a sequence number (16 bits, wrapping), the time,
the log levels (external in the low nibble, internal in the high one) and up to 40 bytes of
arguments, packed little-endian in the order the metadata declares them. The vehicle says the
sequence of its latest event in CURRENT_EVENT_SEQUENCE (411, here at 1 Hz); a receiver that sees
a gap asks for the missing ones with REQUEST_EVENT (412, first to last) and gets each again from
:data:`HISTORY` kept events, or RESPONSE_EVENT_ERROR (413, reason UNAVAILABLE, with the oldest
sequence still kept). Events go to every ground station (destination 0).

What an event means is in the events metadata (:func:`events_metadata`, libevents' JSON schema,
served over MAVLink FTP at :data:`EVENTS_PATH` and listed in the general component metadata as
type 4, ``autopilot.mavlink.metadata``): this vehicle's namespace ``tiltsitl`` as component 1,
its enums (``health_component_t``: the health components of ``autopilot.modes.checks`` from bit
1; ``navigation_mode_group_t``: its mode groups), the custom modes of each group
(``navigation_mode_groups``) and three event groups:

- ``arming_check``: the summary (type ``summary``: chunk 0, the components with an error, with a
  warning, the groups that can arm, that can run) and one event per check of
  ``autopilot.modes.checks.CHECKS`` (the groups it affects, its health component's bit index);
- ``health``: the summary (chunk 0, components present, in error, with a warning).

A report is the arming summary, the failing checks, the health summary, in that order (the order
libevents' HealthAndArmingChecks parser expects: MAVSDK's ``events`` plugin and QGroundControl's
arming-check list read it). It is sent when it changes (looked at every :data:`LOOK_S` of
simulation time), when MAV_CMD_RUN_PREARM_CHECKS asks (MAVSDK asks once it has the metadata) and
every :data:`REFRESH_S` while disarmed. The checks are the commander's (``Commander.checks``): the
same ones that refuse an arm or a mode.

Event ids are ``1 << 24 | crc32(name) & 0xFFFFFF``: stable across versions for the same name.
"""

from __future__ import annotations

import struct
import zlib
from collections import deque

from autopilot.mavlink import px4
from autopilot.modes.base import TRAITS, Mode
from autopilot.modes.checks import CHECKS, HEALTH_COMPONENTS, MODE_GROUPS, component_label, group_of, refusal

EVENTS_PATH = "/etc/extras/all_events.json"
NAMESPACE = "tiltsitl"
COMPONENT = 1                         #: the autopilot's component id: the top byte of every event id
HISTORY = 64                          #: events kept for REQUEST_EVENT
LOOK_S = 0.5                          #: s of simulation time between two looks at the checks
REFRESH_S = 10.0                      #: s between two reports while disarmed, unchanged
ERROR_REASON_UNAVAILABLE = 0          #: MAV_EVENT_ERROR_REASON_UNAVAILABLE
LOG_PROTOCOL = 0x88                   #: the summaries' log levels (libevents' "protocol", internal and external)
LOG_ERROR, LOG_WARNING = 0x33, 0x44
ARMING_SUMMARY, HEALTH_SUMMARY = "arming_check_summary", "health_summary"


def event_id(name: str) -> int:
    """The id of the event ``name`` (module docstring)."""
    return (COMPONENT << 24) | (zlib.crc32(name.encode("ascii")) & 0xFFFFFF)


def component_bit(name: str) -> int:
    """The bit (index) of a health component in ``health_component_t`` (0 is ``none``)."""
    return 0 if name == "none" else HEALTH_COMPONENTS.index(name) + 1


def _mask(names, bit) -> int:
    m = 0
    for n in names:
        m |= 1 << bit(n)
    return m


def _group_modes() -> dict[str, list[int]]:
    out: dict[str, list[int]] = {g: [] for g in MODE_GROUPS}
    for mode in Mode:
        custom = px4.custom_mode_of(mode)
        if custom not in out[group_of(mode)]:
            out[group_of(mode)].append(custom)
    return out


def _event(name: str, message: str, args, description: str = "", kind: str | None = None) -> tuple[str, dict]:
    e = {"name": name, "message": message, "arguments": [{"type": t, "name": n} for t, n in args]}
    if description:
        e["description"] = description
    if kind:
        e["type"] = kind
    return str(event_id(name) & 0xFFFFFF), e


def events_metadata() -> dict:
    """The events metadata of this vehicle (libevents' JSON schema; module docstring)."""
    enums = {
        "health_component_t": {"type": "uint32_t", "is_bitfield": True, "description": "Health components",
                               "entries": {"1": {"name": "none", "description": "None"}, **{
                                   str(1 << component_bit(c)): {"name": c, "description": component_label(c)}
                                   for c in HEALTH_COMPONENTS}}},
        "navigation_mode_group_t": {"type": "uint32_t", "is_bitfield": True,
                                    "description": "Flight mode groups: the modes of a group share their checks",
                                    "entries": {str(1 << k): {"name": g, "description": f"{g} modes"}
                                                for k, g in enumerate(MODE_GROUPS)}}}
    check_args = [("navigation_mode_group_t", "modes"), ("uint8_t", "health_component_index")]
    arming = dict([_event(ARMING_SUMMARY, "Arming check summary", [
        ("uint8_t", "chunk_idx"), ("health_component_t", "error"), ("health_component_t", "warning"),
        ("navigation_mode_group_t", "can_arm"), ("navigation_mode_group_t", "can_run")], kind="summary")]
        + [_event("check_" + k.name, k.message, check_args, k.description) for k in CHECKS.values()])
    health = dict([_event(HEALTH_SUMMARY, "Health report summary", [
        ("uint8_t", "chunk_idx"), ("health_component_t", "is_present"), ("health_component_t", "error"),
        ("health_component_t", "warning")], kind="summary")])
    groups = _group_modes()
    component = {"namespace": NAMESPACE, "enums": enums,
                 "event_groups": {"arming_check": {"events": arming}, "health": {"events": health}},
                 "supported_protocols": ["health_and_arming_check"],
                 "navigation_mode_groups": {"groups": {str(k): groups[g] for k, g in enumerate(MODE_GROUPS)}}}
    return {"version": 2, "components": {str(COMPONENT): component}}


def health_report(fs, t: float) -> tuple:
    """The report of flight core ``fs`` at ``t``: (failing checks, present, error, warning
    component masks, can_arm and can_run group masks) - a tuple, so that a change shows."""
    com = fs.commander
    checks = com.checks(t, fs.state)
    nav = fs.nav
    present = {"gyro", "accel", "magnetometer", "absolute_pressure", "local_position_estimate", "motors_escs",
               "system"}
    warning: set[str] = set()
    error: set[str] = set()
    if nav.has_gps:
        present |= {"gps", "global_position_estimate"}
        if not nav.healthy(t):
            error.add("gps")                           # no good fix: the receiver (or the sky) failed
    if fs.battery is not None:
        present.add("battery")
    if com.sticks_fresh(t):
        present.add("remote_control")
    if fs.state is None:
        error.add("local_position_estimate")
    if com.battery_level >= 1:
        warning.add("battery")
    groups = _mask([g for g in MODE_GROUPS if refusal(checks, g) is None], MODE_GROUPS.index)
    return (tuple(checks), _mask(present, component_bit), _mask(error, component_bit),
            _mask(warning, component_bit), groups, groups)


def _checks_masks(checks) -> tuple[int, int]:
    named = [c for c in checks if c.kind.component != "none"]
    err = _mask({c.kind.component for c in named if c.kind.error}, component_bit)
    warn = _mask({c.kind.component for c in named if not c.kind.error}, component_bit)
    return err, warn


class EventServer:
    """The sending side of the events protocol for one vehicle (module docstring)."""

    def __init__(self, mav, broadcast, to):
        self.mav = mav
        self._broadcast = broadcast
        self._to = to
        self._seq = 0                                  # the next event's sequence
        self._history: deque = deque(maxlen=HISTORY)   # (sequence, message)
        self._report = None                            # the last report sent
        self._sent_t: float | None = None
        self._look_t: float | None = None
        self.asked = False                             #: MAV_CMD_RUN_PREARM_CHECKS came: report at once

    def current_sequence(self, t_us: int = 0):
        """CURRENT_EVENT_SEQUENCE: the latest event's sequence (65535 before the first)."""
        return self.mav.current_event_sequence_encode((self._seq - 1) & 0xFFFF, 0)

    def emit(self, t_us: int, name: str, args: bytes, log_levels: int) -> None:
        """Send the event ``name`` with packed ``args`` (at most 40 bytes) to every ground station."""
        if len(args) > 40:
            raise ValueError(f"event {name}: {len(args)} bytes of arguments, at most 40")
        msg = self.mav.event_encode(0, 0, event_id(name), (max(t_us, 0) // 1000) & 0xFFFFFFFF, self._seq,
                                    log_levels, list(args.ljust(40, b"\x00")))
        self._history.append((self._seq, msg))
        self._seq = (self._seq + 1) & 0xFFFF
        self._broadcast(msg)

    def update(self, t_us: int, fs) -> None:
        """Look at the checks every :data:`LOOK_S`; report on a change, a request or the refresh."""
        t = t_us * 1e-6
        if not self.asked and self._look_t is not None and t - self._look_t < LOOK_S:
            return
        self._look_t = t
        report = health_report(fs, t)
        stale = (self._sent_t is None or t - self._sent_t >= REFRESH_S) and not TRAITS[fs.commander.mode].flying
        if self.asked or report != self._report or stale:
            self.asked = False
            self._send_report(t_us, report)

    def _send_report(self, t_us: int, report) -> None:
        checks, present, error, warning, can_arm, can_run = report
        c_err, c_warn = _checks_masks(checks)
        self.emit(t_us, ARMING_SUMMARY, struct.pack("<BIIII", 0, c_err, c_warn, can_arm, can_run), LOG_PROTOCOL)
        for c in checks:
            modes = _mask(c.groups, MODE_GROUPS.index)
            self.emit(t_us, "check_" + c.kind.name, struct.pack("<IB", modes, component_bit(c.kind.component)),
                      LOG_ERROR if c.kind.error else LOG_WARNING)
        self.emit(t_us, HEALTH_SUMMARY, struct.pack("<BIII", 0, present, error, warning), LOG_PROTOCOL)
        self._report = report
        self._sent_t = t_us * 1e-6

    def on_request(self, m, addr) -> None:
        """REQUEST_EVENT: each kept event from first to last again, else RESPONSE_EVENT_ERROR."""
        kept = dict(self._history)
        n = (m.last_sequence - m.first_sequence) & 0xFFFF
        for k in range(min(n, HISTORY) + 1):
            seq = (m.first_sequence + k) & 0xFFFF
            msg = kept.get(seq)
            if msg is None:
                oldest = self._history[0][0] if self._history else self._seq
                self._to(self.mav.response_event_error_encode(m.get_srcSystem(), m.get_srcComponent(), seq,
                                                              oldest, ERROR_REASON_UNAVAILABLE), addr)
                return
            self._to(msg, addr)
