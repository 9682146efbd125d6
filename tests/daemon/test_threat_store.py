"""ThreatStore: every check, seq handling, snapshots, and property-based fuzzing of the ingest
(report field values, and raw bytes / random frames through a real Connection on 127.0.0.1)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stealth_onboard.daemon.config import ReportBounds
from stealth_onboard.daemon.threat_store import (
    Change,
    IngestResult,
    RejectReason,
    ThreatKey,
    ThreatStore,
)
from stealth_onboard.geo import enu_km_to_geodetic
from stealth_onboard.link.messages import ThreatKind, ThreatReport
from stealth_onboard.physics.rcs import ConstantRcs
from stealth_onboard.scenario import Origin, Threat

ORIGIN = Origin(-35.3632621, 149.1652374, 584.0)
C2 = 6.25e-18


def report(x_km=10.0, y_km=5.0, alt_m=600.0, *, seq=1, threat_id=7, sysid=42, compid=158,
           kind=ThreatKind.POPUP, c1=1.5, c2=C2, **kw) -> ThreatReport:
    lat, lon, _ = enu_km_to_geodetic(x_km, y_km, 0.0, ORIGIN)
    fields = dict(threat_id=threat_id, seq=seq, time_observed_usec=1_767_225_600_000_000,
                  lat_deg=lat, lon_deg=lon, alt_m=alt_m, c1=c1, c2_per_m2=c2, kind=kind,
                  radius_m=30_000.0, name="north", src_system=sysid, src_component=compid)
    fields.update(kw)
    return ThreatReport(**fields)


def store(**bounds) -> ThreatStore:
    return ThreatStore(ORIGIN, ReportBounds(**bounds))


# -- accepted reports ------------------------------------------------------------------------


def test_popup_adds_a_radar_in_local_km():
    s = store()
    res = s.ingest(report(), now_s=12.5)
    assert res == IngestResult(True, 1, None, Change.ADDED, "42/158/7")
    pic = s.snapshot()
    assert pic.picture_id == 1 and pic.ids == ("42/158/7",)
    r = pic.radars[0]
    assert (r.x_km, r.y_km) == pytest.approx((10.0, 5.0), abs=1e-4)  # 10 cm
    assert r.z_km == pytest.approx(0.016, abs=0.01)  # 16 m above the origin, minus curvature
    assert r.kind is ThreatKind.POPUP and r.c2_per_m2 == C2 and r.name == "north"
    assert r.key == ThreatKey(42, 158, 7) and r.seq == 1 and r.changed_s == 12.5
    assert s.last_heard_s("42/158/7") == 12.5


def test_update_unchanged_and_withdraw():
    s = store()
    s.ingest(report(seq=1), 0.0)
    res = s.ingest(report(seq=2), 1.0)  # the same again (a repeat for robustness)
    assert res.accepted and res.change is Change.UNCHANGED and res.picture_id == 1
    assert s.last_heard_s("42/158/7") == 1.0
    res = s.ingest(report(x_km=11.0, seq=3, kind=ThreatKind.KNOWN), 2.0)
    assert res.change is Change.UPDATED and res.picture_id == 2
    assert s.snapshot().radars[0].x_km == pytest.approx(11.0)
    wd = ThreatReport(threat_id=7, seq=4, time_observed_usec=0, lat_deg=0.0, lon_deg=0.0,
                      alt_m=0.0, c1=0.0, c2_per_m2=0.0, kind=ThreatKind.WITHDRAWN,
                      src_system=42, src_component=158)  # other fields may be zero
    res = s.ingest(wd, 3.0)
    assert res.accepted and res.change is Change.REMOVED and res.picture_id == 3
    assert len(s.snapshot()) == 0
    res = s.ingest(dataclasses.replace(wd, seq=5), 4.0)  # withdrawing an absent radar
    assert res.accepted and res.change is Change.UNCHANGED and res.picture_id == 3
    assert s.stats.changes == {Change.ADDED: 1, Change.UNCHANGED: 2, Change.UPDATED: 1,
                               Change.REMOVED: 1}
    assert s.stats.accepted == 5 and s.stats.rejected_total == 0


def test_threats_of_different_senders_are_different_radars():
    s = store()
    s.ingest(report(sysid=1), 0)
    s.ingest(report(sysid=2), 0)
    s.ingest(report(compid=5), 0)
    assert s.snapshot().ids == ("1/158/7", "2/158/7", "42/5/7")


# -- sequence numbers ------------------------------------------------------------------------


def test_duplicate_and_replayed_seq_rejected():
    s = store()
    assert s.ingest(report(seq=10), 0).accepted
    for seq in (10, 9, 0):
        res = s.ingest(report(seq=seq, x_km=3.0), 1)
        assert not res.accepted and res.reason is RejectReason.REPLAYED
    assert s.snapshot().radars[0].x_km == pytest.approx(10.0)
    assert s.stats.rejected == {RejectReason.REPLAYED: 3}


def test_replay_after_withdrawal_rejected():
    s = store()
    s.ingest(report(seq=1), 0)
    s.ingest(report(seq=2, kind=ThreatKind.WITHDRAWN), 0)
    res = s.ingest(report(seq=1), 0)
    assert res.reason is RejectReason.REPLAYED and len(s.snapshot()) == 0


def test_seq_scope_threat_vs_sender():
    by_threat, by_sender = store(), store(seq_scope="sender")
    for st_ in (by_threat, by_sender):
        assert st_.ingest(report(seq=11, threat_id=2), 0).accepted
    # seq 10 of another threat overtaken on the link by seq 11:
    assert by_threat.ingest(report(seq=10, threat_id=1), 0).accepted
    res = by_sender.ingest(report(seq=10, threat_id=1), 0)
    assert res.reason is RejectReason.REPLAYED
    # a restarted sender using new threat ids (docs/protocol.md) is heard with scope threat
    assert by_threat.ingest(report(seq=0, threat_id=100), 0).accepted
    assert not by_sender.ingest(report(seq=0, threat_id=100), 0).accepted


def test_forget_sender_and_no_wraparound():
    s = store(seq_scope="sender")
    assert s.ingest(report(seq=2**32 - 1), 0).accepted
    assert s.ingest(report(seq=0, threat_id=8), 0).reason is RejectReason.REPLAYED
    assert s.ingest(report(seq=5, sysid=43), 0).accepted  # another sender is not affected
    assert s.forget_sender(42, 158) == 1
    assert s.ingest(report(seq=0, threat_id=8), 0).accepted
    assert len(s.snapshot()) == 3  # forgetting keeps the radars


# -- rejected reports ------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
BAD = [
    (dict(lat_deg=NAN), RejectReason.NOT_FINITE),
    (dict(lon_deg=-INF), RejectReason.NOT_FINITE),
    (dict(alt_m=INF), RejectReason.NOT_FINITE),
    (dict(c1=NAN), RejectReason.NOT_FINITE),
    (dict(c2=INF), RejectReason.NOT_FINITE),
    (dict(radius_m=NAN), RejectReason.NOT_FINITE),
    (dict(c1=10**400), RejectReason.NOT_FINITE),
    (dict(lat_deg=90.5), RejectReason.LAT_LON),
    (dict(lon_deg=-180.01), RejectReason.LAT_LON),
    (dict(alt_m=-600.0), RejectReason.ALTITUDE),
    (dict(alt_m=20000.0), RejectReason.ALTITUDE),
    (dict(c1=0.0), RejectReason.C1),
    (dict(c1=-1.5), RejectReason.C1),
    (dict(c1=25.0), RejectReason.C1),
    (dict(c2=0.0), RejectReason.C2),
    (dict(c2=-C2), RejectReason.C2),
    (dict(c2=1e-3), RejectReason.C2),
    (dict(c2=1e-30), RejectReason.C2),
    (dict(radius_m=-1.0), RejectReason.RADIUS),
    (dict(x_km=400.0), RejectReason.TOO_FAR),
    (dict(kind=3), RejectReason.UNKNOWN_KIND),
    (dict(kind=255), RejectReason.UNKNOWN_KIND),
    (dict(kind=True), RejectReason.UNKNOWN_KIND),
    (dict(kind="popup"), RejectReason.UNKNOWN_KIND),
    (dict(kind=None), RejectReason.UNKNOWN_KIND),
    (dict(seq=-1), RejectReason.MALFORMED),
    (dict(seq=2**32), RejectReason.MALFORMED),
    (dict(seq=1.0), RejectReason.MALFORMED),
    (dict(threat_id="7"), RejectReason.MALFORMED),
    (dict(sysid=256), RejectReason.MALFORMED),
    (dict(compid=-1), RejectReason.MALFORMED),
    (dict(time_observed_usec=-5), RejectReason.MALFORMED),
    (dict(lat_deg="47.5"), RejectReason.MALFORMED),
    (dict(alt_m=None), RejectReason.MALFORMED),
    (dict(c1=True), RejectReason.MALFORMED),
    (dict(name=b"north"), RejectReason.MALFORMED),
]


@pytest.mark.parametrize(("change", "reason"), BAD, ids=[f"{c}" for c, _ in BAD])
def test_bad_report_rejected_and_counted(change, reason):
    s = store()
    s.ingest(report(seq=1, threat_id=1), 0)  # something in the picture already
    before = s.snapshot()
    res = s.ingest(report(**{"seq": 5, **change}), 1.0)
    assert not res.accepted and res.reason is reason and res.change is None and res.detail
    assert res.picture_id == before.picture_id
    assert s.snapshot() == before
    assert s.stats.rejected == {reason: 1} and s.stats.accepted == 1
    # the rejected report did not use up its seq: a good one with the same seq is accepted
    assert s.ingest(report(seq=5), 2.0).accepted


def test_numpy_numbers_are_numbers():
    s = store()
    r = report(seq=np.int64(3), threat_id=np.uint32(9), c1=np.float32(1.5),
               alt_m=np.float64(600.0), kind=np.int8(1))
    res = s.ingest(r, 0)
    assert res.accepted and res.radar_id == "42/158/9"
    radar = s.snapshot().radars[0]
    assert type(radar.c1) is float and type(radar.seq) is int and radar.kind is ThreatKind.POPUP
    assert s.ingest(report(seq=4, c1=np.bool_(True)), 0).reason is RejectReason.MALFORMED


def test_not_a_report_at_all():
    s = store()
    for thing in (None, object(), 42, "THREAT_REPORT", {"seq": 1}):
        res = s.ingest(thing, 0)
        assert res.reason is RejectReason.MALFORMED
    assert s.stats.rejected_total == 5 and len(s.snapshot()) == 0


def test_too_many_threats():
    s = ThreatStore(ORIGIN, ReportBounds(max_threats=2),
                    known=[Threat("T1", 1, 1, 0, 1.5, C2)])  # file radars do not count
    assert s.ingest(report(threat_id=1, seq=1), 0).accepted
    assert s.ingest(report(threat_id=2, seq=2), 0).accepted
    assert s.ingest(report(threat_id=3, seq=3), 0).reason is RejectReason.TOO_MANY
    assert s.ingest(report(threat_id=2, seq=4, x_km=2.0), 0).change is Change.UPDATED
    assert s.ingest(report(threat_id=2, seq=5, kind=ThreatKind.WITHDRAWN), 0).accepted
    assert s.ingest(report(threat_id=3, seq=6), 0).accepted


def test_bounds_are_inclusive_and_configurable():
    s = store(c1=(1.0, 2.0), c2_per_m2=(1e-18, 1e-17), alt_m=(0.0, 100.0), max_distance_km=20)
    assert s.ingest(report(seq=1, c1=1.0, c2=1e-18, alt_m=0.0), 0).accepted
    assert s.ingest(report(seq=2, c1=2.0, c2=1e-17, alt_m=100.0), 0).accepted
    assert s.ingest(report(seq=3, x_km=19.9, y_km=0.0, c1=1.5, alt_m=50.0), 0).accepted
    res = s.ingest(report(seq=4, x_km=20.1, y_km=0.0, c1=1.5, alt_m=50.0), 0)
    assert res.reason is RejectReason.TOO_FAR


def test_antipode_is_too_far():
    s = store()
    lat, lon = -ORIGIN.lat_deg, ORIGIN.lon_deg - 180.0  # straight below, 12 700 km away
    res = s.ingest(report(lat_deg=lat, lon_deg=lon), 0)
    assert res.reason is RejectReason.TOO_FAR and "km from the origin" in res.detail


def test_name_is_made_printable():
    s = store()
    s.ingest(report(name="a\x00b\ufffd" + "x" * 30), 0)
    assert s.snapshot().radars[0].name == "a?b?" + "x" * 12


# -- known threats and snapshots -------------------------------------------------------------


def test_known_threats_are_picture_zero_and_cannot_be_withdrawn():
    known = [Threat("T1", 8, 10, 0, 1.5, C2), Threat("T2", 13, 18, 0, 1.5, C2)]
    s = ThreatStore(ORIGIN, ReportBounds(), known)
    pic = s.snapshot()
    assert pic.picture_id == 0 and pic.ids == ("T1", "T2")
    t1 = pic.get("T1")
    assert t1 is not None and t1.key is None and t1.kind is ThreatKind.KNOWN
    assert (t1.lat_deg, t1.lon_deg) != (0.0, 0.0)
    res = s.ingest(report(threat_id=1, kind=ThreatKind.WITHDRAWN), 0)
    assert res.change is Change.UNCHANGED and s.snapshot().ids == ("T1", "T2")
    with pytest.raises(ValueError, match="reserved"):
        ThreatStore(ORIGIN, ReportBounds(), [Threat("1/2/3", 1, 1, 0, 1.5, C2)])
    with pytest.raises(ValueError, match="twice"):
        ThreatStore(ORIGIN, ReportBounds(), known + known)


def test_snapshot_is_immutable_and_tracks_changes_since():
    s = store()
    s.ingest(report(threat_id=1, seq=1), 0)
    s.ingest(report(threat_id=2, seq=2), 0)
    first = s.snapshot()
    assert first.changed == {"42/158/1", "42/158/2"} and first.since is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.radars[0].x_km = 0.0  # type: ignore[misc]
    s.ingest(report(threat_id=1, seq=3, x_km=12.0), 1)
    s.ingest(report(threat_id=2, seq=4, kind=ThreatKind.WITHDRAWN), 1)
    s.ingest(report(threat_id=3, seq=5), 1)
    later = s.snapshot(since=first.picture_id)
    assert later.picture_id == first.picture_id + 3
    assert later.changed == {"42/158/1", "42/158/3"} and later.removed == {"42/158/2"}
    assert first.ids == ("42/158/1", "42/158/2")  # the old snapshot did not move
    assert first.radars[0].x_km == pytest.approx(10.0)
    assert s.snapshot(since=later.picture_id).changed == frozenset()
    s.ingest(report(threat_id=2, seq=6), 2)  # back again: changed, not removed
    back = s.snapshot(since=first.picture_id)
    assert "42/158/2" in back.changed and not back.removed


def test_picture_as_radar_net():
    s = ThreatStore(ORIGIN, ReportBounds(), [Threat("T1", 8, 10, 0, 1.5, C2)])
    s.ingest(report(), 0)
    net = s.snapshot().net(ConstantRcs(1.0), scans=3)
    assert net.ids == ["42/158/7", "T1"]
    p = net.p_net(np.array([[10.0, 5.0, 2.0], [200.0, 200.0, 2.0]]), 0.0, 0.0)
    assert p[0] > 0.5 > 1e-3 > p[1]


# -- property-based: random and malformed field values ---------------------------------------

_garbage = st.one_of(st.none(), st.booleans(), st.text(max_size=5), st.binary(max_size=5),
                     st.just(object()), st.lists(st.integers(), max_size=2))
_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-1e6, 1e6), st.integers(-(2**70), 2**70), _garbage)
_ints = st.one_of(st.integers(-5, 2**33), st.integers(-(2**70), 2**70), st.floats(), _garbage)


_FIELDS = ("threat_id", "seq", "time_observed_usec", "lat_deg", "lon_deg", "alt_m", "c1",
           "c2_per_m2", "kind", "radius_m", "name", "src_system", "src_component")


@st.composite
def wild_reports(draw):
    """A THREAT_REPORT that is plausible, or has a few wild fields, or is wild all over."""
    x, y = draw(st.floats(-400, 400)), draw(st.floats(-400, 400))
    lat, lon, _ = enu_km_to_geodetic(x, y, 0.0, ORIGIN)
    mode = draw(st.sampled_from(["plausible", "one_off", "some", "all"]))
    wild = {"plausible": set(), "one_off": set(), "all": set(_FIELDS),
            "some": draw(st.sets(st.sampled_from(_FIELDS), min_size=1, max_size=3))}[mode]
    strategies = {
        "threat_id": (st.integers(0, 5), _ints),
        "seq": (st.integers(0, 50), _ints),
        "time_observed_usec": (st.integers(0, 2**64 - 1), _ints),
        "lat_deg": (st.just(lat), st.one_of(st.floats(-90, 90), _floats)),  # anywhere on
        "lon_deg": (st.just(lon), st.one_of(st.floats(-180, 180), _floats)),  # Earth, or not
        "alt_m": (st.floats(-1000, 12000), _floats),
        "c1": (st.floats(0.0, 30.0), _floats),
        "c2_per_m2": (st.sampled_from([C2, 1e-20, 1e-10, 1e-5, 0.0]), _floats),
        "kind": (st.sampled_from(list(ThreatKind)), st.one_of(st.integers(-3, 300), _garbage)),
        "radius_m": (st.floats(0, 1e5), _floats),
        "name": (st.text(max_size=20), _garbage),
        "src_system": (st.integers(1, 3), _ints),
        "src_component": (st.integers(1, 3), _ints),
    }
    values = {f: draw(strategies[f][1] if f in wild else strategies[f][0]) for f in _FIELDS}
    if mode == "one_off":  # well-formed, one field just outside what the store accepts
        field, bad = draw(st.sampled_from(sorted(_JUST_OFF.items())))
        values[field] = draw(bad)
    return ThreatReport(**values)


# Well-typed values just beyond each check of the store (ReportBounds defaults): the draw reaches
# every reject reason by construction instead of by luck (hypothesis' choices also shift with
# the modules a test run has imported).
_JUST_OFF = {
    "lat_deg": st.sampled_from([90.5, -91.0, math.nan]),
    "lon_deg": st.sampled_from([180.5, -200.0, math.inf]),
    "alt_m": st.sampled_from([-501.0, 10000.5, -math.inf]),
    "c1": st.sampled_from([0.0, -1.0, 20.5, math.nan]),
    "c2_per_m2": st.sampled_from([0.0, 1e-27, 1e-8]),
    "kind": st.integers(3, 255),
    "radius_m": st.sampled_from([-1.0, -1e-3]),
    "threat_id": st.integers(6, 9),  # new radars: beyond max_threats = 4 sooner or later
    "seq": st.just(0),  # a duplicate / replay of an earlier report's seq
}


def _assert_valid_picture(s: ThreatStore, bounds: ReportBounds) -> None:
    for r in s.snapshot().radars:
        values = (r.x_km, r.y_km, r.z_km, r.c1, r.c2_per_m2, r.lat_deg, r.lon_deg, r.alt_m)
        assert all(isinstance(v, float) and math.isfinite(v) for v in values)
        assert bounds.c1[0] <= r.c1 <= bounds.c1[1]
        assert bounds.c2_per_m2[0] <= r.c2_per_m2 <= bounds.c2_per_m2[1]
        assert bounds.alt_m[0] <= r.alt_m <= bounds.alt_m[1]
        assert math.hypot(r.x_km, r.y_km, r.z_km) <= bounds.max_distance_km
        assert r.kind in (ThreatKind.KNOWN, ThreatKind.POPUP)


def _ingest_checked(s: ThreatStore, rep, now_s: float) -> IngestResult:
    before, stats = s.snapshot(), s.stats
    res = s.ingest(rep, now_s)  # must never raise
    after = s.stats
    if res.accepted:
        assert res.reason is None and after.accepted == stats.accepted + 1
        assert after.rejected_total == stats.rejected_total
        if res.change is Change.UNCHANGED:
            assert s.snapshot() == before
        else:
            assert s.snapshot().picture_id == before.picture_id + 1
    else:
        assert isinstance(res.reason, RejectReason)
        assert s.snapshot() == before  # nothing applied, not even half-way
        assert after.rejected_total == stats.rejected_total + 1
        assert after.rejected[res.reason] == stats.rejected.get(res.reason, 0) + 1
        assert after.accepted == stats.accepted
    return res


def test_fuzz_ingest_never_raises_never_applies_invalid():
    seen = {"accepted": 0, "reasons": set()}

    @settings(max_examples=100, deadline=None)
    @given(st.lists(wild_reports(), min_size=1, max_size=8),
           st.sampled_from(["threat", "sender"]))
    def run(reports, scope):
        bounds = ReportBounds(seq_scope=scope, max_threats=4)
        s = ThreatStore(ORIGIN, bounds)
        for i, rep in enumerate(reports):
            res = _ingest_checked(s, rep, float(i))
            _assert_valid_picture(s, bounds)
            seen["accepted"] += res.accepted
            seen["reasons"].add(res.reason)
        total = s.stats
        assert total.accepted + total.rejected_total == len(reports)

    run()
    # not vacuous: good reports got in, and bad ones were refused for many reasons
    assert seen["accepted"] > 20
    assert len(seen["reasons"] - {None}) >= 8, seen["reasons"]


# -- property-based: raw bytes and random frames through a real Connection --------------------


@pytest.fixture(scope="module")
def udp_link():
    """A udpin Connection on 127.0.0.1 and a raw socket aimed at it."""
    import socket

    from stealth_onboard.link.connection import Connection

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    conn = Connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=195)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        yield conn, sock, port
    finally:
        sock.close()
        conn.close()


def _frames(dialect):
    """Strategy: raw garbage, THREAT_REPORT frames with random field values (valid CRC),
    and such frames cut or with a flipped byte."""
    f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)

    @st.composite
    def frame(draw):
        mav = dialect.MAVLink(None, srcSystem=draw(st.integers(0, 255)),
                              srcComponent=draw(st.integers(0, 255)))
        msg = dialect.MAVLink_threat_report_message(
            draw(st.integers(0, 2**64 - 1)), draw(st.integers(0, 2**32 - 1)),
            draw(st.integers(0, 2**32 - 1)), draw(st.integers(-(2**31), 2**31 - 1)),
            draw(st.integers(-(2**31), 2**31 - 1)), draw(f32), draw(f32), draw(f32),
            draw(st.integers(0, 255)), draw(f32), draw(st.binary(max_size=16)))
        data = bytearray(msg.pack(mav))
        how = draw(st.sampled_from(["whole", "cut", "flip"]))
        if how == "cut":
            data = data[: draw(st.integers(0, len(data) - 1))]
        elif how == "flip":
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
        return bytes(data)

    @st.composite
    def report_frame(draw, plausible: bool):
        """A THREAT_REPORT frame as an emitter sends it: a radar within 50 km of the origin
        (``plausible``), or one as ``wild_reports`` draws it, encoded whole when its fields
        fit the wire (else garbage)."""
        from stealth_onboard.link.codec import encode

        if plausible:
            lat, lon, _ = enu_km_to_geodetic(draw(st.floats(-50, 50)),
                                             draw(st.floats(-50, 50)), 0.0, ORIGIN)
            rep = ThreatReport(threat_id=draw(st.integers(0, 5)), seq=draw(st.integers(0, 50)),
                               time_observed_usec=0, lat_deg=lat, lon_deg=lon,
                               alt_m=draw(st.floats(0, 500)), c1=draw(st.floats(0.5, 3.0)),
                               c2_per_m2=C2, kind=ThreatKind.KNOWN)
        else:
            rep = draw(wild_reports())
        mav = dialect.MAVLink(None, srcSystem=draw(st.integers(1, 3)), srcComponent=1)
        try:
            return bytes(encode(rep, dialect).pack(mav))
        except Exception:  # a wild field that no frame can carry: garbage instead
            return b"\xfd\x00"

    return st.lists(st.one_of(st.binary(min_size=1, max_size=300), frame(),
                              report_frame(True), report_frame(False)), min_size=1, max_size=4)


def test_fuzz_link_bytes_to_store(udp_link):
    conn, sock, port = udp_link
    from stealth_onboard.link.messages import Heartbeat

    dialect = conn.dialect
    marker = dialect.MAVLink(None, srcSystem=99, srcComponent=99)
    tags = itertools.count(1)
    counts = {"reports": 0, "examples": 0, "accepted": 0, "pictures": 0}

    @settings(max_examples=40, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(_frames(dialect))
    def run(datagrams):
        s = ThreatStore(ORIGIN, ReportBounds())
        fed = 0
        for d in datagrams:
            sock.sendto(d, ("127.0.0.1", port))
        # A clean HEARTBEAT marks the end, tagged with this example's number in custom_mode
        # (one resent for an earlier example is not this one's end); resent in case garbage
        # swallowed it. Reading stops at it, not at a silence.
        tag = next(tags)
        sentinel = dialect.MAVLink_heartbeat_message(18, 8, 0, tag, 4, 3).pack(marker)

        def is_end(msg):
            return isinstance(msg, Heartbeat) and msg.src_system == 99 and msg.custom_mode == tag

        for _ in range(20):
            sock.sendto(sentinel, ("127.0.0.1", port))
            got_sentinel = False
            for msg in _drain(conn, until=is_end):
                if is_end(msg):
                    got_sentinel = True
                elif isinstance(msg, ThreatReport):
                    _ingest_checked(s, msg, 0.0)
                    _assert_valid_picture(s, s.bounds)
                    fed += 1
            if got_sentinel:
                break
        assert got_sentinel, "the link stopped delivering after garbage"
        assert s.stats.accepted + s.stats.rejected_total == fed
        counts["reports"] += fed
        counts["accepted"] += s.stats.accepted
        counts["pictures"] += bool(s.snapshot().radars)
        counts["examples"] += 1

    run()
    # not vacuous: frames reached the store, some were accepted, and non-empty pictures were
    # checked radar by radar
    assert counts["reports"] > 0
    assert counts["accepted"] >= 5 and counts["pictures"] >= 5, counts


def _drain(conn, wait_s: float = 0.05, until=None):
    """What ``conn`` delivers until ``wait_s`` of silence, or up to the first message that
    ``until`` accepts."""
    from stealth_onboard.link.errors import LinkTimeout

    out = []
    while True:
        try:
            out.append(conn.recv(wait_s))
        except LinkTimeout:
            return out
        if until is not None and until(out[-1]):
            return out
