"""The daemon's planner process killed in flight (SITL vehicle on 127.0.0.1): the daemon goes
on, a new process plans the next cycles, the restart is told, nothing is uploaded for the
lost request. Generous waits that poll for a condition."""

from __future__ import annotations

import os
import signal

import psutil

from tests.sil.test_daemon_behaviour import config, daemon_thread, vehicle, wait_for


def test_the_planner_process_killed_in_flight_is_replaced(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg = config(tmp_path, port)
    assert cfg.planner.isolation == "process"
    with vehicle(port, tmp_path), daemon_thread(cfg) as d:
        said: list[str] = []
        offer = d.status.offer
        d.status.offer = lambda text, *a, **k: (said.append(text), offer(text, *a, **k))
        wait_for(lambda: d.counters.plans_usable >= 2, 60, "the first plans")
        first = d.worker.pid
        assert psutil.Process(first).ppid() == os.getpid()  # a child of the daemon
        uploads, failed = d.counters.uploads_ok, d.counters.plans_failed
        wait_for(lambda: d.worker.busy, 30, "a request being planned", step_s=0.002)
        os.kill(first, signal.SIGKILL)
        wait_for(lambda: [e for e in d.events if e["event"] == "planner_restarted"], 30,
                 "the restart recorded")
        usable = d.counters.plans_usable
        wait_for(lambda: d.counters.plans_usable > usable + 1, 60,
                 "plans from the new process")
        assert d.worker.pid not in (None, first) and not psutil.pid_exists(first)
        stats = d.worker.stats
        assert stats.restarts == 1 and stats.errors == 0
        assert d.counters.plans_failed <= failed + 1  # at most the lost request
        assert d.counters.uploads_failed == 0 and not d.mission_dirty
        assert d.counters.uploads_ok >= uploads  # nothing undone: the flown mission is kept
        wait_for(lambda: d.status.stats.sent >= 1 and any(
            t.startswith("PLANNER restarted: died (exit code -9)") for t in said), 20,
            "the STATUSTEXT offered")
    summary = d.summary()
    assert summary["planner_restarts"] == 1 and summary["planner_peak_rss_mb"] > 0
