#!/usr/bin/env python3
"""A QGroundControl plan imported, uploaded and flown: MAVSDK-Python 4.x, written as MAVSDK's
own ``mission_import.py`` example (``mission_raw.import_qgroundcontrol_mission``, then
``upload_rally_points`` and ``upload_mission``), then armed, started, and followed to the end
with ``subscribe_mission_progress`` (current reaches total) and the landing. The rally points go
up first: MAVSDK's mission progress takes its total from the last upload of any list, so the
example's order (the mission, then the rally points) would count 1 rally point as the mission.

    python docs/examples/mavsdk/mission_import.py [udpin://0.0.0.0:14540] [PLAN]
"""

import asyncio
import os
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

PLAN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "tiltsitl-mission.plan")


async def run(url: str, plan: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        mission_raw = MissionRawAsync(drone)
        telemetry = TelemetryAsync(drone)
        out = await mission_raw.import_qgroundcontrol_mission(plan)
        print(f"{len(out.mission_items)} mission items and {len(out.rally_items)} rally items imported.")
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                break
        await mission_raw.upload_rally_points(out.rally_items)
        await mission_raw.upload_mission(out.mission_items)
        print("Mission uploaded")
        await ActionAsync(drone).arm()
        await mission_raw.start_mission()
        async for progress in mission_raw.subscribe_mission_progress():
            print(f"Mission progress: {progress.current}/{progress.total}")
            if progress.current == progress.total and progress.total > 0:
                break
        async for armed in telemetry.subscribe_armed():
            if not armed:
                print("-- Landed and disarmed")
                break


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540",
                    sys.argv[2] if len(sys.argv) > 2 else PLAN))
