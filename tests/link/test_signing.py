"""MAVLink 2 signing: keyed peers talk; unsigned and wrongly signed frames are rejected."""

from __future__ import annotations

import contextlib
import socket

import pytest

from stealth_onboard.link.connection import Connection
from stealth_onboard.link.errors import KeyFileError, LinkTimeout
from stealth_onboard.link.messages import Heartbeat, MavType, StatusText, ThreatReport
from stealth_onboard.link.signing import SigningConfig, key_from_passphrase, load_key_file

KEY = bytes(range(32))
OTHER_KEY = bytes(reversed(range(32)))


def threat() -> ThreatReport:
    return ThreatReport(threat_id=1, seq=1, time_observed_usec=1, lat_deg=47.0, lon_deg=8.0,
                        alt_m=400.0, c1=0.5, c2_per_m2=0.0009765625)


def read_until(vehicle, done, tries: int = 100) -> list:
    """Read ``vehicle`` in 0.05 s waits until ``done(vehicle.stats)`` (at most ``tries``
    waits); the messages it delivered meanwhile. Returns as soon as the frames sent are
    counted, instead of waiting out a fixed time for messages that should not come."""
    delivered = []
    for _ in range(tries):
        if done(vehicle.stats):
            break
        with contextlib.suppress(LinkTimeout):
            delivered.append(vehicle.recv(0.05))
    return delivered


@pytest.fixture
def signed_vehicle(free_udp_port):
    port = free_udp_port()
    with Connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1,
                    signing=SigningConfig(key=KEY, link_id=1)) as vehicle:
        yield vehicle, port


def test_keyed_peers_exchange_messages(signed_vehicle):
    vehicle, port = signed_vehicle
    with Connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191,
                    signing=SigningConfig(key=KEY, link_id=2)) as companion:
        companion.send(Heartbeat())
        companion.send(threat())
        assert isinstance(vehicle.recv_match(Heartbeat, 5.0), Heartbeat)
        assert vehicle.recv_match(ThreatReport, 5.0).threat_id == 1
        vehicle.send(Heartbeat(type=MavType.FIXED_WING))
        assert companion.recv_match(Heartbeat, 5.0).type == MavType.FIXED_WING
    assert vehicle.stats.unsigned_rejected == vehicle.stats.bad_signature == 0


def test_unsigned_is_rejected_and_counted(signed_vehicle):
    vehicle, port = signed_vehicle
    with Connection(f"udpout:127.0.0.1:{port}", source_system=1,
                    source_component=191) as plain:
        plain.send(Heartbeat())
        plain.send(threat())
        assert read_until(vehicle, lambda st: st.unsigned_rejected >= 2) == []
    assert vehicle.stats.unsigned_rejected == 2
    assert vehicle.stats.received == 0


def test_wrong_key_is_rejected_and_counted(signed_vehicle):
    vehicle, port = signed_vehicle
    with Connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191,
                    signing=SigningConfig(key=OTHER_KEY)) as forger:
        forger.send(StatusText(text="let me in"))
        forger.send(Heartbeat())
        assert read_until(vehicle, lambda st: st.bad_signature >= 2) == []
    assert vehicle.stats.bad_signature == 2
    assert vehicle.stats.received == 0


def test_unknown_ids_are_checked_too(signed_vehicle):
    """pymavlink lets ids it does not know skip the signature check; we do not."""
    vehicle, port = signed_vehicle
    frame = bytes([0xFD, 1, 0, 0, 0, 5, 5]) + (63000).to_bytes(3, "little") + b"\x00\x00\x00"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(frame, ("127.0.0.1", port))
        s.sendto(frame[:2] + b"\x01" + frame[3:] + bytes(13), ("127.0.0.1", port))
    assert read_until(vehicle, lambda st: st.unsigned_rejected + st.bad_signature >= 2) == []
    assert vehicle.stats.unsigned_rejected == 1
    assert vehicle.stats.bad_signature == 1


def test_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex().upper() + "\n")
    assert load_key_file(raw) == load_key_file(hexed) == KEY
    cfg = SigningConfig.from_key_file(hexed, link_id=3)
    assert cfg.key == KEY and cfg.link_id == 3 and KEY.hex() not in repr(cfg)

    short = tmp_path / "short.key"
    short.write_text("abc123")
    with pytest.raises(KeyFileError, match=r"short\.key"):
        load_key_file(short)
    with pytest.raises(KeyFileError, match=r"missing\.key"):
        load_key_file(tmp_path / "missing.key")
    with pytest.raises(ValueError):
        SigningConfig(key=b"too short")


def test_passphrase_key_is_mavproxys():
    import hashlib

    assert key_from_passphrase("secret") == hashlib.sha256(b"secret").digest()
