#!/usr/bin/env python3
"""List a directory of the vehicle over MAVLink FTP: MAVSDK-Python 4.x, written as MAVSDK's own
``ftp_list_dir.py`` example. A ``tiltsitl run`` serves a read-only tree (``autopilot.mavlink.ftp``):
``/etc/extras`` (the component metadata) and ``/logs`` (the run folders).

    python docs/examples/mavsdk/ftp_list_dir.py [udpin://0.0.0.0:14540] [DIR]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.ftp import FtpAsync


async def run(url: str, directory: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        listing = await FtpAsync(drone).list_directory(directory)
        for entry in listing.entries:
            kind = "D" if entry.entry_type == entry.EntryType.DIRECTORY else "F"
            print(f"{kind} {entry.name} {entry.size_bytes}")


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540",
                    sys.argv[2] if len(sys.argv) > 2 else "/"))
