"""The private dialect: generation, cache reuse, THREAT_REPORT round trip, enum values."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from stealth_onboard.link import dialect
from stealth_onboard.link.codec import decode, encode
from stealth_onboard.link.dialect import cache
from stealth_onboard.link.messages import (
    THREAT_REPORT_ID,
    MavCmd,
    MavComponent,
    MavMissionResult,
    MavMissionType,
    MavResult,
    MavType,
    ThreatKind,
    ThreatReport,
)


def f32(x: float) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<f", x))[0]


def report(**kw) -> ThreatReport:
    base = dict(
        threat_id=4_000_000_001, seq=17, time_observed_usec=1_767_225_600_123_456,
        lat_deg=47.1234567, lon_deg=-122.7654321, alt_m=f32(512.25), c1=f32(0.31),
        c2_per_m2=f32(2.5e-9), kind=ThreatKind.POPUP, radius_m=f32(45000.0),
        name="SA-20 EAST 16ch",
    )
    base.update(kw)
    return ThreatReport(**base)


def test_generated_module_has_threat_report(tmp_path):
    module = dialect.load_dialect(tmp_path)
    assert module.MAVLINK_MSG_ID_THREAT_REPORT == THREAT_REPORT_ID == 62000
    assert module.THREAT_KIND_WITHDRAWN == ThreatKind.WITHDRAWN
    generated = list((tmp_path / "dialects").glob("*/stealth_onboard.py"))
    assert len(generated) == 1
    assert {p.name for p in generated[0].parent.glob("*.xml")} >= {
        "stealth_onboard.xml", "common.xml", "standard.xml", "minimal.xml"}


def test_threat_report_round_trip_through_frames():
    d = dialect.load_dialect()
    sender = d.MAVLink(None, srcSystem=42, srcComponent=191)
    receiver = d.MAVLink(None)
    for r in (report(), report(kind=ThreatKind.WITHDRAWN, name="", radius_m=0.0)):
        frame = encode(r, d).pack(sender)
        back = decode(receiver.parse_char(bytearray(frame)))
        assert back == ThreatReport(**{**r.__dict__, "src_system": 42, "src_component": 191})


def test_cache_is_reused(tmp_path):
    calls = []

    def generate(xml: Path, out: Path) -> None:
        calls.append(xml)
        dialect.mavgen_python(xml, out)

    first = cache.ensure_generated(generate, dialect.support_xmls(), root=tmp_path)
    second = cache.ensure_generated(generate, dialect.support_xmls(), root=tmp_path)
    assert first == second and len(calls) == 1
    # No temporary folders left behind.
    assert [p.name for p in (tmp_path / "dialects").iterdir()] == [first.parent.name]


def test_key_follows_the_xml(tmp_path):
    xml = tmp_path / "stealth_onboard.xml"
    xml.write_bytes(cache.DIALECT_XML.read_bytes())
    k1 = cache.dialect_key(xml, dialect.support_xmls())
    xml.write_bytes(xml.read_bytes().replace(b"62000", b"62001"))
    assert cache.dialect_key(xml, dialect.support_xmls()) != k1


def test_env_var_overrides_cache_root(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "c"))
    assert cache.cache_root() == tmp_path / "c"


@pytest.mark.sil
def test_two_processes_generating_at_once(tmp_path):
    code = (
        "import sys; from pathlib import Path; from stealth_onboard.link import dialect; "
        "m = dialect.load_dialect(Path(sys.argv[1])); print(m.MAVLINK_MSG_ID_THREAT_REPORT)"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", code, str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=60) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outs
    assert all(o[0].strip() == b"62000" for o in outs)
    entries = list((tmp_path / "dialects").iterdir())
    assert len(entries) == 1 and (entries[0] / "stealth_onboard.py").is_file()


def test_generation_failure_is_a_dialect_error(tmp_path):
    def broken(xml: Path, out: Path) -> None:
        raise RuntimeError("boom")

    with pytest.raises(cache.DialectError, match="boom"):
        cache.ensure_generated(broken, dialect.support_xmls(), root=tmp_path)
    assert list((tmp_path / "dialects").iterdir()) == []


def test_enum_values_match_the_dialect():
    d = dialect.load_dialect()
    for enum, prefix in ((MavMissionResult, "MAV_MISSION_"), (MavMissionType, "MAV_MISSION_TYPE_"),
                         (MavResult, "MAV_RESULT_"), (MavType, "MAV_TYPE_"),
                         (MavCmd, "MAV_CMD_"), (MavComponent, "MAV_COMP_ID_")):
        for member in enum:
            assert getattr(d, prefix + member.name) == member.value, (enum, member)
    assert len(MavMissionResult) == 16
    assert [m.value for m in MavMissionResult] == list(range(16))
