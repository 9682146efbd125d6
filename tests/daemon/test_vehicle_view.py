"""VehicleView's time scale (vehicle seconds per daemon second) at a simulator's speed-up."""

import pytest

from stealth_onboard.daemon.vehicle import VehicleView
from stealth_onboard.link.messages import GlobalPositionInt


def _feed(view: VehicleView, speedup: float, hz_vehicle: float, daemon_s: float,
          t_daemon0: float = 0.0, t_boot0_ms: int = 0) -> tuple[float, int]:
    """GLOBAL_POSITION_INT at ``hz_vehicle`` of vehicle time for ``daemon_s`` daemon seconds."""
    step = 1.0 / (hz_vehicle * speedup)  # daemon seconds between messages
    n = int(daemon_s / step)
    for i in range(1, n + 1):
        t = t_daemon0 + i * step
        boot = t_boot0_ms + round(i * step * speedup * 1000)
        view.update(GlobalPositionInt(src_system=1, src_component=1, time_boot_ms=boot), t)
    return t_daemon0 + n * step, t_boot0_ms + round(n * step * speedup * 1000)


@pytest.mark.parametrize("speedup", [1.0, 4.0, 20.0, 50.0])
def test_time_scale_at_high_speedups(speedup):
    # 5 Hz of vehicle time is 100 messages per daemon second at x20: a window of 50 messages
    # spanned 0.5 s and the scale fell back to 1 (the daemon then predicted 20x too short)
    view = VehicleView(1, 1, 3.0)
    _feed(view, speedup, 5.0, 4.0)
    assert view.time_scale == pytest.approx(speedup, rel=0.02)


def test_time_scale_follows_a_change_of_speedup():
    # ArduPlane SITL's SIM_SPEEDUP goes from 1 (the hand-over) to 20 in flight
    view = VehicleView(1, 1, 3.0)
    t, boot = _feed(view, 1.0, 5.0, 5.0)
    assert view.time_scale == pytest.approx(1.0, rel=0.02)
    _feed(view, 20.0, 5.0, 4.0, t, boot)
    assert view.time_scale == pytest.approx(20.0, rel=0.05)
