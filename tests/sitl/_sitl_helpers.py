"""Shared pieces of the ArduPlane SITL tests: their own scenario, and a UDP relay that cuts
a mission upload in the middle."""

from __future__ import annotations

import socket
import threading
import time

# A 14 km box, the jet's cruise speed (40 m/s, so the replay's time scale is 1), a bank limit
# of 45 deg; R1-R3 sit on and beside the straight line from start to goal (the operator's
# mission peaks at P_net 1.0: the daemon must replace it at once; a single radar does not do,
# K0 = 2 of 1 active), pop-up P1 appears beside the route at 90 s. Planned offline the route
# peaks at 0.24. Radars: P_t = 0.5 at 4 km against 1 m^2 (c2 = 1 / 4000^4).
SCENARIO_YAML = """
name: sitl_test
origin: {lat_deg: -35.3632621, lon_deg: 149.1652374, alt_m: 584.0}
region: {x_km: [0, 14], y_km: [0, 14], z_km: [0, 2]}
start: {x_km: 2, y_km: 2, z_km: 0.8}
goal: {x_km: 12, y_km: 12, z_km: 0.8, radius_km: 0.4}
vehicle: {speed_km_h: 144, max_heading_change_deg: 60, max_pitch_deg: 20, max_roll_deg: 45}
rcs: {model: ellipsoid, a_m: 0.3172, b_m: 0.1784, c_m: 1.003}
detection: {scans: 3, fusion: {k0: auto, k0_factor: 1.5, k0_rounding: ceil}}
threats:
  - {id: R1, x_km: 7, y_km: 7, z_km: 0, c1: 2.0, c2: 3.90625e-15}
  - {id: R2, x_km: 6, y_km: 8, z_km: 0, c1: 2.0, c2: 3.90625e-15}
  - {id: R3, x_km: 8, y_km: 6, z_km: 0, c1: 2.0, c2: 3.90625e-15}
  - {id: P1, x_km: 10, y_km: 6.5, z_km: 0, c1: 2.0, c2: 3.90625e-15, kind: popup,
     trigger: {at_time_s: 90}}
"""

MISSION_COUNT_ID = 44
MISSION_ITEM_INT_ID = 73


def _msg_id(frame: bytes) -> int | None:
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return None


class CuttingRelay:
    """Relays UDP between ArduPlane (which sends to ``listen_port``) and a companion
    listening on ``to_port``. After the companion's ``after_items``-th MISSION_ITEM_INT of
    the first upload of at least ``min_count`` items it drops everything, both ways, for
    ``cut_s`` wall seconds: the link is cut in the middle of the transfer."""

    def __init__(self, listen_port: int, to_port: int, after_items: int = 3,
                 min_count: int = 4, cut_s: float = 2.0) -> None:
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind(("127.0.0.1", 0))
        self.to = ("127.0.0.1", to_port)
        self.after_items, self.min_count, self.cut_s = after_items, min_count, cut_s
        self.vehicle_addr = None
        self.cut_at: float | None = None  # monotonic time of the cut
        self.items_before_cut = 0
        self._items = 0
        self._count = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._up, daemon=True),
                         threading.Thread(target=self._down, daemon=True)]

    def start(self) -> CuttingRelay:
        for s in (self.a, self.b):
            s.settimeout(0.1)
        for t in self._threads:
            t.start()
        return self

    def cutting(self) -> bool:
        return self.cut_at is not None and time.monotonic() < self.cut_at + self.cut_s

    def _up(self) -> None:  # vehicle -> companion
        while not self._stop.is_set():
            try:
                data, addr = self.a.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            self.vehicle_addr = addr
            if not self.cutting():
                self.b.sendto(data, self.to)

    def _down(self) -> None:  # companion -> vehicle
        while not self._stop.is_set():
            try:
                data, _ = self.b.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            mid = _msg_id(data)
            if self.cut_at is None:
                if mid == MISSION_COUNT_ID and len(data) >= 12:
                    self._count = data[10] | (data[11] << 8)
                    self._items = 0
                elif mid == MISSION_ITEM_INT_ID and self._count >= self.min_count:
                    self._items += 1
                    if self._items > self.after_items:
                        self.cut_at = time.monotonic()
                        self.items_before_cut = self._items - 1
            if self.cutting() or self.vehicle_addr is None:
                continue
            self.a.sendto(data, self.vehicle_addr)

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.a.close()
        self.b.close()
