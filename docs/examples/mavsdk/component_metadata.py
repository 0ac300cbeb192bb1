#!/usr/bin/env python3
"""The vehicle's parameter metadata (names, units, ranges, descriptions) through MAVSDK-Python
4.x's ``component_metadata`` plugin, as QGroundControl fetches it: COMPONENT_METADATA, then the
general metadata file and the parameter file over MAVLink FTP (``autopilot.mavlink.metadata``).
Prints one line per parameter, or writes the JSON to FILE.

    python docs/examples/mavsdk/component_metadata.py [udpin://0.0.0.0:14540] [FILE.json]
"""

import asyncio
import json
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync, MetadataType


async def run(url: str, out: str | None) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        print("Waiting for drone to connect...")
        drone = await sdk.first_autopilot(timeout_s=60.0)
        if drone is None:
            raise SystemExit("no autopilot found")
        print("-- Connected to drone!")
        metadata = ComponentMetadataAsync(drone)
        await metadata.request_autopilot_component()
        text = None
        async for update in metadata.subscribe_metadata_available():
            if update.type == MetadataType.PARAMETER:
                text = update.json_metadata
            if update.type == MetadataType.ALL_COMPLETED:
                break
        if text is None:
            raise SystemExit("the vehicle gave no parameter metadata")
        params = json.loads(text)["parameters"]
        if out:
            with open(out, "w", encoding="utf-8") as fh:
                fh.write(text)
        for p in params:
            print(f"{p['name']}: {p['type']} [{p.get('min')}, {p.get('max')}] {p.get('units', '')}, "
                  f"default {p.get('default')}: {p.get('shortDesc', '')}")
        print(f"-- {len(params)} parameters")


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540",
                    sys.argv[2] if len(sys.argv) > 2 else None))
