#!/usr/bin/env python3
"""The health and arming checks, as QGroundControl's arming-check list shows them: MAVSDK-Python
4.x's ``events`` plugin (PX4's events protocol), then a GPS failure injected with the
``failure`` plugin (behind ``SYS_FAILURE_EN``, as MAVSDK's ``failure_injection.py`` does it) and
the report that follows, then the failure cleared.

    python docs/examples/mavsdk/health_and_arming_checks.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.events import EventsAsync
from mavsdk.asyncio.plugins.failure import FailureAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.plugins.failure import FailureType, FailureUnit


def show(title: str, report) -> None:
    mode = report.current_mode_intention
    print(f"-- {title}: mode {mode.mode_name}, can arm or run: {mode.can_arm_or_run}")
    for problem in mode.problems:
        print(f"   problem [{problem.log_level.name}] {problem.message} ({problem.health_component})")
    for c in sorted(report.health_components, key=lambda c: c.name):
        state = "error" if c.has_error else "warning" if c.has_warning else "ok"
        print(f"   component {c.name}: {'present' if c.is_present else 'absent'}, {state}")


async def report_where(events: EventsAsync, gps_error: bool):
    """The next report whose GPS component is (or is not) in error, and that can arm when it is not."""
    async for report in events.subscribe_health_and_arming_checks():
        gps = [c for c in report.health_components if c.name == "gps"]
        if gps and gps[0].has_error == gps_error and (gps_error or report.current_mode_intention.can_arm_or_run):
            return report


async def run(url: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        events, failure, param = EventsAsync(drone), FailureAsync(drone), ParamAsync(drone)
        show("ready", await asyncio.wait_for(report_where(events, False), 120))
        print("-- Enabling failure injection")
        await param.set_param_int("SYS_FAILURE_EN", 1)
        await asyncio.sleep(1)           # the plugin learns it from the vehicle's broadcast of the change
        print("-- Injecting GPS failure")
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        show("GPS off", await asyncio.wait_for(report_where(events, True), 60))
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
        show("GPS back", await asyncio.wait_for(report_where(events, False), 60))
        await param.set_param_int("SYS_FAILURE_EN", 0)


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
