#!/usr/bin/env python3
"""Go to a latitude/longitude at an AMSL altitude: MAVSDK-Python 4.x, written as MAVSDK's own
``goto.py`` example (``action.goto_location``, MAV_CMD_DO_REPOSITION; the vehicle flies there in
AUTO.LOITER and holds), to a point 5 m north and 5 m east of home, 4 m up (MAVSDK's example goes
190 m west, 20 m up: minutes at this vehicle's 1 m/s MPC_XY_CRUISE), then lands.

    python docs/examples/mavsdk/goto.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def run(url: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        telemetry = TelemetryAsync(drone)
        action = ActionAsync(drone)
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                print("-- Global position state is good enough for flying.")
                break
        print("Fetching amsl altitude at home location....")
        async for home in telemetry.subscribe_home():
            lat, lon, absolute_altitude = home.latitude_deg, home.longitude_deg, home.absolute_altitude_m
            break
        print("-- Arming")
        await action.arm()
        print("-- Taking off")
        await action.set_takeoff_altitude(2.5)
        await action.takeoff()
        await asyncio.sleep(6)
        target = (lat + 5.0 / 111_195.0, lon + 5.0 / (111_195.0 * 0.6771), absolute_altitude + 4.0)
        print(f"-- Going to {target[0]:.7f}, {target[1]:.7f} at {target[2]:.1f} m AMSL")
        await action.goto_location(*target, 0.0)
        await asyncio.sleep(12)
        async for position in telemetry.subscribe_position():
            print(f"-- At {position.latitude_deg:.7f}, {position.longitude_deg:.7f}, "
                  f"{position.relative_altitude_m:.2f} m above home")
            break
        print("-- Landing")
        await action.land()
        async for armed in telemetry.subscribe_armed():
            if not armed:
                print("-- Landed and disarmed")
                break


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
