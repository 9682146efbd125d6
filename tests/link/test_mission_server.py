"""Broken uploads leave the previous mission intact and get the right MISSION_ACK.

The first half drives MissionServer directly (clock values passed in, nothing sleeps); the
second half does it over UDP with a hand-written misbehaving client.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from _link_helpers import ServedMission

from stealth_onboard.link.connection import Connection
from stealth_onboard.link.messages import (
    CommandAck,
    CommandLong,
    MavCmd,
    MavFrame,
    MavMissionResult,
    MavMissionType,
    MavResult,
    MissionAck,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionItemLegacy,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionSetCurrent,
)
from stealth_onboard.link.mission_common import normalized
from stealth_onboard.link.mission_server import MissionServer, ServerFlavour, ServerTimings

GCS = {"src_system": 255, "src_component": 190}
OTHER = {"src_system": 254, "src_component": 191}
TO_VEHICLE = {"target_system": 1, "target_component": 1}


def item(seq: int, *, lat: float = 47.0, **kw) -> MissionItemInt:
    return MissionItemInt(**GCS, **TO_VEHICLE, seq=seq, lat_deg=lat + seq * 1e-3,
                          lon_deg=8.0, alt_m=100.0, **kw)


def acks(out):
    return [m.result for m in out if isinstance(m, MissionAck)]


def upload_all(server, items, now=0.0, who=GCS):
    out = server.handle(MissionCount(**who, **TO_VEHICLE, count=len(items)), now)
    for it in items:
        out = server.handle(replace(it, **who), now)
    return out


@pytest.fixture(params=[ServerFlavour.ARDUPILOT, ServerFlavour.PX4])
def server(request):
    s = MissionServer(system_id=1, flavour=request.param)
    assert acks(upload_all(s, [item(i) for i in range(4)])) == [MavMissionResult.ACCEPTED]
    return s


def previous(server):
    return [normalized(item(i)) for i in range(4)]


def test_requests_use_the_flavours_message(server):
    out = server.handle(MissionCount(**GCS, **TO_VEHICLE, count=2), 10.0)
    want = MissionRequest if server.flavour == ServerFlavour.ARDUPILOT else MissionRequestInt
    assert len(out) == 1 and type(out[0]) is want and out[0].seq == 0
    assert (out[0].target_system, out[0].target_component) == (255, 190)


def test_missing_items_time_out_and_keep_the_old_mission(server):
    t = server.timings
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=3), 10.0)
    server.handle(item(0), 10.0)
    # Re-requests of item 1 come at the flavour's period...
    out = server.tick(10.0 + t.rerequest_s)
    assert [m.seq for m in out] == [1]
    assert server.tick(10.0 + t.rerequest_s + 0.01) == []
    # ...until it gives up.
    out = server.tick(10.0 + t.give_up_s)
    assert acks(out) == [MavMissionResult.OPERATION_CANCELLED]
    assert list(server.mission()) == previous(server)
    assert not server.upload_in_progress


def test_flavour_timers():
    assert MissionServer(system_id=1, flavour="ardupilot").timings == ServerTimings(
        rerequest_s=1.0, give_up_s=8.0)
    assert MissionServer(system_id=1, flavour="px4").timings.rerequest_s == 0.25


def test_out_of_range_sequence(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=2), 0.0)
    server.handle(item(0), 0.0)
    out = server.handle(item(5), 0.0)
    assert acks(out) == [MavMissionResult.INVALID_SEQUENCE]
    assert not server.upload_in_progress
    assert list(server.mission()) == previous(server)


def test_out_of_order_item_is_dropped_and_asked_again(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=3), 0.0)
    out = server.handle(item(1), 0.0)
    requests = [m for m in out if isinstance(m, MissionRequest | MissionRequestInt)]
    assert [r.seq for r in requests] == [0]
    if server.flavour == ServerFlavour.ARDUPILOT:  # not final, like ArduPilot
        assert acks(out) == [MavMissionResult.INVALID_SEQUENCE]
    assert server.upload_in_progress
    out = [server.handle(item(i), 0.0) for i in range(3)][-1]
    assert acks(out) == [MavMissionResult.ACCEPTED]
    assert len(server.mission()) == 3


def test_wrong_count_too_big(server):
    out = server.handle(MissionCount(**GCS, **TO_VEHICLE, count=server.capacity + 1), 0.0)
    assert acks(out) == [MavMissionResult.NO_SPACE]
    assert list(server.mission()) == previous(server)


def test_second_uploader_is_denied_first_one_completes(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=2), 0.0)
    server.handle(item(0, lat=10.0), 0.0)
    out = server.handle(MissionCount(**OTHER, **TO_VEHICLE, count=1), 0.0)
    assert acks(out) == [MavMissionResult.DENIED]
    assert (out[0].target_system, out[0].target_component) == (254, 191)
    out = server.handle(replace(item(0), **OTHER), 0.0)
    assert acks(out) == [MavMissionResult.DENIED]
    assert list(server.mission()) == previous(server)
    out = server.handle(item(1, lat=10.0), 0.0)
    assert acks(out) == [MavMissionResult.ACCEPTED]
    assert [it.lat_deg for it in server.mission()] == pytest.approx([10.0, 10.001])


def test_unsupported_frame_and_bad_coordinates(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=2), 0.0)
    out = server.handle(item(0, frame=MavFrame.LOCAL_NED), 0.0)
    assert acks(out) == [MavMissionResult.UNSUPPORTED_FRAME]
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=1), 0.0)
    out = server.handle(item(0, lat=95.0), 0.0)
    assert acks(out) == [MavMissionResult.INVALID_PARAM5_X]
    assert list(server.mission()) == previous(server)


def test_fence_only_takes_fence_commands(server):
    fence = MavMissionType.FENCE
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=1, mission_type=fence), 0.0)
    out = server.handle(item(0, mission_type=fence), 0.0)  # a NAV_WAYPOINT
    assert acks(out) == [MavMissionResult.UNSUPPORTED]
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=1, mission_type=fence), 0.0)
    circle = item(0, mission_type=fence, command=MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
                  param1=5000.0, frame=MavFrame.GLOBAL_INT)
    assert acks(server.handle(circle, 0.0)) == [MavMissionResult.ACCEPTED]
    assert len(server.mission(fence)) == 1
    assert list(server.mission()) == previous(server)


def test_cancel_by_uploader_keeps_old_mission(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=3), 0.0)
    server.handle(item(0, lat=1.0), 0.0)
    server.handle(MissionAck(**GCS, **TO_VEHICLE,
                             result=MavMissionResult.OPERATION_CANCELLED), 0.0)
    assert not server.upload_in_progress
    assert list(server.mission()) == previous(server)


def test_legacy_mission_item_accepted(server):
    server.handle(MissionCount(**GCS, **TO_VEHICLE, count=1), 0.0)
    legacy = MissionItemLegacy(**GCS, **TO_VEHICLE, seq=0, frame=MavFrame.GLOBAL_RELATIVE_ALT,
                               lat_deg=47.25, lon_deg=8.5, alt_m=50.0)
    assert acks(server.handle(legacy, 0.0)) == [MavMissionResult.ACCEPTED]
    stored = server.mission()[0]
    assert stored.frame == MavFrame.GLOBAL_RELATIVE_ALT_INT
    assert (stored.lat_deg, stored.lon_deg) == (47.25, 8.5)


def test_messages_for_someone_else_are_ignored(server):
    out = server.handle(MissionCount(**GCS, target_system=7, target_component=1, count=1), 0.0)
    assert out == [] and not server.upload_in_progress


def test_set_current_both_ways_and_observer():
    seen = []
    s = MissionServer(system_id=1, flavour="px4", on_current=seen.append)
    upload_all(s, [item(i) for i in range(5)])
    out = s.handle(CommandLong(**GCS, **TO_VEHICLE, command=MavCmd.DO_SET_MISSION_CURRENT,
                               param1=3), 0.0)
    assert isinstance(out[0], CommandAck) and out[0].result == MavResult.ACCEPTED
    assert isinstance(out[1], MissionCurrent) and out[1].seq == 3 and out[1].total == 5
    out = s.handle(MissionSetCurrent(**GCS, **TO_VEHICLE, seq=1), 0.0)
    assert out == [MissionCurrent(seq=1, total=5)]
    out = s.handle(CommandLong(**GCS, **TO_VEHICLE, command=MavCmd.DO_SET_MISSION_CURRENT,
                               param1=9), 0.0)
    assert out[0].result == MavResult.DENIED
    assert seen == [3, 1]
    assert s.set_current(4) == [MissionCurrent(seq=4, total=5)]
    assert s.item_reached(4)[0].seq == 4


def test_requested_set_current_restarts_the_current_item():
    """After a mission swap in flight the companion sets the current item, often to the seq
    that is already current: the vehicle must restart it (fly to the *new* item), so the
    observer hears every request; the vehicle moving on by itself is reported on change."""
    seen = []
    s = MissionServer(system_id=1, flavour="ardupilot", on_current=seen.append)
    upload_all(s, [item(i) for i in range(4)])
    s.set_current(1)  # the vehicle moved on to item 1
    assert seen == [1]
    s.set_current(1)  # nothing changed: not reported again
    assert seen == [1]
    s.handle(MissionSetCurrent(**GCS, **TO_VEHICLE, seq=1), 0.0)
    s.handle(CommandLong(**GCS, **TO_VEHICLE, command=MavCmd.DO_SET_MISSION_CURRENT,
                         param1=1), 0.0)
    assert seen == [1, 1, 1]


# --------------------------------------------------------------------------------------------
# Over UDP, with a hand-written misbehaving client
# --------------------------------------------------------------------------------------------

SHORT = ServerTimings(rerequest_s=0.2, give_up_s=1.0)


def wait_ack(conn, timeout_s=5.0):
    """The next MISSION_ACK addressed to ``conn`` (udpin answers every peer it has heard)."""
    return conn.recv_match(MissionAck, timeout_s, lambda m: m.target_system == conn.source_system)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_misbehaving_client_over_udp(flavour, free_udp_port):
    port = free_udp_port()
    server = MissionServer(system_id=1, flavour=flavour, timings=SHORT)
    with ServedMission(server, port) as served, Connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
    ) as bad, Connection(
        f"udpout:127.0.0.1:{port}", source_system=254, source_component=191
    ) as intruder:
        good = [replace(item(i), src_system=0, src_component=0) for i in range(3)]
        bad.send(MissionCount(**TO_VEHICLE, count=3))
        for it in good:
            bad.recv_match((MissionRequest, MissionRequestInt), 5.0)
            bad.send(it)
        assert wait_ack(bad).result == MavMissionResult.ACCEPTED
        before = list(served.call(lambda s: s.mission()))
        assert before == [normalized(it) for it in good]

        # 1. missing items: announce 3, send one, go silent -> cancelled after give_up_s.
        bad.send(MissionCount(**TO_VEHICLE, count=3))
        bad.recv_match((MissionRequest, MissionRequestInt), 5.0)
        bad.send(replace(good[0], lat_deg=1.0))
        assert wait_ack(bad).result == MavMissionResult.OPERATION_CANCELLED
        assert list(served.call(lambda s: s.mission())) == before

        # 2. wrong count: announce 2 but send a third item (seq out of range).
        bad.send(MissionCount(**TO_VEHICLE, count=2))
        bad.recv_match((MissionRequest, MissionRequestInt), 5.0)
        bad.send(replace(good[0], lat_deg=1.0))
        bad.recv_match((MissionRequest, MissionRequestInt), 5.0)
        bad.send(replace(good[2], lat_deg=1.0))
        assert wait_ack(bad).result == MavMissionResult.INVALID_SEQUENCE
        assert list(served.call(lambda s: s.mission())) == before

        # 3. a second uploader while one is in progress.
        bad.send(MissionCount(**TO_VEHICLE, count=2))
        bad.recv_match((MissionRequest, MissionRequestInt), 5.0)
        intruder.send(MissionCount(**TO_VEHICLE, count=1))
        assert wait_ack(intruder).result == MavMissionResult.DENIED
        assert list(served.call(lambda s: s.mission())) == before
        bad.send(MissionAck(**TO_VEHICLE, result=MavMissionResult.OPERATION_CANCELLED))

        # 4. over capacity.
        bad.send(MissionCount(**TO_VEHICLE, count=10_000))
        assert wait_ack(bad).result == MavMissionResult.NO_SPACE
        assert list(served.call(lambda s: s.mission())) == before

        # And nothing stray is left pending: the server answers in order, so the first
        # MISSION_ACK or MISSION_COUNT after a download request is that request's count
        bad.send(MissionRequestList(**TO_VEHICLE))
        first = bad.recv_match((MissionAck, MissionCount), 5.0,
                               lambda m: m.target_system == bad.source_system)
        assert isinstance(first, MissionCount) and first.count == len(before), first
