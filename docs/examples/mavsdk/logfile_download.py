#!/usr/bin/env python3
"""List the vehicle's logs and download each: MAVSDK-Python 4.x, written as MAVSDK's own
``logfile_download.py`` example. Against a ``tiltsitl run`` the logs are its run folders' ULogs
(``flight.ulg``), served over MAVLink's log protocol (``autopilot.mavlink.logfiles``).

    python docs/examples/mavsdk/logfile_download.py [udpin://0.0.0.0:14540] [DIR]
"""

import asyncio
import os
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.log_files import LogFilesAsync, LogFilesError, LogFilesResult


async def download_log(log_files: LogFilesAsync, entry, directory: str) -> None:
    date_without_colon = entry.date.replace(":", "-")
    filename = os.path.join(directory, f"log-{entry.id}-{date_without_colon}.ulg")
    print(f"Downloading: log {entry.id} from {entry.date} ({entry.size_bytes} bytes) to {filename}")
    previous_progress = -1
    async for _result, progress in log_files.download_log_file(entry, filename):
        new_progress = round(progress.progress * 100)
        if new_progress != previous_progress:
            sys.stdout.write(f"\r{new_progress} %")
            sys.stdout.flush()
            previous_progress = new_progress
    print()


async def get_entries(log_files: LogFilesAsync, attempts: int = 10):
    """The list of logs, asked again after a timeout: MAVSDK's plugin does not re-send a lost
    LOG_REQUEST_LIST nor ask again for a lost LOG_ENTRY (on a lossy link, one of the three is lost
    one time in four at 10 % loss each way)."""
    for k in range(attempts):
        try:
            return await log_files.get_entries()
        except LogFilesError as exc:
            if exc.result != LogFilesResult.TIMEOUT or k == attempts - 1:
                raise
            print("-- no list yet: asking again")


async def run(url: str, directory: str) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        log_files = LogFilesAsync(drone)
        entries = await get_entries(log_files)
        for entry in entries:
            print(f"Log {entry.id} from {entry.date}")
        for entry in entries:
            await download_log(log_files, entry, directory)


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540",
                    sys.argv[2] if len(sys.argv) > 2 else "."))
