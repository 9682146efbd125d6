"""The lossy relay's choices are seeded per datagram (sim/relay.py): a copy of a message gets
the same draws whatever its MAVLink sequence number or when it was sent, the next copy
other ones, and lock-step and heartbeat messages are never held back. Real frames from the
project's link on 127.0.0.1."""

from __future__ import annotations

import socket

import pytest

from sim.relay import (
    CONTROL_IDS,
    LOCKSTEP_STEP_ID,
    LossyRelay,
    frame_content,
    lockstep_step,
)
from stealth_onboard.link.connection import Connection
from stealth_onboard.link.messages import Heartbeat, LockstepStep, MissionRequest


@pytest.fixture
def frames():
    """send(msg) -> the raw datagram a Connection puts on the wire."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    conn = Connection(f"udpout:127.0.0.1:{sink.getsockname()[1]}", source_system=1,
                      source_component=1)

    def send(msg) -> bytes:
        conn.send(msg)
        return sink.recvfrom(65535)[0]

    yield send
    conn.close()
    sink.close()


def _relay(seed: int = 3, loss: float = 0.2) -> LossyRelay:
    return LossyRelay(0, 9, loss, seed)  # port 0: any free one


def test_a_copy_has_its_own_draws_whatever_its_sequence_number(frames):
    req = MissionRequest(target_system=1, target_component=195, seq=4)
    a, b = frames(req), frames(req)
    assert a != b and frame_content(a) == frame_content(b)  # seq and CRC differ
    r1, r2 = _relay(), _relay()
    try:
        first = r1.draws("down", a)
        assert r2.draws("down", b) == first  # the same copy: the same draws
        assert r1.draws("down", b)[1] != first[1]  # the second copy: its own
        assert _relay(seed=4).draws("down", a)[1] != first[1]  # another seed
        assert r2.draws("up", a)[1] != first[1]  # the other direction
    finally:
        for r in (r1, r2):
            r.front.close()
            r.back.close()


def test_the_step_seen_going_up_keys_the_draws(frames):
    step0 = frames(LockstepStep(time_usec=0, step=0))  # payload trimmed to nothing
    step7 = frames(LockstepStep(time_usec=-2_500_000, step=7))
    req = frames(MissionRequest(target_system=1, target_component=195, seq=1))
    assert frame_content(step7)[0] == LOCKSTEP_STEP_ID
    assert lockstep_step(frame_content(step0)[1]) == 0
    assert lockstep_step(frame_content(step7)[1]) == 7
    r = _relay()
    try:
        before = r.draws("up", req)[1]
        r.draws("up", step7)
        assert r.step == 7
        r.draws("down", step0)  # a STEP counts going up only
        assert r.step == 7
        assert r.draws("up", req)[1] != before  # first copy of step 7: new draws
    finally:
        r.front.close()
        r.back.close()


def test_heartbeats_and_lockstep_messages_are_never_held_back(frames, monkeypatch):
    beat = frames(Heartbeat())
    step = frames(LockstepStep(time_usec=100_000, step=1))
    req = frames(MissionRequest(target_system=1, target_component=195, seq=2))
    assert frame_content(beat)[0] in CONTROL_IDS and frame_content(step)[0] in CONTROL_IDS
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out.bind(("127.0.0.1", 0))
    r = _relay(loss=0.5)
    try:
        ids = []
        monkeypatch.setattr(r, "draws", lambda d, data: (ids.append(frame_content(data)[0])
                                                         or (frame_content(data)[0],
                                                             (0.9, 0.9, 0.0))))
        dest = out.getsockname()
        r._send("up", r.back, req, dest)  # every draw says hold: held
        assert r.counts["reordered"] == 1 and r.held["up"] is not None
        r._send("up", r.back, beat, dest)  # sent, and the held one stays held
        r._send("up", r.back, step, dest)
        assert r.counts["forwarded"] == 2 and r.held["up"] is not None
        out.settimeout(5.0)
        got = [frame_content(out.recvfrom(65535)[0])[0] for _ in range(2)]
        assert got == [frame_content(beat)[0], LOCKSTEP_STEP_ID]
    finally:
        out.close()
        r.front.close()
        r.back.close()
