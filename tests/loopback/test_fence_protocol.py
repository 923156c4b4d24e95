"""The link's fence transaction (perimeter_mav.link.missions) and typed parameters against perimeter-sim.

Both flavours read items back as the real stacks do (ArduPilot frame 0 and ``current`` 0, PX4 the _INT frame
and ``current`` 1 on seq 0), so the round trip compares what the vehicle keeps. Refusals name the stage and
the stack's words; a lossy link is repaired by the retries; PX4 drops a fence that does not hold home and
says so; a REAL32 PARAM_SET of an INT32 parameter gets no answer from PX4, the link's typed set does.
"""

from __future__ import annotations

import pytest

from perimeter_mav.link import VehicleLink
from perimeter_mav.link.missions import MissionError, MissionItem, fence_circle, same_items
from perimeter_mav.mavwire import mavlink2 as M

pytestmark = pytest.mark.loopback
HOME = (-35.363261, 149.165230)


@pytest.fixture
def link_to():
    links: list[VehicleLink] = []

    def _make(sp, url: str | None = None) -> VehicleLink:
        link = VehicleLink(url or sp.url, name="v")
        links.append(link)
        link.connect(10.0)
        link.wait_until(lambda: link.heartbeat is not None, 5.0, "heartbeat")
        return link

    try:
        yield _make
    finally:
        for link in links:
            link.close()


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_fence_round_trip_and_clear(start_sim, link_to, autopilot):
    link = link_to(start_sim("--speedup", "1", "--autopilot", autopilot))
    assert link.download_mission() == []
    fence = [fence_circle(*HOME, 45.0)]
    link.upload_mission(fence)
    back = link.download_mission()
    assert same_items(back, fence)
    # read back as the stack does: ArduPilot frame 0 and current 0; PX4 the _INT frame
    assert back[0].frame == (M.MAV_FRAME_GLOBAL if autopilot == "ardupilot" else M.MAV_FRAME_GLOBAL_INT)
    assert back[0].describe().startswith("FENCE_CIRCLE_INCLUSION r=45 m")
    link.clear_mission()
    assert link.download_mission() == []
    link.upload_mission(fence)
    link.upload_mission([])  # a count of 0 clears too
    assert link.download_mission() == []


def test_refusals_name_the_stage_and_the_stacks_words(start_sim, link_to):
    link = link_to(start_sim("--speedup", "1", "--autopilot", "ardupilot"))
    with pytest.raises(MissionError, match="NO_SPACE") as exc:
        link.upload_mission([fence_circle(*HOME, 45.0)] * 65)
    assert "Only 64 items are supported" in str(exc.value)
    with pytest.raises(MissionError, match="refused at item 0 with MAV_MISSION_ERROR"):
        link.upload_mission([fence_circle(*HOME, 0.0)])
    texts = [st.text for st in link.statustexts]
    assert "Non-positive circle radius" in texts and "Fence validation failed" in texts
    bad_frame = MissionItem(M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 45.0, frame=M.MAV_FRAME_LOCAL_NED)
    with pytest.raises(MissionError, match="UNSUPPORTED_FRAME"):
        link.upload_mission([bad_frame])
    assert link.download_mission() == []  # nothing of it was kept


def test_px4_drops_a_fence_without_home_and_says_so(start_sim, link_to):
    link = link_to(start_sim("--speedup", "1", "--autopilot", "px4"))
    link.send_gcs_heartbeat()  # PX4 says its texts to ground stations only
    far = fence_circle(HOME[0] + 0.002, HOME[1], 45.0)  # 222 m north: home is outside
    link.upload_mission([far])
    assert same_items(link.download_mission(), [far])  # accepted and read back, yet not enforced
    link.wait_until(
        lambda: link.last_statustext(prefix="Geofence invalid"),
        3.0,
        "the autopilot saying it dropped the fence",
    )
    assert (
        link.last_statustext(prefix="Geofence invalid").text
        == "Geofence invalid, doesn't contain Home position"
    )


@pytest.mark.extended  # 18 s of a lossy proxy; the round trip itself is in the default run above
def test_fence_transaction_over_a_lossy_link(start_sim, link_to, fault_proxy):
    sp = start_sim("--speedup", "1", "--autopilot", "ardupilot")
    proxy = fault_proxy(sp.port, "--loss", "0.3", "--dup", "0.1", "--seed", "3")
    link = link_to(sp, proxy.url)
    fence = [fence_circle(*HOME, 45.0), fence_circle(HOME[0], HOME[1] + 0.0001, 30.0)]
    for _ in range(3):
        link.upload_mission(fence)
        assert same_items(link.download_mission(), fence)
    assert proxy.stop()["up"]["dropped"] > 0


def test_px4_integer_parameters_are_set_as_integers(start_sim, link_to):
    link = link_to(start_sim("--speedup", "1", "--autopilot", "px4"))
    assert link.get_param("GF_ACTION") == 2.0  # bytewise INT32, decoded
    assert link.param_types["GF_ACTION"] == M.MAV_PARAM_TYPE_INT32
    assert link.set_param("GF_ACTION", 5) == 5.0
    assert link.set_param("MPC_XY_VEL_MAX", 1.6) == pytest.approx(1.6)  # REAL32 stays REAL32
    # what the link did before: REAL32 for everything -- PX4 ignores it ("param types mismatch")
    link.params.pop("GF_ACTION", None)
    sysid, compid = link.target
    link.send(link.mav.param_set_encode(sysid, compid, b"GF_ACTION", 3.0, M.MAV_PARAM_TYPE_REAL32))
    link.wait(0.5)
    link.wait(0.5)
    assert "GF_ACTION" not in link.params
    assert link.get_param("GF_ACTION") == 5.0
