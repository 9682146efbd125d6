"""StatusReporter: at most one STATUSTEXT per interval, slow repeats, most severe first."""

from __future__ import annotations

import pytest

from stealth_onboard.daemon.config import StatusTextConfig
from stealth_onboard.daemon.status import StatusReporter
from stealth_onboard.link.messages import MavSeverity


def test_min_interval_and_severity_order():
    r = StatusReporter(min_interval_s=1.0, repeat_interval_s=10.0)
    r.offer("planner over budget", MavSeverity.WARNING, 0.0)
    r.offer("threat rejected", MavSeverity.NOTICE, 0.0)
    r.offer("mission upload failed", MavSeverity.ERROR, 0.1)
    first = r.tick(0.2)
    assert first.text == "mission upload failed" and first.severity is MavSeverity.ERROR
    assert r.tick(0.9) is None  # under min_interval_s
    assert r.tick(1.2).text == "planner over budget"
    assert r.tick(2.2).text == "threat rejected"
    assert r.tick(3.3) is None and r.stats.sent == 3


def test_same_text_repeated_slowly():
    r = StatusReporter(min_interval_s=1.0, repeat_interval_s=10.0)
    sent = []
    for i in range(250):  # a lasting state offered every 0.1 s for 25 s
        t = i * 0.1
        r.offer("ROLL_LIMIT_DEG 65 != 45", MavSeverity.WARNING, t)
        if r.tick(t) is not None:
            sent.append(t)
    assert sent == pytest.approx([0.0, 10.0, 20.0])
    assert r.stats.suppressed > 200


def test_text_cut_to_50_ascii_and_pending_bounded():
    r = StatusReporter(1.0, 1.0, max_pending=3)
    r.offer("é" + "x" * 80, MavSeverity.INFO, 0)
    m = r.tick(0)
    assert m.text == "?" + "x" * 49 and len(m.text) == 50
    for i in range(5):
        r.offer(f"info {i}", MavSeverity.INFO, 1 + i)
    r.offer("critical", MavSeverity.CRITICAL, 7)
    assert r.pending == 3 and r.stats.dropped == 3
    assert r.tick(10).text == "critical"
    assert r.tick(11).text == "info 3"  # info 0-2, the oldest least severe, were dropped
    assert r.tick(12).text == "info 4"


def test_from_config_and_bad_arguments():
    r = StatusReporter.from_config(StatusTextConfig(0.5, 2.0))
    assert (r.min_interval_s, r.repeat_interval_s) == (0.5, 2.0)
    with pytest.raises(ValueError):
        StatusReporter(1.0, 0.5)
