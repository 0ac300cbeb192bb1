#!/usr/bin/env python3
"""A geofence around home, uploaded with MAVSDK-Python 4.x's geofence plugin, written as MAVSDK's
own ``geofence.py`` example (the square of +-0.0001 deg about home) but without its empty circle:
given a polygon and a circle together, MAVSDK-Python 4.1's ``upload_geofence`` fails in the client
(INVALID_ARGUMENT, before any message is sent; a polygon alone or a circle alone uploads). Then,
beyond that example, the vehicle is flown out of the fence in offboard and the script waits for
the vehicle's answer to the breach (PX4's GF_ACTION: hold by default), and lands.

    python docs/examples/mavsdk/geofence.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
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
                break
        print("Fetching home location coordinates...")
        async for home in telemetry.subscribe_home():
            latitude, longitude = home.latitude_deg, home.longitude_deg
            break
        p1 = Point(latitude - 0.0001, longitude - 0.0001)
        p2 = Point(latitude + 0.0001, longitude - 0.0001)
        p3 = Point(latitude + 0.0001, longitude + 0.0001)
        p4 = Point(latitude - 0.0001, longitude + 0.0001)
        polygon = Polygon([p1, p2, p3, p4], FenceType.INCLUSION)
        print("Uploading geofence...")
        await GeofenceAsync(drone).upload_geofence(GeofenceData([polygon], []))
        print("Geofence uploaded!")

        print("-- Arming, taking off")
        await action.arm()
        await action.set_takeoff_altitude(2.5)
        await action.takeoff()
        await asyncio.sleep(6)
        async for position in telemetry.subscribe_position_velocity_ned():
            north, east = position.position.north_m, position.position.east_m     # where it took off
            break
        offboard = OffboardAsync(drone)
        target = PositionNedYaw(north + 25.0, east, -2.5, 0.0)  # 25 m north: the fence is 11 m away
        await offboard.set_position_ned(target)
        await offboard.start()
        print("-- Flying north, out of the fence")
        async for mode in telemetry.subscribe_flight_mode():
            await offboard.set_position_ned(target)
            if mode.name in ("HOLD", "RETURN_TO_LAUNCH", "LAND"):
                print(f"-- The vehicle answered the breach: {mode.name}")
                break
        await asyncio.sleep(2)
        async for position in telemetry.subscribe_position_velocity_ned():
            print(f"-- Held at {position.position.north_m:.2f} m north")
            break
        print("-- Landing")
        await action.land()
        async for armed in telemetry.subscribe_armed():
            if not armed:
                print("-- Landed and disarmed")
                break


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
