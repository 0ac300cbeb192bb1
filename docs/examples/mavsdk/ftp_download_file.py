#!/usr/bin/env python3
"""Download a file of the vehicle over MAVLink FTP: MAVSDK-Python 4.x, written as MAVSDK's own
``ftp_download_file.py`` example (burst reads; the vehicle's read-only tree,
``autopilot.mavlink.ftp``: ``/etc/extras`` and ``/logs``).

    python docs/examples/mavsdk/ftp_download_file.py [udpin://0.0.0.0:14540] [REMOTE_FILE] [LOCAL_DIR]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.ftp import FtpAsync


async def run(url: str, remote: str, local_dir: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        async for _result, update in FtpAsync(drone).download(remote, local_dir, True):
            print(f"Got {update.bytes_transferred} of {update.total_bytes} bytes")


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540",
                    sys.argv[2] if len(sys.argv) > 2 else "/etc/extras/component_general.json",
                    sys.argv[3] if len(sys.argv) > 3 else "."))
