#!/usr/bin/env python3
"""The autopilot's version: MAVSDK-Python 4.x, written as MAVSDK's own ``firmware_version.py``
example (``info.get_version``, from AUTOPILOT_VERSION), with the flight information beside it.

    python docs/examples/mavsdk/firmware_version.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.info import InfoAsync


async def run(url: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        info = InfoAsync(drone)
        version = await info.get_version()
        print(f"flight software {version.flight_sw_major}.{version.flight_sw_minor}.{version.flight_sw_patch}")
        async for flight in info.subscribe_flight_information():
            print(f"flight uid {flight.flight_uid}, time since boot {flight.time_boot_ms} ms")
            break


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
