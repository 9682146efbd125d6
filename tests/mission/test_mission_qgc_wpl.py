"""stealth_onboard.mission.qgc_wpl: QGC WPL 110 files, checked against pymavlink's loader."""

import dataclasses
import math

import pytest

from stealth_onboard.mission.files import MissionFileError
from stealth_onboard.mission.items import MissionItem, waypoints_to_items
from stealth_onboard.mission.qgc_wpl import HEADER, format_wpl, read_wpl, write_wpl
from tests.mission._mavwp_probe import mavwp_load


@pytest.fixture
def items(scenario, route_km):
    return waypoints_to_items(route_km, scenario.origin, frame="relative",
                              acceptance_radius_m=150.0)


def test_layout(items):
    lines = format_wpl(items).splitlines()
    assert lines[0] == HEADER
    assert len(lines) == len(items) + 1
    for line, it in zip(lines[1:], items, strict=True):
        fields = line.split("\t")
        assert len(fields) == 12
        assert fields[:4] == [str(it.seq), str(int(it.current)), str(it.frame), str(it.command)]
        for f in fields[8:10]:  # lat / lon with at least 7 decimals
            assert len(f.split(".")[1]) >= 7


def test_round_trip_is_exact(tmp_path, items):
    path = write_wpl(tmp_path / "route.waypoints", items)
    assert read_wpl(path) == items


def test_odd_values_round_trip(tmp_path):
    items = (MissionItem(seq=0, command=16, frame=0, lat_deg=-35.1234567, lon_deg=149.7654321,
                         alt_m=584.125, current=True),
             MissionItem(seq=1, command=178, frame=2, param1=1.0, param2=30.5, param3=-1.0,
                         param4=math.nan, autocontinue=False),
             MissionItem(seq=2, command=16, frame=3, param2=1e-05, lat_deg=0.0, lon_deg=-180.0,
                         alt_m=-12.75))
    back = read_wpl(write_wpl(tmp_path / "odd.txt", items))
    assert back[0] == items[0] and back[2] == items[2]
    assert math.isnan(back[1].param4)
    assert back[1] == dataclasses.replace(items[1], param4=back[1].param4)


@pytest.mark.sil  # starts a Python process
def test_pymavlink_loads_our_file_with_the_same_items(tmp_path, items):
    path = write_wpl(tmp_path / "route.waypoints", items)
    count, loaded = mavwp_load(path)
    assert count == len(items)
    for it in items:
        w = loaded[it.seq]
        assert (w["seq"], w["frame"], w["command"], w["current"], w["autocontinue"]) == (
            it.seq, it.frame, it.command, int(it.current), int(it.autocontinue))
        assert (w["param1"], w["param2"], w["param3"], w["param4"]) == pytest.approx(
            (it.param1, it.param2, it.param3, it.param4))
        assert w["x"] == pytest.approx(it.lat_deg, abs=1e-7)
        assert w["y"] == pytest.approx(it.lon_deg, abs=1e-7)
        assert w["z"] == pytest.approx(it.alt_m, abs=1e-6)


@pytest.mark.sil  # starts a Python process
def test_we_read_what_pymavlink_writes(tmp_path, items):
    path = write_wpl(tmp_path / "ours.waypoints", items)
    theirs = tmp_path / "theirs.waypoints"
    mavwp_load(path, save_to=theirs)
    back = read_wpl(theirs)
    assert len(back) == len(items)
    for a, b in zip(back, items, strict=True):
        assert (a.seq, a.frame, a.command, a.current) == (b.seq, b.frame, b.command, b.current)
        assert a.lat_deg == pytest.approx(b.lat_deg, abs=1e-6)  # pymavlink writes 6 decimals


def test_comments_blank_lines_spaces_and_crlf_are_accepted(tmp_path):
    text = ("QGC WPL 110\r\n# a comment\r\n\r\n"
            "0 1 0 16 0 0 0 0 -35.3632621 149.1652374 584 1\r\n"
            "1\t0\t3\t16\t0\t0\t0\t0\t-35.3\t149.2\t100\t1\r\n")
    path = tmp_path / "x.waypoints"
    path.write_bytes(text.encode())
    items = read_wpl(path)
    assert [it.seq for it in items] == [0, 1]
    assert items[1].alt_m == 100.0 and items[1].frame == 3


def test_header_only_is_an_empty_mission(tmp_path):
    path = tmp_path / "empty.waypoints"
    path.write_text("QGC WPL 110\n")
    assert read_wpl(path) == ()


GOOD = "0\t1\t0\t16\t0\t0\t0\t0\t-35.3632621\t149.1652374\t584\t1"


@pytest.mark.parametrize("text, where", [
    ("QGC WPL 100\n" + GOOD, "line 1: header"),
    ("", "line 1: header"),
    ("QGC WPL 110\n" + GOOD + "\n1\t0\t3\t16\t0\t0\t0\t0\t-35.3\t149.2\t100",
     "line 3: expected 12"),
    ("QGC WPL 110\n" + GOOD.replace("-35.3632621", "-95.1"), "line 2: LAT"),
    ("QGC WPL 110\n" + GOOD.replace("149.1652374", "east"), "line 2: LON"),
    ("QGC WPL 110\n" + GOOD.replace("\t584\t", "\tnan\t"), "line 2: ALT"),
    ("QGC WPL 110\n" + GOOD.replace("0\t1\t0\t16", "0\t2\t0\t16"), "line 2: CURRENT_WP"),
    ("QGC WPL 110\n" + GOOD.replace("0\t1\t0\t16", "0\t1\t0\t16.5"), "line 2: COMMAND"),
    ("QGC WPL 110\n" + GOOD.replace("0\t1\t0\t16", "0\t1\tx\t16"), "line 2: COORD_FRAME"),
    ("QGC WPL 110\n" + GOOD.replace("\t0\t0\t0\t0\t", "\t0\tinf\t0\t0\t"), "line 2: PARAM2"),
    ("QGC WPL 110\n" + GOOD[:-1] + "7", "line 2: AUTOCONTINUE"),
    ("QGC WPL 110\n" + GOOD + "\n\n" + GOOD, "line 4: INDEX"),
])
def test_bad_files_name_file_line_and_field(tmp_path, text, where):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(MissionFileError) as err:
        read_wpl(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ")
    assert where in message
    if "line " in where:
        assert err.value.line == int(where.split()[1].rstrip(":"))


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(MissionFileError, match=r"nope\.waypoints"):
        read_wpl(tmp_path / "nope.waypoints")


def test_writer_refuses_misnumbered_items():
    items = (MissionItem(seq=1, command=16, frame=0),)
    with pytest.raises(ValueError, match="seq"):
        format_wpl(items)
