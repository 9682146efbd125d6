"""Our uploader against a vehicle side we did not write: MAVSDK 4.1.0's MissionRawServer."""

from __future__ import annotations

import threading
import time

from stealth_onboard.link.connection import Connection, HeartbeatSender
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import (
    Heartbeat,
    MavCmd,
    MavComponent,
    MavFrame,
    MavMissionType,
    MissionItemInt,
)
from stealth_onboard.link.mission_client import MissionClient, MissionTimeouts
from tests._peers import module

mavsdk = module("mavsdk", module_level=True)
from mavsdk.plugins.mission_raw_server import (  # noqa: E402
    MissionRawServer,
    MissionRawServerResult,
)

TIMEOUTS = MissionTimeouts(response_s=1.0, item_s=1.0, max_retries=5, operation_s=30.0)


def wait_heartbeat(conn: Connection, beat: HeartbeatSender, timeout_s: float) -> Heartbeat:
    """MAVSDK drops peers silent for ~3 s: keep beating at 2 Hz while waiting."""
    deadline = time.monotonic() + timeout_s
    while True:
        beat.tick()
        try:
            hb = conn.recv_match(Heartbeat, 0.2, lambda m: m.src_component == 1)
            assert isinstance(hb, Heartbeat)
            return hb
        except LinkTimeout:
            if time.monotonic() > deadline:
                raise


def test_upload_to_mavsdk_mission_raw_server(free_udp_port):
    port = free_udp_port()
    incoming: list = []
    got_mission = threading.Event()
    current: list[int] = []
    got_current = threading.Event()

    def on_mission(result, plan, _ud):
        incoming.append((result, plan))
        got_mission.set()

    def on_current(item, _ud):
        current.append(item.seq)
        if item.seq == 2:
            got_current.set()

    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT)
    with mavsdk.Mavsdk(config) as vehicle:
        assert vehicle.add_any_connection(f"udpin://127.0.0.1:{port}") == \
            mavsdk.ConnectionResult.SUCCESS
        server = MissionRawServer(vehicle.server_component())
        server.subscribe_incoming_mission(on_mission)
        server.subscribe_current_item_changed(on_current)
        with Connection(
            f"udpout:127.0.0.1:{port}",
            source_system=1,
            source_component=MavComponent.ONBOARD_COMPUTER,
        ) as conn:
            beat = HeartbeatSender(conn, period_s=0.5)
            hb = wait_heartbeat(conn, beat, 10.0)
            client = MissionClient(
                conn, target_system=hb.src_system, target_component=hb.src_component,
                timeouts=TIMEOUTS,
            )
            sent = [
                MissionItemInt(
                    frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                    command=MavCmd.NAV_WAYPOINT,
                    lat_deg=round(47.3977419 + 0.0021 * i, 7),
                    lon_deg=round(8.5455938 - 0.0017 * i, 7),
                    alt_m=120.0 + 5 * i,
                    param2=30.0,
                )
                for i in range(6)
            ]
            client.upload(sent, MavMissionType.MISSION)
            beat.tick()
            assert got_mission.wait(10.0)
            result, plan = incoming[-1]
            assert result == MissionRawServerResult.SUCCESS
            received = [
                (it.seq, it.frame, it.command, it.x, it.y, it.z, it.param2, it.mission_type)
                for it in plan.mission_items
            ]
            expected = [
                (i, it.frame, it.command, round(it.lat_deg * 1e7), round(it.lon_deg * 1e7),
                 it.alt_m, it.param2, 0)
                for i, it in enumerate(sent)
            ]
            assert received == expected

            # MAVSDK ignores DO_SET_MISSION_CURRENT: the fallback to MISSION_SET_CURRENT works.
            client.set_current(2, MissionTimeouts(response_s=0.5, max_retries=5))
            beat.tick()
            assert got_current.wait(5.0)
            assert current[-1] == 2
