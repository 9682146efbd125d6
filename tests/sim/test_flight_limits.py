"""The flown track (ATTITUDE from the vehicle process) never exceeds the roll and pitch
limits, at speed-ups 1, 10 and 50; and the bank-limit parameter changes the roll flown."""

from __future__ import annotations

import contextlib
import itertools
import time

import pytest

from sim.autopilot import waypoint_items
from stealth_onboard.link.messages import (
    Attitude,
    Heartbeat,
    MavParamType,
    MissionCurrent,
    MissionItemReached,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)
from stealth_onboard.link.mission_client import MissionClient, MissionTimeouts
from stealth_onboard.scenario import load_scenario
from tests.sim._sim_helpers import (
    SIM_SCENARIO,
    max_abs_deg,
    quiet_streams,
    sim_process,
    watcher,
    write_scenario,
)

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

#: From scenario 1's start (5, 5, 2) km heading north-east: an immediate 90 deg right turn with
#: a climb, then a 67 deg left turn with a descent, then a right turn.
LIMIT_ROUTE_KM = [(8.0, 2.0, 2.3), (13.0, 4.0, 2.0), (15.0, 9.0, 2.4)]
PITCH_LIMIT_DEG = 3.0  # low, so that the route's climbs saturate it
ENC_TOL_DEG = 1e-4  # ATTITUDE carries float32 radians


def write_wpl(path, items):
    lines = ["QGC WPL 110"] + ["\t".join(str(v) for v in (
        it.seq, 0, int(it.frame), int(it.command), 0, 0, 0, 0, f"{it.lat_deg:.8f}",
        f"{it.lon_deg:.8f}", f"{it.alt_m:.3f}", 1)) for it in items]
    path.write_text("\n".join(lines) + "\n")


def request_until(w, send, done, what, attempts=5, each_s=2.0):
    for _ in range(attempts):
        send()
        with contextlib.suppress(AssertionError):
            w.wait_for(done, each_s, what)
            return
    raise AssertionError(f"no answer: {what}")


def _sim_span_s(w) -> float:
    """Sim seconds between the first and the last ATTITUDE received (0 before two)."""
    att = w.of(Attitude)
    return (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000 if att else 0.0


def test_roll_and_pitch_limits_at_speedups_1_10_50(free_udp_port, tmp_path):
    scen_path = write_scenario(tmp_path / "scenario_lowpitch.yaml",
                               max_pitch_deg=PITCH_LIMIT_DEG)
    scenario = load_scenario(scen_path)
    mission = tmp_path / "route.txt"
    write_wpl(mission, waypoint_items(scenario, LIMIT_ROUTE_KM, "ardupilot"))
    sim_s = {1: 8.0, 10: 80.0, 50: 300.0}  # flown: the first turn, 80 s, the whole route
    with contextlib.ExitStack() as stack:
        watchers = {}
        for speedup in sim_s:
            port = free_udp_port()
            watchers[speedup] = stack.enter_context(watcher(f"udpin:127.0.0.1:{port}"))
            stack.enter_context(sim_process(
                ["vehicle", "--scenario", str(scen_path), "--connect", f"udpout:127.0.0.1:{port}",
                 "--speedup", str(speedup), "--mission-file", str(mission)],
                tmp_path / f"vehicle_x{speedup}.log"))
        for w in watchers.values():
            w.wait_for(lambda w: w.of(Attitude), 30, "first ATTITUDE")
        # each run is watched for as long as its sim time needs, however slowly a loaded
        # machine runs it; the timeouts are generous and mean "did not hang" (x50's 300 s in
        # under 120 s also shows --speedup in effect; the pace itself is tested exactly on a
        # stepped wall clock in tests/sim/test_clock.py)
        for speedup, w in watchers.items():
            w.wait_for(lambda w, need=sim_s[speedup]: _sim_span_s(w) >= need, 120,
                       f"x{speedup}: {sim_s[speedup]} s of sim time")
        # the whole route flown at x50: MISSION_CURRENT (streamed at 1 Hz of sim time, so
        # one lost copy does not matter, unlike the one MISSION_ITEM_REACHED per waypoint)
        # says the mission is complete (mission_state 5)
        watchers[50].wait_for(lambda w: any(m.mission_state == 5 for m in w.of(MissionCurrent)),
                              120, "x50: the mission complete")
        for speedup, w in watchers.items():
            att = w.of(Attitude)
            sim_span = (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000
            roll = max_abs_deg(a.roll_rad for a in att)
            pitch = max_abs_deg(a.pitch_rad for a in att)
            assert roll <= 45.0 + ENC_TOL_DEG, f"x{speedup}: roll {roll:.4f} deg"
            assert pitch <= PITCH_LIMIT_DEG + ENC_TOL_DEG, f"x{speedup}: pitch {pitch:.4f} deg"
            # the limits were reached (the checks above are not vacuous)
            assert roll >= 44.9, f"x{speedup}: the route never banked to the limit ({roll})"
            assert pitch >= PITCH_LIMIT_DEG - 0.1, f"x{speedup}: pitch never saturated"
            # telemetry at 10 Hz of sim time, whatever the speed-up (the median spacing of the
            # time stamps: the receiving test process may drop some packets at x50)
            spacing_ms = sorted(b.time_boot_ms - a.time_boot_ms for a, b in
                                itertools.pairwise(att))
            assert spacing_ms[len(spacing_ms) // 2] == 100, f"x{speedup}"
            if speedup <= 10:  # at x50 (500 a wall second) how many arrive is the load's luck
                assert len(att) >= 0.7 * sim_span * 10, f"x{speedup}: {len(att)} in {sim_span} s"
        reached = {m.seq for m in watchers[50].of(MissionItemReached)}
        assert reached and reached <= {1, 2, 3}, reached  # those heard are the route's


@pytest.mark.parametrize(("flavour", "name"), [("ardupilot", "ROLL_LIMIT_DEG"),
                                               ("px4", "FW_R_LIM")])
def test_bank_limit_parameter_changes_the_roll_flown(free_udp_port, tmp_path, flavour, name):
    scenario = load_scenario(SIM_SCENARIO)
    port = free_udp_port()
    with watcher(f"udpin:127.0.0.1:{port}") as w, sim_process(
            ["vehicle", "--scenario", str(SIM_SCENARIO), "--flavour", flavour,
             "--connect", f"udpout:127.0.0.1:{port}", "--speedup", "40"],
            tmp_path / "vehicle.log"):
        w.wait_for(lambda w: w.of(Heartbeat), 30, "a heartbeat")
        hb = w.of(Heartbeat)[-1]
        tgt = dict(target_system=hb.src_system, target_component=hb.src_component)
        quiet_streams(w, hb.src_system, ("GLOBAL_POSITION_INT", "VFR_HUD", "SYS_STATUS"))

        def values(w):
            return [p for p in w.of(ParamValue) if p.param_id == name]

        # as a GCS does: ask again until answered (UDP; a busy machine may drop a datagram)
        request_until(w, lambda: w.conn.send(ParamRequestList(**tgt)), lambda w: values(w),
                      f"{name} in the list")
        n = len(values(w))
        request_until(w, lambda: w.conn.send(ParamRequestRead(param_id=name, **tgt)),
                      lambda w: len(values(w)) > n, f"{name} read")
        assert values(w)[-1].param_value == pytest.approx(45.0)
        request_until(w, lambda: w.conn.send(ParamSet(param_id=name, param_value=25.0,
                                                      param_type=MavParamType.REAL32, **tgt)),
                      lambda w: values(w)[-1].param_value == pytest.approx(25.0),
                      f"{name} = 25")
        # a mission with sharp turns, flown after the change
        client = MissionClient(w.conn, **tgt, timeouts=MissionTimeouts(response_s=1.0,
                                                                         item_s=1.0))
        w.stop()  # from here on this test reads the link itself
        client.upload(waypoint_items(scenario, LIMIT_ROUTE_KM, flavour))
        att = []
        give_up = time.monotonic() + 120.0  # generous: "did not hang", however loaded
        # 200 s of sim time (the turns), however long the machine takes to fly them
        while not att or att[-1].time_boot_ms - att[0].time_boot_ms < 200_000:
            assert time.monotonic() < give_up, f"{len(att)} ATTITUDE, not 200 s of sim time"
            att += [m for m in w.conn.poll() if isinstance(m, Attitude)]
            time.sleep(0.01)
        # every sample here was received after the change was confirmed; roll is rate limited
        # (90 deg/s: 45 -> 25 deg in 0.22 s of sim time), so skip the first sim second
        att = [a for a in att if a.time_boot_ms >= att[0].time_boot_ms + 1000]
        roll = max_abs_deg(a.roll_rad for a in att)
        assert roll <= 25.0 + ENC_TOL_DEG, roll
        assert roll >= 24.9, roll  # and the turns are flown at the new limit
