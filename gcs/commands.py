"""Vehicle commands: COMMAND_LONG with its COMMAND_ACK, and the commands built on it.

COMMAND_LONG is answered by COMMAND_ACK matched on the command id; re-sent up to 6 times, the
waits growing from 0.5 s (MAVSDK's period) to 2 s (``gcs.link.RESEND_PERIODS``; ``confirmation``
incremented), then given up on with the command's name. MAV_RESULT_IN_PROGRESS waits on.
"""

from __future__ import annotations

import math
import time

from autopilot.mavlink.dialect import mavlink
from autopilot.mavlink.px4 import FORCE_DISARM
from gcs.link import (GCS_SYSTEM, MODES, RESEND_PERIODS, RETRIES, BadInput, Link, Rejected, VehicleError,
                      VehicleTimeout, enum_name, finite)


class Commands(Link):
    """A :class:`~gcs.link.Link` that sends commands: arm, disarm, take-off, land, modes."""

    def command(self, cmd: int, *params: float) -> tuple[int, list[str]]:
        """Send COMMAND_LONG ``cmd`` (up to 7 params, the rest 0) and wait for its COMMAND_ACK;
        re-sent up to 6 times with back-off (:data:`~gcs.link.RESEND_PERIODS`). Returns
        (MAV_RESULT, STATUSTEXTs received meanwhile and right after the ACK). :class:`VehicleTimeout` without an ACK."""
        if len(params) > 7:
            raise BadInput("COMMAND_LONG has 7 params")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        n_texts = len(self.texts)
        ts, tc = self._target()

        def is_ack(m):
            return m.command == cmd and m.target_system in (0, GCS_SYSTEM)
        ack = None
        for confirmation, wait in enumerate(RESEND_PERIODS):
            self.mav.command_long_send(ts, tc, cmd, min(confirmation, 255), *p)
            ack = self.recv(["COMMAND_ACK"], wait, is_ack)
            if ack is not None:
                break
        if ack is None:
            raise VehicleTimeout(f"no COMMAND_ACK for {enum_name('MAV_CMD', cmd)} after {RETRIES + 1} sends",
                                 self.texts[n_texts:])
        deadline = time.monotonic() + self.timeout
        while ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
            ack = self.recv(["COMMAND_ACK"], max(0.0, deadline - time.monotonic()), is_ack)
            if ack is None:
                raise VehicleTimeout(f"{enum_name('MAV_CMD', cmd)} still in progress after {self.timeout:g} s",
                                     self.texts[n_texts:])
        self._drain_texts()
        return ack.result, self.texts[n_texts:]

    def _checked(self, what: str, cmd: int, *params: float) -> list[str]:
        result, texts = self.command(cmd, *params)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise Rejected(what, result, texts)
        return texts

    def arm(self) -> list[str]:
        return self._checked("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self, force: bool = False) -> list[str]:
        return self._checked("disarm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM if force else 0)

    def takeoff(self, alt: float | None = None, wait: bool = True, max_time: float = 60.0) -> list[str]:
        """NAV_TAKEOFF to ``alt`` m above home (None: the vehicle's default). With ``wait``,
        until the vehicle reports HOLD (take-off complete) and, with ``alt``, is within 0.1 m
        of that altitude above where it took off."""
        if alt is not None:
            alt = finite("takeoff altitude", alt, 0.0, 1000.0)
        z0 = None
        if wait:
            self.wait_state()
            z0 = float(self.position[2])
        texts = self._checked("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                              math.nan if alt is None else alt)
        if wait:
            seq = self._rx_seq
            target = None if alt is None else z0 - alt

            def done():
                if self._hb_seq > seq and not self.armed:
                    raise VehicleError("take-off: the vehicle disarmed", self.texts[-5:])
                return (self._hb_seq > seq and self.mode == "hold"
                        and (target is None or abs(self.position[2] - target) <= 0.1))
            self.wait_until(done, "take-off", max_time)
        return texts

    def land(self, wait: bool = True, max_time: float = 120.0) -> list[str]:
        """NAV_LAND; with ``wait``, until the vehicle disarms (its land detector)."""
        texts = self._checked("land", mavlink.MAV_CMD_NAV_LAND)
        if wait:
            seq = self._rx_seq
            self.wait_until(lambda: self._hb_seq > seq and not self.armed, "landing", max_time)
        return texts

    def set_mode(self, name: str) -> list[str]:
        """DO_SET_MODE to one of :data:`gcs.link.MODES` (hold, takeoff, land, mission, offboard)."""
        if name not in MODES:
            raise BadInput(f"unknown mode {name!r}; modes: {', '.join(MODES)}")
        main, sub = MODES[name]
        return self._checked(f"mode {name}", mavlink.MAV_CMD_DO_SET_MODE,
                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
