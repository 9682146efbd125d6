"""Test helpers for tests/link (imported by name: tests/ is not a package)."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable

from stealth_onboard.link.connection import Connection, HeartbeatSender
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import Heartbeat, MavAutopilot, MavType, Message
from stealth_onboard.link.mission_server import MissionServer


class ServedMission:
    """A MissionServer behind a ``udpin`` Connection, served by a thread."""

    def __init__(
        self,
        server: MissionServer,
        port: int,
        *,
        drop: Callable[[Message], bool] = lambda m: False,
        **conn_kwargs: object,
    ) -> None:
        self.server = server
        self.conn = Connection(
            f"udpin:127.0.0.1:{port}",
            source_system=server.system_id,
            source_component=server.component_id,
            **conn_kwargs,
        )
        self.received: list[Message] = []
        self._drop = drop
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._heartbeat = HeartbeatSender(
            self.conn,
            Heartbeat(type=MavType.FIXED_WING, autopilot=MavAutopilot.GENERIC),
            period_s=0.5,
        )

    def _run(self) -> None:
        while not self._stop.is_set():
            out: list[Message] = []
            try:
                msg = self.conn.recv(0.02)
            except LinkTimeout:
                msg = None
            now = time.monotonic()
            with self._lock:
                if msg is not None:
                    self.received.append(msg)
                    if not self._drop(msg):
                        out.extend(self.server.handle(msg, now))
                out.extend(self.server.tick(now))
            for m in out:
                self.conn.send(m)
            if self.received:  # udpin knows its peer only after the first packet
                self._heartbeat.tick()

    def call(self, fn: Callable[[MissionServer], object]) -> object:
        """Run ``fn(server)`` under the serving lock (state is not thread-safe)."""
        with self._lock:
            return fn(self.server)

    def __enter__(self) -> ServedMission:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        with contextlib.suppress(OSError):
            self.conn.close()
