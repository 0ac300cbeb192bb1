#!/usr/bin/env python3
"""Position control from a stick stream (MANUAL_CONTROL): MAVSDK-Python 4.x, written as MAVSDK's
own ``manual_control.py`` example, with a fixed stick sequence instead of its random one: arm,
take off, centred sticks, ``start_position_control``, then forward, right, centred (the vehicle
brakes and holds), yaw, and down until it lands and disarms.

    python docs/examples/mavsdk/manual_control.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

# [pitch (forward), roll (right), throttle, yaw], seconds
STICKS = [([0, 0, 0.5, 0], 1.0), ([1, 0, 0.5, 0], 2.0), ([0, 0, 0.5, 0], 2.0), ([0, 1, 0.5, 0], 1.5),
          ([0, 0, 0.5, 0], 2.0), ([0, 0, 0.5, 1], 1.0), ([0, 0, 0.5, 0], 1.0)]


async def stream(manual: ManualControlAsync, sticks, seconds: float) -> None:
    """The sticks at 20 Hz for ``seconds`` (PX4 wants them at least every COM_RC_LOSS_T)."""
    for _ in range(int(seconds * 20)):
        await manual.set_manual_control_input(*(float(v) for v in sticks))
        await asyncio.sleep(0.05)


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
        manual = ManualControlAsync(drone)

        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                print("-- Global position state is good enough for flying.")
                break
        await manual.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
        print("-- Arming")
        await action.arm()
        print("-- Taking off")
        await action.set_takeoff_altitude(2.5)
        await action.takeoff()
        await asyncio.sleep(6)
        await manual.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
        print("-- Starting manual control")
        await manual.start_position_control()
        for sticks, seconds in STICKS:
            print(f"-- Sticks {sticks} for {seconds} s")
            await stream(manual, sticks, seconds)
        print("-- Down to the ground")
        done = asyncio.ensure_future(stream(manual, [0, 0, 0.0, 0], 30.0))
        async for armed in telemetry.subscribe_armed():
            if not armed:
                print("-- Landed and disarmed")
                break
        done.cancel()


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
