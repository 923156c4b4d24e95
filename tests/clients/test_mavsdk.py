"""MAVSDK-Python (pip ``mavsdk`` 4.x, the native binding) flies the simulated vehicle: connect, health,
arm, takeoff, offboard position NED, land. The vehicle pushes its stream to MAVSDK with ``--out``.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from tests.conftest import free_udp_port

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = [pytest.mark.clients, pytest.mark.loopback]


async def _first(gen, pred, timeout_s: float):
    async def run():
        async for item in gen:
            if pred(item):
                return item
        return None

    return await asyncio.wait_for(run(), timeout_s)


async def _fly(listen_port: int, target_ned: tuple[float, float, float]) -> dict:
    cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    result: dict = {}
    async with mavsdk.Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{listen_port}")
        system = await sdk.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot"
        result["autopilot"] = await system.autopilot_type()
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        assert await _first(tel.subscribe_health_all_ok(), bool, 15.0)
        result["health"] = await tel.health()
        await act.set_takeoff_altitude(4.0)
        await act.arm()
        await act.takeoff()
        pv = await _first(tel.subscribe_position_velocity_ned(), lambda p: p.position.down_m < -3.8, 20.0)
        result["takeoff_down_m"] = pv.position.down_m
        n, e, d = target_ned
        await off.set_position_ned(PositionNedYaw(n, e, d, 0.0))
        await off.start()

        def arrived(p):
            pos, vel = p.position, p.velocity
            close = abs(pos.north_m - n) < 0.2 and abs(pos.east_m - e) < 0.2 and abs(pos.down_m - d) < 0.2
            return close and abs(vel.north_m_s) + abs(vel.east_m_s) < 0.3

        pv = await _first(tel.subscribe_position_velocity_ned(), arrived, 30.0)
        result["reached"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        result["offboard_mode"] = await tel.flight_mode()
        await off.stop()
        await act.land()
        await _first(tel.subscribe_armed(), lambda a: not a, 40.0)
        pv = await _first(tel.subscribe_position_velocity_ned(), lambda p: True, 5.0)
        result["landed_down_m"] = pv.position.down_m
    return result


@pytest.mark.parametrize("autopilot", ["px4", pytest.param("ardupilot", marks=pytest.mark.extended)])
def test_mavsdk_arm_takeoff_offboard_land(start_sim, autopilot):
    listen = free_udp_port()
    start_sim("--autopilot", autopilot, "--speedup", "2", "--out", f"127.0.0.1:{listen}")
    t0 = time.monotonic()
    res = asyncio.run(asyncio.wait_for(_fly(listen, (6.0, -4.0, -4.0)), 90.0))
    assert (
        res["health"].is_global_position_ok and res["health"].is_home_position_ok and res["health"].is_armable
    )
    assert res["reached"] == pytest.approx((6.0, -4.0, -4.0), abs=0.2)
    assert getattr(res["offboard_mode"], "name", "") == "OFFBOARD"
    assert abs(res["landed_down_m"]) < 0.1
    assert time.monotonic() - t0 < 80
