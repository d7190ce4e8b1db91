"""MAVSDK (the mavsdk 4.1 package, its own C++ core) flies the SITL in real time."""

from __future__ import annotations

import asyncio
import math
import time

import pytest

from tests.sitl.helpers import sitl_process

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = pytest.mark.realtime

MAVSDK_LOG: list[str] = []


def _keep_mavsdk_log() -> None:
    # The log hook is process-wide and the last subscriber wins (gcs' MAVSDK backend sets
    # its own), so subscribe when the test starts, not when the module is imported.
    mavsdk.log_subscribe(lambda level, msg, file, line: (MAVSDK_LOG.append(msg), True)[1])


async def _until(what: str, timeout_s: float, probe) -> object:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = await probe()
        if value:
            return value
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


async def fly_to_10_5_5(connection: str) -> dict[str, float]:
    out: dict[str, float] = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(connection)
        system = await sdk.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot within 15 s"
        action, offboard, telemetry = ActionAsync(system), OffboardAsync(system), \
            TelemetryAsync(system)
        await action.arm()
        await _until("armed", 5, telemetry.armed)
        await action.set_takeoff_altitude(5.0)
        await action.takeoff()

        async def high() -> bool:
            return (await telemetry.position_velocity_ned()).position.down_m < -4.5
        await _until("the takeoff to 5 m", 20, high)
        await _until("in air", 5, telemetry.in_air)
        here = (await telemetry.position_velocity_ned()).position
        await offboard.set_position_ned(PositionNedYaw(here.north_m, here.east_m, -5.0, 0.0))
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(10.0, 5.0, -5.0, 0.0))
        t0 = time.monotonic()

        async def there() -> bool:
            p = (await telemetry.position_velocity_ned()).position
            out["distance_m"] = math.dist((p.north_m, p.east_m, p.down_m), (10.0, 5.0, -5.0))
            return out["distance_m"] < 0.3
        await _until("arrival within 0.3 m of (10, 5, -5)", 30, there)
        out["flight_s"] = time.monotonic() - t0
        await asyncio.sleep(2.0)  # and it stays there
        await there()
        out["after_2s_m"] = out["distance_m"]
        await offboard.stop()
        await action.land()

        async def landed() -> bool:
            return not await telemetry.in_air()
        await _until("landing", 30, landed)

        async def disarmed() -> bool:
            return not await telemetry.armed()
        await _until("auto-disarm after landing", 10, disarmed)
        out["final_down_m"] = (await telemetry.position_velocity_ned()).position.down_m
    return out


@pytest.mark.timeout(120)
def test_mavsdk_arms_takes_off_flies_offboard_to_10_5_minus5_lands_and_disarms() -> None:
    _keep_mavsdk_log()
    with sitl_process() as (proc, port):
        result = asyncio.run(asyncio.wait_for(fly_to_10_5_5(f"udpin://127.0.0.1:{port}"), 100))
        assert proc.poll() is None, "the SITL died during the flight"
    assert result["after_2s_m"] < 0.3
    assert abs(result["final_down_m"]) < 0.1
    assert any("Armed" in line for line in MAVSDK_LOG)  # STATUSTEXT reached MAVSDK
