"""SimAutopilot without sockets: driven message by message with a manual clock."""

from __future__ import annotations

import math

import pytest

from sim.autopilot import (
    ARDUPILOT_MODES,
    SimAutopilot,
    px4_custom_mode,
    straight_mission,
    waypoint_items,
)
from sim.clock import ManualClock
from sim.guidance import Mode
from stealth_onboard.link.messages import (
    Attitude,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MavAutopilot,
    MavCmd,
    MavResult,
    MissionCurrent,
    MissionItemReached,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)
from stealth_onboard.scenario import load_scenario
from tests.sim._sim_helpers import ROUTE_KM, SIM_SCENARIO

PEER = dict(src_system=255, src_component=190, target_system=1, target_component=1)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SIM_SCENARIO)


def make(scenario, flavour="ardupilot"):
    clock = ManualClock()
    return SimAutopilot(scenario, flavour=flavour, clock=clock, record=True), clock


def run(ap, clock, seconds, dt=0.5, until=None):
    """The messages of ``seconds`` of sim time in steps of ``dt``; stops early once
    ``until()`` holds (a flight's end: the rest would be loitering, at the cost of flying)."""
    out = []
    for _ in range(int(seconds / dt)):
        clock.advance(dt)
        out += [m for _, m in ap.advance_to(clock.now())]
        if until is not None and until():
            break
    return out


def flown(ap):
    return ap.guidance.complete


def of(out, cls):
    return [m for m in out if isinstance(m, cls)]


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_straight_mission_flown_item_by_item(scenario, flavour):
    ap, clock = make(scenario, flavour)
    items = straight_mission(scenario, flavour, 4)
    assert len(items) == (5 if flavour == "ardupilot" else 4)
    ap.preload(items)
    out = run(ap, clock, 260, until=lambda: flown(ap))
    first = 1 if flavour == "ardupilot" else 0
    assert [m.seq for m in of(out, MissionItemReached)] == list(range(first, first + 4))
    assert ap.guidance.complete
    # telemetry rates in sim time: 10 Hz position, 1 Hz heartbeat
    t = clock.now()
    assert t > 150.0  # the 28 km to the goal, flown at 139 m/s
    assert len(of(out, GlobalPositionInt)) == pytest.approx(10 * t, abs=3)
    assert len(of(out, Heartbeat)) == pytest.approx(t, abs=2)
    hb = of(out, Heartbeat)[-1]
    assert hb.autopilot == (MavAutopilot.ARDUPILOTMEGA if flavour == "ardupilot"
                            else MavAutopilot.PX4)
    assert max(abs(r) for r in ap.record.roll_rad) <= math.radians(45.0) + 1e-12


def test_mode_changes_and_heartbeat(scenario):
    ap, clock = make(scenario)
    ap.preload(straight_mission(scenario, "ardupilot"))
    run(ap, clock, 5)
    reply = [m for _, m in ap.handle(CommandLong(command=MavCmd.DO_SET_MODE, param1=1,
                                                 param2=ARDUPILOT_MODES[Mode.LOITER], **PEER))]
    assert of(reply, CommandAck)[0].result == MavResult.ACCEPTED
    assert ap.mode is Mode.LOITER
    assert of(reply, Heartbeat)[0].custom_mode == 12
    bad = [m for _, m in ap.handle(CommandLong(command=MavCmd.DO_SET_MODE, param1=1, param2=0,
                                               **PEER))]
    assert of(bad, CommandAck)[0].result == MavResult.DENIED
    out = run(ap, clock, 60)
    assert not of(out, MissionItemReached)  # loitering, not flying the mission
    reply = [m for _, m in ap.handle(CommandLong(command=MavCmd.MISSION_START, **PEER))]
    assert of(reply, CommandAck)[0].result == MavResult.ACCEPTED
    assert ap.mode is Mode.AUTO


def test_px4_modes(scenario):
    ap, _ = make(scenario, "px4")
    reply = [m for _, m in ap.handle(CommandLong(command=MavCmd.DO_SET_MODE, param1=1,
                                                 param2=4, param3=5, **PEER))]
    assert of(reply, CommandAck)[0].result == MavResult.ACCEPTED
    assert ap.mode is Mode.RTL
    assert of(reply, Heartbeat)[0].custom_mode == px4_custom_mode(4, 5)


@pytest.mark.parametrize("legacy", [False, True])
def test_set_current_in_flight(scenario, legacy):
    ap, clock = make(scenario)
    ap.preload(waypoint_items(scenario, ROUTE_KM, "ardupilot"))
    run(ap, clock, 5)
    if legacy:
        reply = [m for _, m in ap.handle(MissionSetCurrent(seq=3, **PEER))]
    else:
        reply = [m for _, m in ap.handle(CommandLong(
            command=MavCmd.DO_SET_MISSION_CURRENT, param1=3, **PEER))]
        assert of(reply, CommandAck)[0].result == MavResult.ACCEPTED
    assert of(reply, MissionCurrent)[-1].seq == 3
    out = run(ap, clock, 200, until=lambda: flown(ap))
    assert [m.seq for m in of(out, MissionItemReached)] == [3, 4]


def test_new_mission_in_flight_keeps_the_leg_until_set_current(scenario):
    """ArduPilot flavour: an upload does not change the target being flown."""
    ap, clock = make(scenario)
    ap.preload(waypoint_items(scenario, ROUTE_KM, "ardupilot"))
    run(ap, clock, 5)
    target = ap.guidance.items[ap.guidance.index]
    ap.preload(waypoint_items(scenario, [(6.0, 20.0, 2.0), (10.0, 20.0, 2.0)], "ardupilot"))
    assert ap.guidance.items[ap.guidance.index] == target


#: Each flavour's parameter names: roll limit, pitch up and down limits, cruise speed.
PARAM_NAMES = {"ardupilot": ["ROLL_LIMIT_DEG", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG",
                             "AIRSPEED_CRUISE"],
               "px4": ["FW_R_LIM", "FW_P_LIM_MAX", "FW_P_LIM_MIN", "FW_AIRSPD_TRIM"]}


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_parameters(scenario, flavour):
    """Each flavour lists, reads (by name and by index) and sets its own parameter names, which
    are the limits it flies by; a value out of range or an unknown name changes nothing."""
    roll, pitch_max, pitch_min, cruise = PARAM_NAMES[flavour]
    other = PARAM_NAMES["px4" if flavour == "ardupilot" else "ardupilot"][0]
    ap, clock = make(scenario, flavour)
    listed = of([m for _, m in ap.handle(ParamRequestList(**PEER))], ParamValue)
    assert [m.param_id for m in listed] == PARAM_NAMES[flavour]
    assert [m.param_index for m in listed] == [0, 1, 2, 3]
    assert all(m.param_count == 4 for m in listed)
    lim = scenario.limits
    assert [m.param_value for m in listed] == pytest.approx(
        [lim.max_roll_deg, lim.max_pitch_deg, -lim.max_pitch_deg, lim.speed_m_s])

    def read(**by):
        return of([m for _, m in ap.handle(ParamRequestRead(**by, **PEER))], ParamValue)

    assert read(param_id=roll)[0].param_value == pytest.approx(45.0)
    by_index = read(param_id="", param_index=2)[0]
    assert by_index.param_id == pitch_min and by_index.param_value == pytest.approx(-60.0)
    assert read(param_id=other) == [] and read(param_id="", param_index=4) == []

    def set_(name, value):
        return of([m for _, m in ap.handle(ParamSet(param_id=name, param_value=value,
                                                    **PEER))], ParamValue)

    assert set_(roll, 25.0)[0].param_value == pytest.approx(25.0)
    assert set_(roll, 120.0)[0].param_value == pytest.approx(25.0)  # refused, unchanged
    assert set_(other, 10.0) == []  # the other flavour's name: not answered
    # the minimum pitch is the negative of the one pitch limit both share
    assert set_(pitch_min, -30.0)[0].param_value == pytest.approx(-30.0)
    assert read(param_id=pitch_max)[0].param_value == pytest.approx(30.0)
    assert ap.limits.max_roll_deg == pytest.approx(25.0)
    assert ap.limits.max_pitch_deg == pytest.approx(30.0)
    assert read(param_id=cruise)[0].param_value == pytest.approx(lim.speed_m_s)
    # and it flies by them: the route's first turn (56 deg, 40 s in) at the new roll limit
    ap.preload(waypoint_items(scenario, ROUTE_KM, flavour))
    out = run(ap, clock, 60)
    rolls = [abs(m.roll_rad) for m in of(out, Attitude)]
    assert max(rolls) == pytest.approx(math.radians(25.0), abs=1e-6)


@pytest.mark.parametrize(("flavour", "old_plane", "name", "per_m_s"), [
    ("ardupilot", False, "AIRSPEED_CRUISE", 1.0), ("px4", False, "FW_AIRSPD_TRIM", 1.0),
    ("ardupilot", True, "TRIM_ARSPD_CM", 100.0)])
def test_cruise_speed_read_is_the_scenario_speed(scenario, flavour, old_plane, name, per_m_s):
    """What the daemon reads at start (its planning speed): the speed the sim flies."""
    from sim.autopilot import PARAMS_PLANE_4_4

    ap = SimAutopilot(scenario, flavour=flavour, clock=ManualClock(),
                      params=PARAMS_PLANE_4_4 if old_plane else None)
    got = of([m for _, m in ap.handle(ParamRequestRead(param_id=name, **PEER))], ParamValue)
    assert got and got[0].param_value == pytest.approx(scenario.limits.speed_m_s * per_m_s)
    assert ap.model.state.speed_m_s == pytest.approx(scenario.limits.speed_m_s)
    if old_plane:  # the 4.5 name is not answered by an older Plane
        assert not ap.handle(ParamRequestRead(param_id="AIRSPEED_CRUISE", **PEER))


def test_home_position_on_request(scenario):
    ap, _ = make(scenario)
    out = [m for _, m in ap.handle(CommandLong(command=MavCmd.REQUEST_MESSAGE, param1=242,
                                               **PEER))]
    home = of(out, HomePosition)[0]
    assert (home.lat_deg, home.lon_deg, home.alt_m) == (
        scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    assert of(out, CommandAck)[0].result == MavResult.ACCEPTED


def test_unknown_command_unsupported(scenario):
    ap, _ = make(scenario)
    out = [m for _, m in ap.handle(CommandLong(command=12345, **PEER))]
    assert of(out, CommandAck)[0].result == MavResult.UNSUPPORTED


def test_no_mission_loiters_in_auto(scenario):
    ap, clock = make(scenario)
    run(ap, clock, 120)
    x, y, _ = ap.state.xyz_km
    assert math.dist((x, y), scenario.start_km[:2]) < 2 * ap.guidance.loiter_radius_km + 0.1


def test_cli_bad_scenario_exit_code(tmp_path, capsys):
    from sim.__main__ import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    assert main(["vehicle", "--scenario", str(bad), "--connect", "udpout:127.0.0.1:9"]) == 2
    assert "error" in capsys.readouterr().err
