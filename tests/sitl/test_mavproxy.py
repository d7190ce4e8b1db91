"""MAVProxy, headless, as a router between the SITL and MAVSDK: MAVSDK flies through it."""

from __future__ import annotations

import asyncio
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mintraj.ports import free_udp_port
from tests.sitl.helpers import sitl_process

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = pytest.mark.realtime


async def _until(what: str, timeout_s: float, probe) -> None:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if await probe():
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


async def _fly(connection: str) -> float:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(connection)
        system = await sdk.first_autopilot(timeout_s=30.0)
        assert system is not None, "MAVSDK saw no autopilot through MAVProxy within 30 s"
        action, offboard, telemetry = ActionAsync(system), OffboardAsync(system), \
            TelemetryAsync(system)
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await asyncio.sleep(0.5)  # setpoints flowing before OFFBOARD (PX4's rule)
        await action.arm()
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(4.0, -2.0, -3.0, 0.0))
        distance = math.inf

        async def there() -> bool:
            nonlocal distance
            p = (await telemetry.position_velocity_ned()).position
            distance = math.dist((p.north_m, p.east_m, p.down_m), (4.0, -2.0, -3.0))
            return distance < 0.3
        await _until("arrival at (4, -2, -3) through MAVProxy", 30, there)
        await offboard.stop()
        await action.land()

        async def disarmed() -> bool:
            return not await telemetry.armed()
        await _until("landing and auto-disarm", 30, disarmed)
    return distance


@pytest.mark.timeout(150)
@pytest.mark.skipif(not MAVPROXY.exists(), reason="mavproxy.py is not installed in the venv")
def test_mavsdk_flies_the_sitl_through_a_headless_mavproxy_router(tmp_path: Path) -> None:
    master_port, out_port = free_udp_port(), free_udp_port()
    with sitl_process(port=master_port) as (sitl, _):
        proxy = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{master_port}",
             f"--out=udp:127.0.0.1:{out_port}", "--daemon", "--non-interactive",
             f"--state-basedir={tmp_path}", f"--logfile={tmp_path / 'flight.tlog'}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, MAVLINK20="1"), cwd=tmp_path)
        try:
            distance = asyncio.run(asyncio.wait_for(_fly(f"udpin://127.0.0.1:{out_port}"),
                                                    120))
        finally:
            proxy.terminate()
            try:
                proxy.wait(10)
            except subprocess.TimeoutExpired:
                proxy.kill()
                proxy.wait(5)
        assert sitl.poll() is None, "the SITL died"
    assert distance < 0.3
    tlog = tmp_path / "flight.tlog"
    assert tlog.exists() and tlog.stat().st_size > 10_000  # MAVProxy logged the traffic
    shutil.rmtree(tmp_path, ignore_errors=True)
