"""A THREAT_REPORT (id 62000, unknown to MAVProxy) passes a MAVProxy router unchanged."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from stealth_onboard.link.connection import Connection
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import Heartbeat, ThreatKind, ThreatReport
from stealth_onboard.link.signing import SigningConfig
from tests._peers import executable

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

KEY = bytes(range(1, 33))


def report(threat_id: int) -> ThreatReport:
    return ThreatReport(
        threat_id=threat_id, seq=5, time_observed_usec=1_767_225_600_000_001,
        lat_deg=47.1234567, lon_deg=8.7654321, alt_m=512.5, c1=0.25, c2_per_m2=0.0009765625,
        kind=ThreatKind.POPUP, radius_m=30000.0, name="popup-1",
    )


def test_threat_report_through_mavproxy(tmp_path, free_udp_port):
    mavproxy = executable("mavproxy.py")
    master, out_plain, out_signed = free_udp_port(), free_udp_port(), free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{master}",
         f"--out=udpout:127.0.0.1:{out_plain}", f"--out=udpout:127.0.0.1:{out_signed}",
         "--daemon", "--non-interactive", "--no-state", "--default-modules="],
        cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )
    try:
        with Connection(f"udpout:127.0.0.1:{master}", source_system=1,
                        source_component=191) as tx, \
                Connection(f"udpout:127.0.0.1:{master}", source_system=1, source_component=195,
                           signing=SigningConfig(key=KEY, link_id=4)) as tx_signed, \
                Connection(f"udpin:127.0.0.1:{out_plain}", source_system=2,
                           source_component=191) as rx, \
                Connection(f"udpin:127.0.0.1:{out_signed}", source_system=2,
                           source_component=191, signing=SigningConfig(key=KEY)) as rx_signed:
            plain, signed = report(1), report(2)
            got = None
            deadline = time.monotonic() + 30.0  # MAVProxy start-up, generous
            while got is None:
                assert proc.poll() is None, proc.communicate()[0]
                tx.send(Heartbeat())
                tx.send(plain)
                try:
                    got = rx.recv_match(ThreatReport, 0.5, lambda m: m.threat_id == 1)
                except LinkTimeout:
                    if time.monotonic() > deadline:
                        raise
            assert got == ThreatReport(**{**plain.__dict__, "src_system": 1,
                                          "src_component": 191})

            # Signed frames are forwarded byte for byte: a keyed receiver accepts them and
            # rejects the unsigned ones.
            tx_signed.send(signed)
            back = rx_signed.recv_match(ThreatReport, 10.0)
            assert back == ThreatReport(**{**signed.__dict__, "src_system": 1,
                                           "src_component": 195})
            assert rx_signed.stats.unsigned_rejected >= 1
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
