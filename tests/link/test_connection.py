"""Connection over UDP loopback: every message type, raw messages, bad data, timeouts, tlog."""

from __future__ import annotations

import itertools
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stealth_onboard.link.codec import encode
from stealth_onboard.link.connection import Connection, HeartbeatSender
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import (
    Attitude,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MavCmd,
    MavMissionResult,
    MavMissionType,
    MavResult,
    MavType,
    Message,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionItemLegacy,
    MissionItemReached,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RawMessage,
    StatusText,
    SysStatus,
    ThreatKind,
    ThreatReport,
    VfrHud,
    set_message_interval,
)
from stealth_onboard.link.tlog import read_tlog

# Values chosen to survive float32 and the wire scalings exactly.
SAMPLES: list[Message] = [
    Heartbeat(type=MavType.FIXED_WING, autopilot=3, base_mode=217, custom_mode=10,
              system_status=4),
    SysStatus(sensors_present=7, load_pct=12.5, voltage_battery_v=12.6,
              battery_remaining_pct=80),
    SysStatus(),
    GlobalPositionInt(time_boot_ms=1234, lat_deg=47.3977419, lon_deg=8.5455938, alt_m=488.123,
                      relative_alt_m=100.5, vx_m_s=21.25, vy_m_s=-3.5, vz_m_s=0.25,
                      hdg_deg=271.5),
    GlobalPositionInt(hdg_deg=None),
    Attitude(time_boot_ms=5, roll_rad=0.5, pitch_rad=-0.125, yaw_rad=3.0, yawspeed_rad_s=0.25),
    VfrHud(airspeed_m_s=22.5, groundspeed_m_s=24.0, heading_deg=270, throttle_pct=55,
           alt_m=488.5, climb_m_s=-1.5),
    MissionCount(target_system=1, target_component=1, count=12, mission_type=MavMissionType.FENCE),
    MissionRequest(target_system=1, target_component=191, seq=3),
    MissionRequestInt(target_system=1, target_component=191, seq=4),
    MissionItemInt(target_system=1, target_component=1, seq=2, command=MavCmd.NAV_LOITER_UNLIM,
                   param3=80.0, lat_deg=-33.8688197, lon_deg=151.2092955, alt_m=150.0),
    MissionItemLegacy(target_system=1, target_component=1, seq=1, lat_deg=47.25, lon_deg=8.5,
                      alt_m=100.0),
    MissionAck(target_system=1, target_component=191, result=MavMissionResult.INVALID_SEQUENCE),
    MissionCurrent(seq=3, total=9),
    MissionItemReached(seq=3),
    MissionClearAll(target_system=1, target_component=1, mission_type=MavMissionType.ALL),
    MissionSetCurrent(target_system=1, target_component=1, seq=4),
    MissionRequestList(target_system=1, target_component=1),
    CommandLong(target_system=1, target_component=1, command=MavCmd.DO_SET_MISSION_CURRENT,
                param1=3.0),
    set_message_interval(target_system=1, target_component=1, message_id=33, interval_s=0.2),
    CommandAck(command=MavCmd.MISSION_START, result=MavResult.UNSUPPORTED, target_system=1,
               target_component=191),
    StatusText(severity=4, text="threat 7 popped up at 12 km"),
    ParamRequestList(target_system=1, target_component=1),
    ParamRequestRead(target_system=1, target_component=1, param_id="ROLL_LIMIT_DEG"),
    ParamSet(target_system=1, target_component=1, param_id="ROLL_LIMIT_DEG", param_value=45.0),
    ParamValue(param_id="ROLL_LIMIT_DEG", param_value=65.0, param_count=900, param_index=3),
    HomePosition(lat_deg=47.3977419, lon_deg=8.5455938, alt_m=488.0, z_m=-1.5, time_usec=99),
    ThreatReport(threat_id=7, seq=1, time_observed_usec=1_700_000_000_000_000, lat_deg=47.5,
                 lon_deg=8.25, alt_m=420.0, c1=0.5, c2_per_m2=0.0009765625,
                 kind=ThreatKind.KNOWN, radius_m=30000.0, name="north"),
]


@pytest.fixture
def pair(free_udp_port):
    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1) as vehicle, \
            Connection(f"udpout:127.0.0.1:{port}", source_system=1,
                       source_component=191) as companion:
        yield vehicle, companion, port


def collect(conn: Connection, n: int, timeout_s: float = 5.0) -> list[Message]:
    return [conn.recv(timeout_s) for _ in range(n)]


def test_every_message_type_round_trips(pair):
    vehicle, companion, _ = pair
    for m in SAMPLES:
        companion.send(m)
    got = collect(vehicle, len(SAMPLES))
    assert [type(g) for g in got] == [type(m) for m in SAMPLES]
    for sent, back in zip(SAMPLES, got, strict=True):
        assert (back.src_system, back.src_component) == (1, 191)
        expected = type(sent)(**{**sent.__dict__, "src_system": 1, "src_component": 191})
        assert back == expected, (sent, back)
    assert vehicle.stats.received == len(SAMPLES)
    assert companion.stats.sent == len(SAMPLES)


def test_udpin_answers_its_peer(pair):
    vehicle, companion, _ = pair
    companion.send(Heartbeat())
    vehicle.recv_match(Heartbeat, 5.0)
    vehicle.send(Heartbeat(type=MavType.FIXED_WING))
    hb = companion.recv_match(Heartbeat, 5.0)
    assert hb.type == MavType.FIXED_WING and hb.src_component == 1


def test_timeout_raises(pair):
    vehicle, _, _ = pair
    with pytest.raises(LinkTimeout):
        vehicle.recv(0.05)
    with pytest.raises(LinkTimeout):
        vehicle.recv_match(Heartbeat, 0.05)
    assert vehicle.poll() == []


def test_recv_match_keeps_what_it_skips(pair):
    vehicle, companion, _ = pair
    companion.send(StatusText(text="one"))
    companion.send(SAMPLES[-1])
    companion.send(Heartbeat())
    assert isinstance(vehicle.recv_match(Heartbeat, 5.0), Heartbeat)
    skipped = vehicle.poll()
    assert [type(m) for m in skipped] == [StatusText, ThreatReport]


def _raw_send(port: int, data: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, ("127.0.0.1", port))


def _frame(conn: Connection, msg: Message, src=(9, 9)) -> bytearray:
    packer = conn.dialect.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    return bytearray(encode(msg, conn.dialect).pack(packer))


def test_unknown_and_unmapped_messages_come_back_raw(pair):
    vehicle, _, port = pair
    # A common.xml message without a project dataclass.
    packer = vehicle.dialect.MAVLink(None, srcSystem=3, srcComponent=4)
    _raw_send(port, bytes(vehicle.dialect.MAVLink_system_time_message(5, 7).pack(packer)))
    # An id our dialect does not know at all.
    payload = b"\x01\x02\x03"
    frame = bytes([0xFD, len(payload), 0, 0, 0, 3, 4]) + (63000).to_bytes(3, "little") \
        + payload + b"\x00\x00"
    _raw_send(port, frame)
    a, b = collect(vehicle, 2)
    assert isinstance(a, RawMessage) and a.type == "SYSTEM_TIME"
    assert a.fields["time_unix_usec"] == 5 and (a.src_system, a.src_component) == (3, 4)
    assert isinstance(b, RawMessage) and b.type == "UNKNOWN_63000" and b.msg_id == 63000
    assert (b.src_system, b.src_component) == (3, 4)
    assert vehicle.stats.unknown == 1


def test_bad_data_is_counted_not_raised(pair):
    vehicle, _, port = pair
    good = _frame(vehicle, Heartbeat())
    bad = bytearray(good)
    bad[12] ^= 0xFF  # payload byte: CRC no longer matches
    _raw_send(port, bytes(bad))
    _raw_send(port, b"\x00garbage\x01\x02")
    _raw_send(port, bytes(good))
    assert isinstance(vehicle.recv(5.0), Heartbeat)
    assert vehicle.stats.bad_crc == 1
    assert vehicle.stats.bad_data >= 1
    assert vehicle.stats.received == 1


def test_heartbeat_sender_period(pair):
    vehicle, companion, _ = pair
    sender = HeartbeatSender(companion, Heartbeat(type=MavType.ONBOARD_CONTROLLER), period_s=1.0)
    sent = [sender.tick(t) for t in (0.0, 0.5, 0.99, 1.0, 1.5, 2.2)]
    assert sent == [True, False, False, True, False, True]
    sender.update(system_status=5)
    assert sender.tick(10.0)
    beats = collect(vehicle, 4)
    assert [b.system_status for b in beats] == [4, 4, 4, 5]


def _tlog_seqs(path) -> list[int]:
    """The MAVLink sequence byte of every frame of a tlog (8-byte time, then the frame)."""
    data, seqs, i = path.read_bytes(), [], 0
    while i < len(data):
        frame = data[i + 8:]
        assert frame[0] == 0xFD, "a MAVLink 2 frame after each time stamp"
        seqs.append(frame[4])
        i += 8 + 12 + frame[1] + (13 if frame[2] & 1 else 0)
    return seqs


def test_send_is_safe_from_two_threads(tmp_path, free_udp_port):
    """Two threads sending at once (the link thread's HEARTBEAT and the cycle's uploads):
    every frame goes out whole, with its own sequence number, logged in the order sent."""
    import sys
    import threading

    port = free_udp_port()
    tlog = tmp_path / "two.tlog"
    n = 300
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can
    try:
        with Connection(f"udpin:127.0.0.1:{port}", source_system=1,
                        source_component=1) as vehicle, \
                Connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191,
                           tlog_path=tlog) as companion:
            beat = HeartbeatSender(companion, Heartbeat(), period_s=1e-9)
            threads = [threading.Thread(target=lambda: [beat.tick(float(k)) for k in range(n)]),
                       threading.Thread(target=lambda: [companion.send(SAMPLES[-1])
                                                        for _ in range(n)])]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            got = 0
            with pytest.raises(LinkTimeout):  # drain until quiet (UDP may drop some of a burst)
                while True:
                    vehicle.recv(0.5)
                    got += 1
            assert companion.stats.sent == 2 * n
            assert got > 0 and vehicle.stats.bad_crc == vehicle.stats.bad_data == 0
    finally:
        sys.setswitchinterval(old)
    seqs = _tlog_seqs(tlog)
    assert len(seqs) == 2 * n
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs)), "frames out of order"


@pytest.mark.sil  # starts a Python process
def test_tlog_is_readable_by_pymavlink(tmp_path, free_udp_port):
    port = free_udp_port()
    tlog = tmp_path / "flight.tlog"
    with Connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1) as vehicle, \
            Connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191,
                       tlog_path=tlog) as companion:
        companion.send(Heartbeat())
        companion.send(SAMPLES[-1])  # THREAT_REPORT
        vehicle.recv(5.0)
        vehicle.recv(5.0)
        vehicle.send(Heartbeat(type=MavType.FIXED_WING))
        vehicle.send(MissionCurrent(seq=2, total=5))
        companion.recv(5.0)
        companion.recv(5.0)
    data = tlog.read_bytes()
    usec = struct.unpack(">Q", data[:8])[0]
    assert abs(usec / 1e6 - time.time()) < 3600 and data[8] == 0xFD

    records = list(read_tlog(tlog))  # pymavlink.mavutil.mavlink_connection underneath
    kinds = [type(m).__name__ for _, m in records]
    assert kinds == ["Heartbeat", "ThreatReport", "Heartbeat", "MissionCurrent"]
    assert records[1][1] == ThreatReport(**{**SAMPLES[-1].__dict__, "src_system": 1,
                                            "src_component": 191})
    assert all(abs(t - time.time()) < 3600 for t, _ in records)

    # And an independent reader: pymavlink's own mavlogdump (stock dialect).
    dump = subprocess.run(
        [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), str(tlog)],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    assert dump.count("HEARTBEAT") == 2 and "MISSION_CURRENT" in dump


def test_recv_all_takes_the_batch_or_nothing(pair):
    vehicle, companion, _ = pair
    assert vehicle.recv_all(0.05) == []  # nothing sent: empty after the wait, no raise
    for status in (3, 4, 5):
        companion.send(Heartbeat(system_status=status))
    got = vehicle.recv_all(5.0)
    while len(got) < 3:  # the last datagrams may still be in flight after the first
        got += vehicle.recv_all(5.0)
    assert [m.system_status for m in got] == [3, 4, 5]
