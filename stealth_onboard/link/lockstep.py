"""The participant's side of the lock-step protocol (LOCKSTEP_STEP / LOCKSTEP_DONE,
docs/protocol.md "Lock-step"), in the project's own message types.

The clock's owner (the simulated vehicle) sends LOCKSTEP_STEP(step, time) after everything due
up to that time, and waits for LOCKSTEP_DONE(step). A participant feeds every STEP it receives
to :meth:`LockstepParticipant.on_step` (which sets its :class:`~..clock.SteppedClock`), does its
work for that time, sends what it has to, then :meth:`finish` answers. A STEP repeated after its
DONE was lost is answered again.
"""

from __future__ import annotations

from collections.abc import Callable

from ..clock import SteppedClock
from .messages import LockstepDone, LockstepStep, Message


class LockstepParticipant:
    """One participant: the step open now (received, not answered) and the clock it sets."""

    def __init__(self, clock: SteppedClock, send: Callable[[Message], None]):
        self.clock = clock
        self._send = send
        self.open: LockstepStep | None = None
        self._answered = -1  # the last step answered
        self.steps = 0  # steps answered

    def on_step(self, msg: LockstepStep) -> None:
        """A STEP received: opened (the clock moves to its time), or answered again when it
        repeats one already answered."""
        if msg.step <= self._answered:
            self._done(msg)  # our answer was lost: the owner asks again
            return
        if self.open is None or msg.step > self.open.step:
            self.open = msg
            self.clock.set(msg.time_usec / 1e6)

    def finish(self) -> None:
        """Answer the open step (everything for it has been sent)."""
        if self.open is None:
            return
        self._done(self.open)
        self._answered = self.open.step
        self.open = None
        self.steps += 1

    def _done(self, msg: LockstepStep) -> None:
        self._send(LockstepDone(step=msg.step, target_system=msg.src_system,
                                target_component=msg.src_component))
