"""stealth_onboard.mission.export: format by extension, scenario defaults, atomic writes."""

import json
import os
import subprocess
import sys

import pytest

import stealth_onboard.mission.files as files
from stealth_onboard.mission import (
    MissionFileError,
    UnknownMissionFormat,
    export_mission,
    mission_format,
    read_plan,
    read_wpl,
)
from stealth_onboard.mission.items import MISSION_TYPE_FENCE
from stealth_onboard.mission.threat_zones import detection_radius_for
from tests.mission._mavwp_probe import mavwp_load


def test_format_by_extension():
    assert mission_format("a/b.plan") == "qgc_plan"
    assert mission_format("b.PLAN") == "qgc_plan"
    assert mission_format("b.waypoints") == "qgc_wpl"
    assert mission_format("b.txt") == "qgc_wpl"
    for bad in ("b.json", "b", "b.plan.bak"):
        with pytest.raises(UnknownMissionFormat, match="unknown mission file extension"):
            mission_format(bad)


def test_unknown_extension_writes_nothing(tmp_path, scenario, route_km):
    with pytest.raises(UnknownMissionFormat) as err:
        export_mission(tmp_path / "route.kml", route_km, scenario)
    assert str(tmp_path / "route.kml") in str(err.value) and ".plan" in str(err.value)
    assert not list(tmp_path.iterdir())


def test_plan_export(tmp_path, scenario, route_km):
    result = export_mission(tmp_path / "route.plan", route_km, scenario,
                            acceptance_radius_m=250.0)
    assert result.format == "qgc_plan" and result.path == tmp_path / "route.plan"
    plan = read_plan(result.path)
    assert plan.upload_items() == result.mission_items
    assert len(result.mission_items) == len(route_km) + 1  # home first
    assert {it.param2 for it in result.mission_items[1:]} == {250.0}
    assert plan.cruise_speed_m_s == pytest.approx(scenario.limits.speed_m_s)
    o = scenario.origin
    assert plan.planned_home_lla == (o.lat_deg, o.lon_deg, o.alt_m)
    # the known threats (T1-T3; T4 is a pop-up), each a circle of its detection range
    known = [t for t in scenario.threats if not t.popup]
    assert plan.fence == result.fence_items and len(plan.fence) == len(known) == 3
    radius_for = detection_radius_for(scenario)
    assert [f.param1 for f in plan.fence] == [radius_for(t) for t in known]
    # no temporary file is left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["route.plan"]


def test_current_threat_picture_can_be_given(tmp_path, scenario, route_km):
    result = export_mission(tmp_path / "route.plan", route_km, scenario,
                            threats=scenario.threats, p_d=0.9)
    assert len(read_plan(result.path).fence) == len(scenario.threats)
    assert result.fence_items[0].param1 == pytest.approx(
        detection_radius_for(scenario, p_d=0.9)(scenario.threats[0]))


@pytest.mark.sil  # starts a Python process
@pytest.mark.parametrize("name", ["route.waypoints", "route.txt"])
def test_wpl_export_loads_in_pymavlink(tmp_path, scenario, route_km, name):
    result = export_mission(tmp_path / name, route_km, scenario, frame="relative")
    assert result.format == "qgc_wpl" and result.fence_path is None
    assert read_wpl(result.path) == result.mission_items
    count, loaded = mavwp_load(result.path)
    assert count == len(result.mission_items)
    for it in result.mission_items:
        w = loaded[it.seq]
        assert (w["frame"], w["command"]) == (it.frame, it.command)
        assert (w["x"], w["y"]) == pytest.approx((it.lat_deg, it.lon_deg), abs=1e-7)
        assert w["z"] == pytest.approx(it.alt_m, abs=1e-6)
    assert result.mission_items[0].frame == 0 and result.mission_items[1].frame == 3


@pytest.mark.sil  # starts a Python process
def test_wpl_fence_file_loads_in_pymavlink_fence_loader(tmp_path, scenario, route_km):
    result = export_mission(tmp_path / "route.waypoints", route_km, scenario,
                            fence_path=tmp_path / "threats.waypoints")
    assert result.fence_path == tmp_path / "threats.waypoints"
    fence = read_wpl(result.fence_path, mission_type=MISSION_TYPE_FENCE)
    assert fence == result.fence_items
    # MAVProxy's `fence load` uses this loader; it needs MAVLink 2, which pymavlink takes from
    # the environment at import: run it in its own process.
    code = ("import os, sys, json; os.environ['MAVLINK20'] = '1'; from pymavlink import mavwp; "
            "f = mavwp.MissionItemProtocol_Fence(); f.load(sys.argv[1]); "
            "print(json.dumps([[f.item(i).command, f.item(i).param1, f.item(i).x, f.item(i).y,"
            " f.item(i).mission_type] for i in range(f.count())]))")
    out = subprocess.run([sys.executable, "-c", code, str(result.fence_path)],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    loaded = json.loads(out)
    assert len(loaded) == len(fence)
    for (cmd, radius, lat, lon, mtype), f in zip(loaded, fence, strict=True):
        assert (cmd, mtype) == (f.command, MISSION_TYPE_FENCE)
        assert radius == pytest.approx(f.param1)
        assert (lat, lon) == pytest.approx((f.lat_deg, f.lon_deg), abs=1e-7)


def test_fence_path_only_with_wpl(tmp_path, scenario, route_km):
    with pytest.raises(ValueError, match="fence_path"):
        export_mission(tmp_path / "route.plan", route_km, scenario,
                       fence_path=tmp_path / "f.waypoints")


def test_without_a_scenario(tmp_path, scenario, route_km):
    result = export_mission(tmp_path / "r.plan", route_km, origin=scenario.origin,
                            threats=scenario.threats[:2], radius_m_for=lambda t: 5000.0,
                            cruise_speed_m_s=40.0)
    plan = read_plan(result.path)
    assert [f.param1 for f in plan.fence] == [5000.0, 5000.0]
    assert plan.cruise_speed_m_s == 40.0
    with pytest.raises(ValueError, match="radius_m_for"):
        export_mission(tmp_path / "s.plan", route_km, origin=scenario.origin,
                       threats=scenario.threats)
    with pytest.raises(ValueError, match="origin"):
        export_mission(tmp_path / "t.plan", route_km)


def test_a_failed_write_leaves_the_old_file(tmp_path, scenario, route_km, monkeypatch):
    path = tmp_path / "route.plan"
    path.write_text("old content\n")
    os.chmod(path, 0o640)

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="No space"):
        export_mission(path, route_km, scenario)
    assert path.read_text() == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["route.plan"]
    monkeypatch.undo()
    export_mission(path, route_km, scenario)
    assert read_plan(path).mission
    assert os.stat(path).st_mode & 0o777 == 0o640  # the replaced file's mode is kept


def test_a_bad_route_leaves_the_old_file(tmp_path, scenario):
    path = tmp_path / "route.waypoints"
    path.write_text("QGC WPL 110\n")
    with pytest.raises(ValueError, match="shape"):
        export_mission(path, [[1.0, 2.0]], scenario)
    assert path.read_text() == "QGC WPL 110\n"


def test_reading_back_a_corrupt_export_names_the_file(tmp_path):
    path = tmp_path / "route.plan"
    path.write_text('{"fileType": "Plan", "version": 1}')
    with pytest.raises(MissionFileError, match=r"route\.plan: mission: expected a value"):
        read_plan(path)
