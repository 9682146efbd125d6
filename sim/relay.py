"""A lossy UDP relay on 127.0.0.1, for tests of bad links.

The vehicle sends to ``127.0.0.1:listen``; the relay forwards each datagram to
``127.0.0.1:to`` (the daemon) from a socket of its own, and the daemon's answers back to the
vehicle. In both directions each datagram is, independently with probability ``loss``:
dropped; otherwise duplicated (sent twice) with probability ``loss``; otherwise held back and
sent after the next one (reordered) with probability ``loss``.

**Seeded per datagram**, so that a lock-step replay repeats whatever the machine's speed:
the three draws of a datagram are a hash of the seed, its direction, the last LOCKSTEP_STEP
seen going up (-1 before any, in real time always), its MAVLink content (ids, message id and
payload: not the sequence number, CRC or signature) and how many datagrams of that content
went the same way since that step. So a re-send on a wall-time timer gets the draws of its
own copy, and which datagrams are lost does not depend on when re-sends happen. HEARTBEAT,
LOCKSTEP_STEP and LOCKSTEP_DONE (sent on wall-time timers, or repeated until answered) are
dropped and duplicated like any other, but never held back and never release one held.
Only loopback addresses are used. Runs until SIGTERM/SIGINT; prints its counts at exit.
"""

from __future__ import annotations

import hashlib
import selectors
import signal
import socket
import struct
import sys
import threading
from collections import Counter

LOOPBACK = "127.0.0.1"
HEARTBEAT_ID, LOCKSTEP_STEP_ID, LOCKSTEP_DONE_ID = 0, 62010, 62011
CONTROL_IDS = frozenset({HEARTBEAT_ID, LOCKSTEP_STEP_ID, LOCKSTEP_DONE_ID})
"""Messages on timers or repeated until answered: never held back (see the module docstring)."""


def frame_content(data: bytes) -> tuple[int | None, bytes]:
    """``(message id, content)`` of one MAVLink frame: the ids and payload without the
    sequence number, CRC and signature; ``(None, data)`` for what is not a frame."""
    if len(data) >= 12 and data[0] == 0xFD:  # MAVLink 2
        n = data[1]
        msg_id = data[7] | data[8] << 8 | data[9] << 16
        return msg_id, data[5:10 + n]
    if len(data) >= 8 and data[0] == 0xFE:  # MAVLink 1
        n = data[1]
        return data[5], data[3:6 + n]
    return None, data


def lockstep_step(content: bytes) -> int:
    """The ``step`` of a LOCKSTEP_STEP frame's content (MAVLink 2 trims trailing zeros of
    the payload: time_usec int64, then step uint32)."""
    payload = content[5:] + bytes(12)
    return struct.unpack_from("<I", payload, 8)[0]


class LossyRelay:
    def __init__(self, listen_port: int, to_port: int, loss: float, seed: int = 0):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {loss}")
        self.loss = loss
        self.seed = int(seed)
        self.step = -1  # the last LOCKSTEP_STEP seen going up
        self._copies: Counter = Counter()  # (direction, content): datagrams since the step
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((LOOPBACK, listen_port))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind((LOOPBACK, 0))
        self.to = (LOOPBACK, to_port)
        self.vehicle: tuple[str, int] | None = None
        self.held: dict[str, tuple[socket.socket, bytes, tuple] | None] = {"up": None,
                                                                          "down": None}
        self.counts = {"forwarded": 0, "dropped": 0, "duplicated": 0, "reordered": 0}

    def draws(self, direction: str, data: bytes) -> tuple[int | None, tuple[float, ...]]:
        """The datagram's message id and its three uniform draws (drop, duplicate, hold)."""
        msg_id, content = frame_content(data)
        if direction == "up" and msg_id == LOCKSTEP_STEP_ID:
            step = lockstep_step(content)
            if step > self.step:
                self.step = step
                self._copies.clear()  # the counts of earlier steps are not used again
        key = (direction, content)  # counted since the step began (cleared above)
        self._copies[key] += 1
        h = hashlib.blake2b(f"{self.seed}|{direction}|{self.step}|{self._copies[key]}|"
                            .encode() + content, digest_size=24).digest()
        return msg_id, tuple(int.from_bytes(h[i:i + 8], "little") / 2.0 ** 64
                             for i in (0, 8, 16))

    def _send(self, direction: str, sock: socket.socket, data: bytes, addr) -> None:
        msg_id, (drop, dup, hold) = self.draws(direction, data)
        if drop < self.loss:
            self.counts["dropped"] += 1
            return
        copies = 2 if dup < self.loss else 1
        if copies == 2:
            self.counts["duplicated"] += 1
        control = msg_id in CONTROL_IDS
        held = None if control else self.held[direction]
        if held is None and not control and hold < self.loss:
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
