"""Rate-limited STATUSTEXT: the daemon's states and errors, told to the ground station.

Errors are states (ArduPilot style): the loop *offers* a text whenever it knows something
("THREAT rejected: replayed_seq", "PLAN over budget 230 ms", "ROLL_LIMIT_DEG 65 != 45"),
as often as it likes; :meth:`StatusReporter.tick` hands back at most one
:class:`~stealth_onboard.link.messages.StatusText` to send, and only when

- ``min_interval_s`` has passed since the last one sent (the link is not flooded), and
- the same text was not sent within ``repeat_interval_s`` (a lasting state is repeated
  slowly, not every cycle).

Among the waiting texts the most severe goes first (EMERGENCY 0 ... DEBUG 7), then the oldest.
At most ``max_pending`` texts wait; beyond that the oldest of the least severe is dropped.
Dropped and suppressed offers are counted. Pure: no clock, no I/O (``now_s`` from any
monotonic clock).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..link.messages import MavSeverity, StatusText
from .config import StatusTextConfig

__all__ = ["MAX_TEXT", "StatusReporter", "StatusStats"]

MAX_TEXT = 50  # STATUSTEXT.text, ASCII characters


@dataclass(frozen=True)
class StatusStats:
    sent: int
    suppressed: int  # offered while the same text was sent within repeat_interval_s
    dropped: int  # pushed out of a full queue


def _clean(text: str) -> str:
    ascii_text = "".join(c if " " <= c <= "~" else "?" for c in str(text))
    return ascii_text[:MAX_TEXT]


class StatusReporter:
    """See the module docstring."""

    def __init__(self, min_interval_s: float = 1.0, repeat_interval_s: float = 10.0,
                 max_pending: int = 16):
        if not (min_interval_s > 0 and repeat_interval_s >= min_interval_s and max_pending > 0):
            raise ValueError("need 0 < min_interval_s <= repeat_interval_s and max_pending > 0")
        self.min_interval_s = min_interval_s
        self.repeat_interval_s = repeat_interval_s
        self.max_pending = max_pending
        self._pending: dict[str, tuple[int, float]] = {}  # text -> (severity, first offered)
        self._sent_at: dict[str, float] = {}
        self._last_sent_s: float | None = None
        self._sent = self._suppressed = self._dropped = 0

    @classmethod
    def from_config(cls, cfg: StatusTextConfig) -> StatusReporter:
        return cls(cfg.min_interval_s, cfg.repeat_interval_s)

    def offer(self, text: str, severity: int = MavSeverity.INFO, now_s: float = 0.0) -> None:
        """Ask for ``text`` to be told (cut to 50 ASCII characters)."""
        text = _clean(text)
        sev = int(severity)
        last = self._sent_at.get(text)
        if last is not None and now_s - last < self.repeat_interval_s:
            self._suppressed += 1
            return
        if text in self._pending:
            old_sev, first = self._pending[text]
            self._pending[text] = (min(old_sev, sev), first)
            return
        self._pending[text] = (sev, now_s)
        if len(self._pending) > self.max_pending:
            worst = max(self._pending, key=lambda t: (self._pending[t][0], -self._pending[t][1]))
            del self._pending[worst]
            self._dropped += 1

    def tick(self, now_s: float) -> StatusText | None:
        """The one STATUSTEXT to send now, or None."""
        if self._last_sent_s is not None and now_s - self._last_sent_s < self.min_interval_s:
            return None
        for text in sorted(self._pending, key=lambda t: self._pending[t]):
            sev, _first = self._pending.pop(text)
            last = self._sent_at.get(text)
            if last is not None and now_s - last < self.repeat_interval_s:
                self._suppressed += 1
                continue
            self._sent_at[text] = now_s
            self._last_sent_s = now_s
            self._sent += 1
            return StatusText(severity=MavSeverity(sev), text=text)
        return None

    @property
    def pending(self) -> int:
        return len(self._pending)

    @property
    def stats(self) -> StatusStats:
        return StatusStats(self._sent, self._suppressed, self._dropped)
