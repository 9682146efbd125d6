"""Our MissionClient against our MissionServer over real UDP loopback, both flavours."""

from __future__ import annotations

from dataclasses import replace

import pytest
from _link_helpers import ServedMission

from stealth_onboard.link.connection import Connection
from stealth_onboard.link.messages import (
    CommandLong,
    MavCmd,
    MavComponent,
    MavFrame,
    MavMissionResult,
    MavMissionType,
    MissionItemInt,
)
from stealth_onboard.link.mission_client import MissionClient, MissionError, MissionTimeouts
from stealth_onboard.link.mission_common import normalized
from stealth_onboard.link.mission_server import MissionServer, ServerFlavour

FAST = MissionTimeouts(response_s=0.5, item_s=0.5, max_retries=5, operation_s=30.0)


def waypoints(n: int, *, lat0: float = 47.3977419, lon0: float = 8.5455938) -> list[MissionItemInt]:
    return [
        MissionItemInt(
            frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
            command=MavCmd.NAV_WAYPOINT,
            lat_deg=round(lat0 + 0.001 * i, 7),
            lon_deg=round(lon0 - 0.0013 * i, 7),
            alt_m=100.0 + i,
            param2=25.0,
        )
        for i in range(n)
    ]


def expected(items: list[MissionItemInt], mt: MavMissionType = MavMissionType.MISSION):
    return [normalized(replace(it, seq=i, mission_type=mt)) for i, it in enumerate(items)]


@pytest.mark.parametrize("flavour", [ServerFlavour.ARDUPILOT, ServerFlavour.PX4])
def test_upload_download_clear_set_current(flavour, free_udp_port):
    port = free_udp_port()
    accepted = []
    server = MissionServer(
        system_id=1, flavour=flavour, on_mission=lambda mt, items: accepted.append((mt, items))
    )
    with ServedMission(server, port) as served, Connection(
        f"udpout:127.0.0.1:{port}", source_system=1,
        source_component=MavComponent.ONBOARD_COMPUTER,
    ) as conn:
        client = MissionClient(conn, target_system=1, timeouts=FAST)
        mission = waypoints(6)
        client.upload(mission)
        assert list(served.call(lambda s: s.mission())) == expected(mission)
        assert accepted[-1][0] == MavMissionType.MISSION

        assert client.download() == expected(mission)

        client.set_current(3)
        assert served.call(lambda s: s.current_seq) == 3

        # A second, shorter mission replaces the first completely.
        second = waypoints(3, lat0=47.5)
        client.upload(second)
        assert client.download() == expected(second)
        assert served.call(lambda s: s.current_seq) == 0  # 3 no longer exists

        # Threat exclusion circles go to the FENCE mission type.
        fence = [
            MissionItemInt(frame=MavFrame.GLOBAL_INT, command=MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
                           param1=15000.0, lat_deg=47.41, lon_deg=8.55)
        ]
        client.upload(fence, MavMissionType.FENCE)
        assert client.download(MavMissionType.FENCE) == expected(fence, MavMissionType.FENCE)
        assert client.download() == expected(second)  # untouched

        client.clear()
        remaining = client.download()
        if flavour == ServerFlavour.ARDUPILOT:
            assert len(remaining) == 1  # home stays
        else:
            assert remaining == []
        assert client.download(MavMissionType.FENCE) == expected(fence, MavMissionType.FENCE)


def test_set_current_falls_back_to_legacy_message(free_udp_port):
    """A vehicle ignoring DO_SET_MISSION_CURRENT (like MAVSDK's server) still gets there."""
    port = free_udp_port()
    server = MissionServer(system_id=1, flavour="px4")

    def drop_cmd(m):
        return isinstance(m, CommandLong) and m.command == MavCmd.DO_SET_MISSION_CURRENT

    with ServedMission(server, port, drop=drop_cmd) as served, Connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=191
    ) as conn:
        client = MissionClient(conn, target_system=1, timeouts=FAST)
        client.upload(waypoints(4))
        client.set_current(2)
        assert served.call(lambda s: s.current_seq) == 2


def test_upload_over_capacity_names_result_and_operation(free_udp_port):
    port = free_udp_port()
    server = MissionServer(system_id=1, flavour="px4", capacity=3)
    with ServedMission(server, port), Connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=191
    ) as conn:
        client = MissionClient(conn, target_system=1, timeouts=FAST)
        with pytest.raises(MissionError) as err:
            client.upload(waypoints(4))
        assert err.value.result == MavMissionResult.NO_SPACE
        assert err.value.operation == "upload"
        assert "NO_SPACE" in str(err.value)
