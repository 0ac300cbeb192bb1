"""``MISSION``: fly the uploaded waypoints (position + yaw, ``Waypoint``) one after the other,
each reached by a rest-to-rest transition at ``goto_speed``; a waypoint is reached when the
transition is over and the vehicle is within ``acceptance_radius_m``; a take-off item climbs
first (from the ground), a land item lands; after the last waypoint -> ``HOLD``. Reached items
are queued in ``events`` (MISSION_ITEM_REACHED, then MISSION_CURRENT of the next): the waypoint
reached and every command item (DO_CHANGE_SPEED, ...) passed on the way to the next one, in
order, once each, in the step that passes them; a return item as it is taken, a final land item
when the landing is over (so that a mission ending in RTL or LAND is reported reached to its
last item, as PX4 reports it and MAVSDK's mission progress counts it: ``total / total``).

The mission itself (``Commander.mission``, ``mission_seq``, ``events``) is the commander's: it
outlives the mode.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.messages import VehicleState
from autopilot.modes.base import (
    ITEM_KINDS,
    LAND_ITEM,
    NAV_KINDS,
    RTL_ITEM,
    SPEED_ITEM,
    TAKEOFF_ITEM,
    WAYPOINT,
    FlightMode,
    Mode,
    ModeOutput,
    Outcome,
    Result,
    Severity,
)
from autopilot.modes.plans import transition
from autopilot.rotation import euler_to_rot, rot_to_euler


class ModeMission(FlightMode):
    def __init__(self, commander):
        super().__init__(commander)
        self.speed: float | None = None          #: the last speed item's m/s (None: MPC_XY_CRUISE)
        self.climb_first = False                 #: started on the ground at a waypoint: climbing first

    def upload(self, t: float, items) -> Result:
        """Replace the mission (an upload or a clear); a mission being flown stops (HOLD)."""
        com = self.com
        items = tuple(items)
        for k, w in enumerate(items):
            if w.kind not in ITEM_KINDS:
                return com._deny(Outcome.DENIED, f"mission item {k}: unknown kind {w.kind!r}")
            if not all(math.isfinite(v) for v in w.position) or (w.yaw is not None and not math.isfinite(w.yaw)):
                return com._deny(Outcome.DENIED, f"mission item {k}: non-finite value")
            if w.kind == WAYPOINT and w.position[2] > (0.0 if com.home is None else float(com.home[2])):
                return com._deny(Outcome.DENIED, f"mission item {k}: below the ground")
            if w.kind == SPEED_ITEM and not (w.value is not None and 0.1 <= w.value <= 10.0):
                return com._deny(Outcome.DENIED, f"mission item {k}: speed {w.value} m/s not in [0.1, 10]")
        if com.mode is Mode.MISSION:
            com._enter(Mode.HOLD, t, com._state)
            com.say(Severity.WARNING, "mission replaced: holding")
        com.mission = items
        com.mission_seq = 0
        com.mission_started = com.mission_finished = False
        return Result(Outcome.ACCEPTED)

    def start(self, t: float) -> Result:
        """Fly the mission from its first item (in the air: from its first item after the take-offs)."""
        com = self.com
        if not com.mission:
            return com._deny(Outcome.DENIED, "mission denied: no mission uploaded")
        if not com.armed:
            return com._deny(Outcome.DENIED, "mission denied: not armed")
        if com.mode is Mode.FAILSAFE:
            return com._deny(Outcome.DENIED, "mission denied: failsafe active")
        self.speed = None
        seq = self._skip_commands(0)
        if seq == len(com.mission):
            return com._deny(Outcome.DENIED, "mission denied: nothing to fly")
        self.climb_first = False
        if com.mode is Mode.IDLE:
            if com.mission[seq].kind not in (TAKEOFF_ITEM, WAYPOINT):
                return com._deny(Outcome.DENIED, "mission denied: on the ground, the first item must be a take-off "
                                                 "or a waypoint")
            # PX4: a mission started on the ground without a take-off item climbs first, straight
            # up to the first waypoint's altitude (at least MIS_TAKEOFF_ALT), then flies to it
            self.climb_first = com.mission[seq].kind == WAYPOINT
        else:
            while seq < len(com.mission) and com.mission[seq].kind == TAKEOFF_ITEM:
                seq = self._skip_commands(seq + 1)     # already flying: skip the take-off items
            if seq == len(com.mission):
                return com._deny(Outcome.DENIED, "mission denied: nothing to fly")
        com.mission_seq = seq
        com.mission_started, com.mission_finished = True, False
        if com.mission[seq].kind == RTL_ITEM:
            self._return(t, com._state)
            return Result(Outcome.ACCEPTED)
        if com.mission[seq].kind == LAND_ITEM:          # in the air, the first item to fly lands
            com._enter(Mode.LAND, t, com._state)
            com.say(Severity.INFO, f"mission: item {seq}, landing")
            return Result(Outcome.ACCEPTED)
        com._enter(Mode.MISSION, t, com._state, plan=self._item_plan(t, seq))
        com.say(Severity.INFO, f"mission: item {seq}")
        return Result(Outcome.ACCEPTED)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        self._advance(t, state)
        if self.com.mode is not Mode.MISSION:
            return None
        return super().update(t, state)

    def _item_plan(self, t: float, seq: int):
        com = self.com
        w = com.mission[seq]
        c = com.cfg
        p0, r0 = self.start_pose(com._state)
        if self.climb_first:
            z = min(float(w.position[2]), float(com.home[2]) - c.takeoff_alt_m)
            r = euler_to_rot(0.0, 0.0, float(rot_to_euler(r0)[2]))
            return transition(t, p0, r, (float(p0[0]), float(p0[1]), z), r, c.takeoff_speed, c.goto_rate,
                              c.min_transition_s)
        yaw = float(rot_to_euler(r0)[2]) if w.yaw is None else w.yaw
        r1 = euler_to_rot(0.0, 0.0, yaw)
        if w.kind == TAKEOFF_ITEM:
            target = (float(p0[0]), float(p0[1]), float(com.home[2]) - abs(w.position[2]))
            return transition(t, p0, r1, target, r1, c.takeoff_speed, c.goto_rate, c.min_transition_s)
        if w.kind == LAND_ITEM:
            return None
        speed = c.goto_speed if self.speed is None else self.speed
        return transition(t, p0, r0, w.position, r1, speed, c.goto_rate, c.min_transition_s)

    def _skip_commands(self, seq: int) -> int:
        """The first item from ``seq`` that flies somewhere; the speed items on the way apply."""
        mission = self.com.mission
        while seq < len(mission) and mission[seq].kind not in NAV_KINDS:
            if mission[seq].kind == SPEED_ITEM:
                self.speed = float(mission[seq].value)
            seq += 1
        return seq

    def _return(self, t: float, state) -> None:
        """A return-to-launch item: reached as it is taken (PX4's), the mission is over, the
        vehicle returns (``RTL``)."""
        com = self.com
        com.events.append(("item_reached", com.mission_seq, com.mission_seq))
        com.mission_finished = True
        com._enter(Mode.RTL, t, state)
        com.say(Severity.INFO, "mission complete: returning")

    def _advance(self, t: float, state: VehicleState) -> None:
        """The current item reached: report it and go on to the next (or HOLD, or LAND)."""
        com = self.com
        if t < self.plan_end:
            return
        target = self.plan(t).position
        if float(np.linalg.norm(np.asarray(state.position) - target)) > com.cfg.acceptance_radius_m:
            return
        if self.climb_first:                  # the climb is over: now to the first waypoint
            com._last_sp = self.plan(t)
            self.climb_first = False
            com._enter(Mode.MISSION, t, state, plan=self._item_plan(t, com.mission_seq))
            return
        com._last_sp = self.plan(t)
        nxt = self._skip_commands(com.mission_seq + 1)
        last = len(com.mission) - 1
        for seq in range(com.mission_seq, min(nxt, last + 1)):
            # the item reached and each command item passed on the way to the next one: all in this
            # step, each announced once, in order, each the current item before it is reached
            com.events.append(("item_reached", seq, min(seq + 1, last)))
        if nxt == len(com.mission):
            com.mission_finished = True
            com._enter(Mode.HOLD, t, state)
            com.say(Severity.INFO, "mission complete: holding")
            return
        com.mission_seq = nxt
        if com.mission[nxt].kind == RTL_ITEM:
            self._return(t, state)
            return
        if com.mission[nxt].kind == LAND_ITEM:
            com._enter(Mode.LAND, t, state)
            com.say(Severity.INFO, f"mission: item {nxt}, landing")
            return
        com._enter(Mode.MISSION, t, state, plan=self._item_plan(t, nxt))
        com.say(Severity.INFO, f"mission: item {nxt}")
