"""MAVProxy-style telemetry logs (``.tlog``): each record is a big-endian uint64 of unix time in
microseconds followed by one raw MAVLink frame.

:class:`TlogWriter` appends records (a :class:`~stealth_onboard.link.connection.Connection`
logs every frame in and out with one); :func:`read_tlog` reads a log back as our messages.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from stealth_onboard.clock import unix_s
from stealth_onboard.link.codec import decode
from stealth_onboard.link.dialect import load_dialect, open_mavfile
from stealth_onboard.link.messages import Message

__all__ = ["TlogWriter", "read_tlog"]


class TlogWriter:
    """Appends frames to a new ``.tlog`` at ``path``, stamped with the wall clock.

    ``write`` is thread-safe; after :meth:`close` (idempotent) writes are ignored.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - closed in close()

    def write(self, frame: bytes | bytearray) -> None:
        usec = int(unix_s() * 1e6)  # the record's stamp
        with self._lock:
            if self._file is not None:
                self._file.write(struct.pack(">Q", usec) + bytes(frame))

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


def read_tlog(path: str | Path) -> Iterator[tuple[float, Message]]:
    """(unix time s, message) for every frame of a MAVProxy-style ``.tlog``, in file order.

    Read with pymavlink's log reader, our dialect attached; frames that do not parse are
    skipped.
    """
    mf = open_mavfile(str(path), load_dialect(), robust_parsing=True)
    try:
        while True:
            m = mf.recv_msg()
            if m is None:
                return
            if m.get_type() == "BAD_DATA":
                continue
            yield float(m._timestamp), decode(m)
    finally:
        mf.close()
