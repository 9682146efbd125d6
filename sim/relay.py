"""A lossy UDP relay on 127.0.0.1, for tests of bad links.

The vehicle sends to ``127.0.0.1:listen``; the relay forwards each datagram to
``127.0.0.1:to`` (the daemon) from a socket of its own, and the daemon's answers back to the
vehicle. In both directions each datagram is, independently with probability ``loss``:
dropped; otherwise duplicated (sent twice) with probability ``loss``; otherwise held back and
sent after the next one (reordered) with probability ``loss``. Seeded, so a run repeats.
Only loopback addresses are used. Runs until SIGTERM/SIGINT; prints its counts at exit.
"""

from __future__ import annotations

import random
import selectors
import signal
import socket
import sys
import threading

LOOPBACK = "127.0.0.1"


class LossyRelay:
    def __init__(self, listen_port: int, to_port: int, loss: float, seed: int = 0):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {loss}")
        self.loss = loss
        self.rng = random.Random(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((LOOPBACK, listen_port))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind((LOOPBACK, 0))
        self.to = (LOOPBACK, to_port)
        self.vehicle: tuple[str, int] | None = None
        self.held: dict[str, tuple[socket.socket, bytes, tuple] | None] = {"up": None,
                                                                          "down": None}
        self.counts = {"forwarded": 0, "dropped": 0, "duplicated": 0, "reordered": 0}

    def _send(self, direction: str, sock: socket.socket, data: bytes, addr) -> None:
        r = self.rng.random
        if r() < self.loss:
            self.counts["dropped"] += 1
            return
        copies = 2 if r() < self.loss else 1
        if copies == 2:
            self.counts["duplicated"] += 1
        held = self.held[direction]
        if held is None and r() < self.loss:
            self.held[direction] = (sock, data, addr)  # goes out after the next one
            self.counts["reordered"] += 1
            return
        for _ in range(copies):
            sock.sendto(data, addr)
            self.counts["forwarded"] += 1
        if held is not None:
            self.held[direction] = None
            held[0].sendto(held[1], held[2])
            self.counts["forwarded"] += 1

    def run(self, stop: threading.Event) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ, "up")
        sel.register(self.back, selectors.EVENT_READ, "down")
        try:
            while not stop.is_set():
                for key, _ in sel.select(timeout=0.2):
                    data, addr = key.fileobj.recvfrom(65535)
                    if key.data == "up":
                        if addr[0] != LOOPBACK:
                            continue
                        self.vehicle = addr
                        self._send("up", self.back, data, self.to)
                    elif self.vehicle is not None:
                        self._send("down", self.front, data, self.vehicle)
        finally:
            sel.close()
            self.front.close()
            self.back.close()


def run_relay(listen_port: int, to_port: int, loss: float, seed: int = 0) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    relay = LossyRelay(listen_port, to_port, loss, seed)
    relay.run(stop)
    print(" ".join(f"{k}={v}" for k, v in relay.counts.items()), file=sys.stderr, flush=True)
    return 0
