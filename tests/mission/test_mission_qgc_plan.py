"""stealth_onboard.mission.qgc_plan: QGroundControl .plan files, checked against MAVSDK's import.

MAVSDK 4.1.0 (the native ctypes binding) imports a plan through the MissionRaw plugin of a
System. The System here is discovered on a ``raw://`` connection fed one HEARTBEAT built with
pymavlink: no socket is opened. MAVSDK puts ``plannedHomePosition`` in as item 0 when the
System's autopilot is ArduPilot, and not for PX4, so both are checked.
"""

import json
import math
import time

import pytest

from stealth_onboard.mission.files import MissionFileError
from stealth_onboard.mission.items import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MISSION_TYPE_FENCE,
    MissionItem,
    non_int_frame,
    threat_fence_items,
    waypoints_to_items,
)
from stealth_onboard.mission.qgc_plan import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    QgcPlan,
    format_plan,
    read_plan,
    write_plan,
)
from stealth_onboard.mission.threat_zones import detection_radius_for
from tests._peers import module


@pytest.fixture
def fence(scenario):
    return threat_fence_items(scenario.threats, scenario.origin, detection_radius_for(scenario))


@pytest.fixture
def ardupilot_plan(scenario, route_km, fence):
    items = waypoints_to_items(route_km, scenario.origin, acceptance_radius_m=200.0)
    return QgcPlan.from_items(items, fence=fence, cruise_speed_m_s=scenario.limits.speed_m_s)


@pytest.fixture
def px4_plan(scenario, route_km, fence):
    items = waypoints_to_items(route_km, scenario.origin, frame="relative")
    return QgcPlan.from_items(items, fence=fence, firmware_type=MAV_AUTOPILOT_PX4,
                              home_first=True)


def test_layout(ardupilot_plan, scenario):
    doc = json.loads(format_plan(ardupilot_plan))
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1,
                                                                       "stealth-onboard")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 3, 1)
    assert m["globalPlanAltitudeMode"] == 2  # QGC AltitudeModeAbsolute
    assert m["cruiseSpeed"] == pytest.approx(scenario.limits.speed_m_s)
    assert "hoverSpeed" in m
    o = scenario.origin
    assert m["plannedHomePosition"] == [o.lat_deg, o.lon_deg, o.alt_m]
    assert len(m["items"]) == len(ardupilot_plan.mission)  # home is not an item
    for i, (j, it) in enumerate(zip(m["items"], ardupilot_plan.mission, strict=True)):
        assert j["type"] == "SimpleItem" and j["doJumpId"] == i + 1
        assert (j["command"], j["frame"], j["autoContinue"]) == (16, 0, True)
        assert j["params"] == list(it.params)
        assert (j["Altitude"], j["AltitudeMode"], j["AMSLAltAboveTerrain"]) == (
            it.alt_m, 2, None)
    g = doc["geoFence"]
    assert g["version"] == 2 and g["polygons"] == []
    assert len(g["circles"]) == len(ardupilot_plan.fence)
    for c, f in zip(g["circles"], ardupilot_plan.fence, strict=True):
        assert c == {"version": 1, "inclusion": False,
                     "circle": {"center": [f.lat_deg, f.lon_deg], "radius": f.param1}}
    assert doc["rallyPoints"] == {"version": 2, "points": []}


def test_relative_plan_uses_qgc_relative_mode(px4_plan):
    m = json.loads(format_plan(px4_plan))["mission"]
    assert m["globalPlanAltitudeMode"] == 1 and m["firmwareType"] == 12
    assert {j["frame"] for j in m["items"]} == {3}
    assert {j["AltitudeMode"] for j in m["items"]} == {1}


@pytest.mark.parametrize("which", ["ardupilot_plan", "px4_plan"])
def test_round_trip(tmp_path, request, which):
    plan = request.getfixturevalue(which)
    assert read_plan(write_plan(tmp_path / "route.plan", plan)) == plan


def test_upload_items_give_back_the_items(scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin)
    assert QgcPlan.from_items(items).upload_items() == items
    px4 = QgcPlan.from_items(items, firmware_type=MAV_AUTOPILOT_PX4, home_first=True)
    assert px4.upload_items()[0].seq == 0 and px4.upload_items()[0].current
    assert [it.lat_deg for it in px4.upload_items()] == [it.lat_deg for it in items[1:]]


def test_int_frames_and_nan_params(tmp_path, scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin, frame="relative", int_frames=True)
    items = (items[0], MissionItem(**{**_fields(items[1]), "param4": math.nan}), *items[2:])
    plan = QgcPlan.from_items(items)
    doc = json.loads(format_plan(plan))
    assert doc["mission"]["items"][0]["params"][3] is None
    back = read_plan(write_plan(tmp_path / "x.plan", plan))
    assert math.isnan(back.mission[0].param4)
    assert {it.frame for it in back.mission} == {3}  # written in their MISSION_ITEM form
    assert {it.frame for it in plan.mission} == {MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def _fields(it):
    return {k: getattr(it, k) for k in it.__dataclass_fields__}


def test_from_items_checks_home(scenario, route_km):
    items = waypoints_to_items(route_km, scenario.origin, frame="relative", home=False)
    with pytest.raises(ValueError, match="home"):
        QgcPlan.from_items(items)
    with pytest.raises(ValueError, match="planned_home_lla"):
        QgcPlan.from_items(items, firmware_type=MAV_AUTOPILOT_PX4)


def test_only_circles_go_in_the_fence(scenario, route_km, tmp_path):
    """A circle goes in the geofence; a polygon vertex is refused, naming the item, and the
    plan already in the file is left as it was (no partial or temporary file either)."""
    items = waypoints_to_items(route_km, scenario.origin)
    lat, lon = scenario.origin.lat_deg, scenario.origin.lon_deg
    circle = MissionItem(seq=0, command=MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                         frame=MAV_FRAME_GLOBAL_INT, param1=1500.0, lat_deg=lat, lon_deg=lon,
                         mission_type=MISSION_TYPE_FENCE)
    path = tmp_path / "route.plan"
    write_plan(path, QgcPlan.from_items(items, fence=(circle,)))
    before = path.read_bytes()
    (written,) = json.loads(before)["geoFence"]["circles"]
    assert written == {"version": 1, "inclusion": False,
                       "circle": {"center": [lat, lon], "radius": 1500.0}}
    polygon_vertex = MissionItem(seq=1, command=5001, frame=MAV_FRAME_GLOBAL_INT, param1=3.0,
                                 lat_deg=lat, lon_deg=lon, mission_type=MISSION_TYPE_FENCE)
    with pytest.raises(ValueError, match=r"fence item 1: only circle"):
        write_plan(path, QgcPlan.from_items(items, fence=(circle, polygon_vertex)))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["route.plan"]


# --------------------------------------------------------------------------------------------
# MAVSDK's import
# --------------------------------------------------------------------------------------------


def _mavsdk_system(autopilot: int):
    """A MAVSDK ground station and the System of a fixed wing with ``autopilot``."""
    mavsdk = module("mavsdk")
    from pymavlink.dialects.v20 import common as mavlink2

    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    assert sdk.add_any_connection("raw://") == mavsdk.ConnectionResult.SUCCESS
    sdk.subscribe_raw_bytes_to_be_sent(lambda data: None)  # nothing listens; drop what it sends

    class _Sink:
        def write(self, data):
            pass

    encoder = mavlink2.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    heartbeat = encoder.heartbeat_encode(mavlink2.MAV_TYPE_FIXED_WING, autopilot, 0, 0,
                                         mavlink2.MAV_STATE_STANDBY).pack(encoder)
    want = (mavsdk.Autopilot.ARDUPILOT if autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
            else mavsdk.Autopilot.PX4)
    deadline = time.monotonic() + 30.0  # generous: "did not hang", however loaded
    while time.monotonic() < deadline:
        sdk.pass_received_raw_bytes(heartbeat)
        # discovered *and* its autopilot type taken in: MAVSDK's import adds ArduPilot's home
        # item only once it knows, and on a loaded machine has_autopilot() came first
        systems = [s for s in sdk.get_systems()
                   if s.has_autopilot() and s.autopilot_type() == want]
        if systems:
            return sdk, systems[0]
        time.sleep(0.02)
    sdk.destroy()
    pytest.fail("MAVSDK did not discover the system and its autopilot from its HEARTBEAT")


def _import_with_mavsdk(path, autopilot):
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    sdk, system = _mavsdk_system(autopilot)
    try:
        return MissionRaw(system).import_qgroundcontrol_mission(str(path))
    finally:
        sdk.destroy()


def _assert_same(theirs, ours):
    """MAVSDK's MISSION_ITEM_INT-like items against ours. ``current`` is not compared: MAVSDK
    sets it on the first item it read from the file (after home), we on the first uploaded."""
    assert len(theirs) == len(ours)
    for t, o in zip(theirs, ours, strict=True):
        assert (t.seq, t.command, t.autocontinue, t.mission_type) == (
            o.seq, o.command, int(o.autocontinue), o.mission_type)
        assert non_int_frame(t.frame) == non_int_frame(o.frame)
        assert (t.param1, t.param2, t.param3, t.param4) == pytest.approx(
            (o.param1, o.param2, o.param3, o.param4), rel=1e-6)  # float32
        assert t.x / 1e7 == pytest.approx(o.lat_deg, abs=1e-7)
        assert t.y / 1e7 == pytest.approx(o.lon_deg, abs=1e-7)
        assert t.z == pytest.approx(o.alt_m, abs=1e-3)  # float32 metres


def test_mavsdk_imports_the_ardupilot_plan_with_home_first(tmp_path, ardupilot_plan):
    path = write_plan(tmp_path / "route.plan", ardupilot_plan)
    data = _import_with_mavsdk(path, MAV_AUTOPILOT_ARDUPILOTMEGA)
    _assert_same(data.mission_items, ardupilot_plan.upload_items())
    assert data.mission_items[0].frame == MAV_FRAME_GLOBAL_INT  # MAVSDK's home item
    _assert_same(data.geofence_items, ardupilot_plan.fence)
    assert all(g.command == MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION for g in data.geofence_items)
    assert data.rally_items == []


def test_mavsdk_imports_the_px4_plan_without_home(tmp_path, px4_plan):
    path = write_plan(tmp_path / "route.plan", px4_plan)
    data = _import_with_mavsdk(path, MAV_AUTOPILOT_PX4)
    _assert_same(data.mission_items, px4_plan.upload_items())
    _assert_same(data.geofence_items, px4_plan.fence)


# --------------------------------------------------------------------------------------------
# Bad files
# --------------------------------------------------------------------------------------------


def _doc(plan):
    return json.loads(format_plan(plan))


@pytest.mark.parametrize("edit, where", [
    (lambda d: d.update(fileType="Mission"), ": fileType: expected 'Plan'"),
    (lambda d: d.update(version=2), ": version: expected 1"),
    (lambda d: d["mission"].pop("firmwareType"), ": mission.firmwareType: expected a value"),
    (lambda d: d["mission"].update(version="2"), ": mission.version: expected 2"),
    (lambda d: d["mission"]["items"][1]["params"].__setitem__(4, "north"),
     ": mission.items[1].params[4]: expected a number in [-90, 90]"),
    (lambda d: d["mission"]["items"][0]["params"].pop(),
     ": mission.items[0].params: expected a list of 7 values"),
    (lambda d: d["mission"]["items"][2].update(type="ComplexItem"),
     ": mission.items[2].type: expected \"SimpleItem\""),
    (lambda d: d["mission"]["items"][0].update(autoContinue=1),
     ": mission.items[0].autoContinue: expected true or false"),
    (lambda d: d["mission"]["plannedHomePosition"].pop(),
     ": mission.plannedHomePosition: expected a list of 3 values"),
    (lambda d: d["geoFence"]["circles"][1]["circle"].update(radius=-5),
     ": geoFence.circles[1].circle.radius: expected a positive radius in metres, got -5"),
    (lambda d: d["mission"].update(cruiseSpeed=-1),
     ": mission.cruiseSpeed: expected a number >= 0, got -1"),
    (lambda d: d["geoFence"]["circles"][0]["circle"]["center"].__setitem__(1, 200.0),
     ": geoFence.circles[0].circle.center[1]: expected a number in [-180, 180]"),
    (lambda d: d["geoFence"]["polygons"].append({"polygon": [[0, 0]]}),
     ": geoFence.polygons: expected no polygons"),
])
def test_bad_plans_name_file_and_field(tmp_path, ardupilot_plan, edit, where):
    doc = _doc(ardupilot_plan)
    edit(doc)
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        read_plan(path)
    assert str(err.value).startswith(f"{path}{where}")


def test_json_syntax_error_names_the_line(tmp_path, ardupilot_plan):
    lines = format_plan(ardupilot_plan).splitlines()
    lines[6] = lines[6].rstrip(",")  # drop a comma
    path = tmp_path / "broken.plan"
    path.write_text("\n".join(lines))
    with pytest.raises(MissionFileError) as err:
        read_plan(path)
    assert err.value.line == 8
    assert str(err.value).startswith(f"{path}: line 8: column ")


def test_missing_plan_names_the_file(tmp_path):
    with pytest.raises(MissionFileError, match=r"none\.plan"):
        read_plan(tmp_path / "none.plan")
